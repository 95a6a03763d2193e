"""Scene invariants (``simulation.invariant``): a run stops where the scene's own bound first fails.

The case the issue found: the Taylor-Green scene at L/dx = 20 with a fixed dt = 0.01 (about
2.4 times the acoustic limit h/c) ran to its end and wrote densities of -1.4e9. With the
invariant ``gt(rho, 0)`` it stops at the first step where a living particle's density is not
positive, names the particle, keeps the frames already written, and the failure is real: an
independent step-by-step replay finds rho <= 0 at that particle at that step and rho > 0
everywhere one step earlier.
"""

from pathlib import Path

import jax
import numpy as np
import pytest

import nauticle_jax as nj
from nauticle_jax.errors import DivergenceError
from sfl.errors import NauticleError

TGV = Path(__file__).resolve().parents[2] / "cases" / "taylor_green.yaml"
DENSITY = "  invariant:\n    name: density_positive\n    condition: gt(rho, 0)\n"
ENERGY = "  invariant:\n    condition: lt(fsum(mass*transpose(v)*v)/2, 2*E0)\n"


def unstable_tgv(tmp_path, *invariants: str) -> Path:
    """Taylor-Green at L/dx = 20 with a fixed dt = 0.01 (its dt equation removed)."""
    text = TGV.read_text()
    text = text.replace("- dx: L/100", "- dx: L/20").replace("- dt: 0.0001", "- dt: 0.01")
    text = "\n".join(line for line in text.splitlines() if "new_dt:" not in line) + "\n"
    path = tmp_path / "tgv.yaml"
    path.write_text(text + "".join(invariants))
    return path


@pytest.mark.parametrize("precision", ["double", "single"])
def test_per_particle_invariant_stops_at_the_first_failing_step_and_particle(tmp_path, precision):
    scene = nj.load(unstable_tgv(tmp_path, DENSITY), precision=precision)
    with pytest.raises(DivergenceError) as info:
        scene.run(tmp_path / "out", vtk=False)
    err = info.value
    assert err.invariant and err.field == "density_positive"
    assert err.particle is not None and err.step is not None
    assert "failed at particle" in str(err) and "gt(rho, 0) is false" in str(err)
    assert "tgv.yaml:" in str(err) and "simulation.invariant.condition" in str(err)
    assert (tmp_path / "out" / "scene.h5").is_file()
    # an independent replay: rho > 0 everywhere before that step, not at the particle after it
    step = jax.jit(scene.step)
    state = scene.state
    for _ in range(err.step - 1):
        state = step(scene.params, state)
    assert np.all(np.asarray(scene.fields(state)["rho"]) > 0)
    state = step(scene.params, state)
    assert float(np.asarray(scene.fields(state)["rho"])[err.particle]) <= 0


def test_global_invariant_names_no_particle(tmp_path):
    scene = nj.load(unstable_tgv(tmp_path, ENERGY))
    with pytest.raises(DivergenceError) as info:
        scene.run(None)
    err = info.value
    assert err.invariant and err.particle is None
    assert err.field == "lt(fsum(mass*transpose(v)*v)/2, 2*E0)"  # the default name: its text
    assert err.time == pytest.approx(0.01 * err.step)


def test_first_failing_invariant_in_time_is_reported(tmp_path):
    # the energy bound breaks at step 5, the density at step 7 (measured): the earlier wins
    scene = nj.load(unstable_tgv(tmp_path, DENSITY, ENERGY))
    with pytest.raises(DivergenceError) as info:
        scene.run(None)
    alone = nj.load(unstable_tgv(tmp_path, DENSITY))
    with pytest.raises(DivergenceError) as density:
        alone.run(None)
    assert info.value.step <= density.value.step


def test_invariants_that_hold_change_nothing(tmp_path):
    text = TGV.read_text().replace("- dx: L/100", "- dx: L/20")
    plain = tmp_path / "plain.yaml"
    plain.write_text(text)
    checked = tmp_path / "checked.yaml"
    checked.write_text(text + DENSITY + ENERGY)
    overrides = {"simulated_time": 0.02, "print_interval": 0.01}
    a = nj.load(plain, overrides=overrides).run(None)
    b = nj.load(checked, overrides=overrides).run(None)
    assert a.steps == b.steps
    np.testing.assert_array_equal(np.asarray(a.state.fields["v"]), np.asarray(b.state.fields["v"]))


@pytest.mark.parametrize(
    "block, message",
    [
        ("  invariant:\n    condition: v\n", "an invariant is true or false"),
        ("  invariant:\n    name: x\n", "an invariant needs a 'condition'"),
        (DENSITY + DENSITY, "several invariants are named ['density_positive']"),
        ("  invariant:\n    conditon: gt(rho, 0)\n", "did you mean 'condition'"),
    ],
)
def test_bad_invariants_are_scene_errors(tmp_path, block, message):
    with pytest.raises(NauticleError) as info:
        nj.load(unstable_tgv(tmp_path, block))
    assert message in str(info.value)
    assert "simulation.invariant" in str(info.value)
