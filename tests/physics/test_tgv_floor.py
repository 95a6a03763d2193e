"""benchmarks/tgv_floor.py is the physics of cases/taylor_green.yaml, not just a fast loop.

One frame of 0.01 at L/dx = 20 in float64, from the same initial grid (the same particle
order), by the engine and by the hand-written floor: the same number of steps, the same time
step and clock, and positions, velocities and E/E0 equal to round-off (the floor sums the
neighbours in another order, so bit equality is not expected; measured: at most 2e-15).
"""

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import tgv_floor

import nauticle_jax as nj
from nauticle_jax.frames import FrameRunner

ROOT = Path(__file__).resolve().parents[2]

N, FRAME = 20, 0.01
TOL = 1e-12  # relative (velocities: of max |v|; positions: of dx); round-off is ~1e-16


@pytest.fixture(scope="module")
def both():
    scene = nj.load(
        ROOT / "cases" / "taylor_green.yaml",
        precision="double",
        overrides={"dx": f"L/{N}", "print_interval": FRAME},
    )
    assert jax.config.read("jax_enable_x64")
    out = FrameRunner(scene.program).run_frame(scene.params, scene.state, 0.0, FRAME)
    assert out.finite and not out.overflow
    engine = scene.fields(out.state)
    start, _ = tgv_floor.initial_state(N, jnp.float64)
    fields0 = scene.fields(scene.state)
    np.testing.assert_array_equal(np.asarray(start.r), np.asarray(fields0["r"]))
    np.testing.assert_allclose(np.asarray(start.v), np.asarray(fields0["v"]), rtol=0, atol=1e-15)
    floor = tgv_floor.make_frame(N, jnp.float64, FRAME)(start)
    assert not bool(floor.nbrs.did_buffer_overflow)
    return scene, out, engine, start, floor


def test_same_steps_time_step_and_clock(both):
    _, out, _, start, floor = both
    assert int(floor.step - start.step) == out.steps == 13
    assert float(floor.time) == FRAME
    assert float(floor.T) == pytest.approx(float(out.state.variables["T"]), rel=1e-14)
    assert float(floor.dt) == pytest.approx(float(out.state.variables["dt"]), rel=1e-14)


def test_same_positions_velocities_density(both):
    _, _, engine, _, floor = both
    v_scale = float(np.max(np.abs(engine["v"])))
    np.testing.assert_allclose(floor.v, engine["v"], rtol=0, atol=TOL * v_scale)
    dr = np.asarray(floor.r) - np.asarray(engine["r"])
    dr -= np.round(dr)  # periodic, L = 1
    assert np.max(np.abs(dr)) < TOL * (1.0 / N)
    np.testing.assert_allclose(floor.rho, engine["rho"], rtol=TOL)
    # the frame moved the particles (the comparison is not of two initial states)
    assert (
        np.max(np.abs(np.asarray(engine["r"]) - np.asarray(tgv_floor.initial_state(N)[0].r))) > 1e-3
    )


def test_same_kinetic_energy(both):
    scene, out, _, _, floor = both
    e_engine = float(scene.evaluate_global("fsum(mass*transpose(v)*v)/2/E0", out.state))
    assert float(tgv_floor.kinetic_energy_ratio(floor)) == pytest.approx(e_engine, rel=TOL)
    assert e_engine < 1 - 1e-4  # it decayed
