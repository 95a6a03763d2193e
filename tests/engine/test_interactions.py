"""Neighbours inside a running scene: overflow and reallocation, the printed A.2 file, the plan."""

import numpy as np
import pytest

import nauticle_jax as nj
from nauticle_jax.case import case_from_text
from nauticle_jax.interactions import Interactions
from nauticle_jax.scene import Scene

CONVERGING = """
simulation:
  case:
    workspace:
      constants:
        - dx: 0.05
      variables:
        - dt: 0.01
      particle_system:
        domain: {cell_size: 0.2|0.2, minimum: -5|-5, maximum: 5|5, boundary: cutoff|cutoff}
        grid: {gpos: -0.5|-0.5, gsize: 1|1, gip_dist: dx|dx}
      fields:
        - v: 0|0
        - rho: 0
    equations:
      - squeeze: v = -1.2*r
      - move: r = euler(r, v, dt)
      - density: rho = sph_S(1, dx^2, 1, Wp52220, 0.2)
  parameter_space:
    simulated_time: 0.6
    print_interval: 0.2
"""


def test_overflow_reallocates_and_equals_a_run_that_never_overflowed(monkeypatch):
    squeezed = Scene(case_from_text(CONVERGING))
    k0 = squeezed.state.neighbours.capacity
    result = squeezed.run()
    k1 = result.state.neighbours.capacity
    assert k1 > k0                       # the list grew (particles got ~2x denser per axis)
    monkeypatch.setattr(Interactions, "capacity_multiplier", 8.0)
    roomy = Scene(case_from_text(CONVERGING))
    assert roomy.state.neighbours.capacity >= k1
    reference = roomy.run()
    assert not bool(reference.state.neighbours.did_overflow)
    np.testing.assert_allclose(np.asarray(result.state.fields["rho"]),
                               np.asarray(reference.state.fields["rho"]), rtol=1e-13)
    rho = np.asarray(result.state.fields["rho"])
    assert rho.max() > 4                 # the density really rose (4x the lattice value 1)


def test_printed_appendix_a2_scene_loads_and_runs_unmodified():
    scene = nj.load("cases/taylor_green_a2.yaml")
    plan = scene.plan
    assert plan.n == 100 * 100 and plan.dt_mode == "variable" and plan.r_assigned
    assert plan.kernels == ("Wp32220", "Wp52220")
    result = scene.run(max_frames=1)                       # t = 0.05, a few hundred steps
    assert float(result.state.time) == 0.05
    assert result.steps > 100
    v = np.asarray(result.state.fields["v"])
    assert np.all(np.isfinite(v))


def test_plan_reports_neighbours_radius_and_kernels(capsys):
    from nauticle_jax.cli import main

    assert main(["plan", "cases/taylor_green_a2.yaml"]) == 0
    out = capsys.readouterr().out
    assert "neighbours: needed by cont, acc0, acc1, dC0, dC1" in out
    assert "positions r: assigned" in out
    assert "variable dt" in out
    assert "kernels: Wp32220, Wp52220" in out


def test_cell_size_smaller_than_the_radius_is_an_error():
    text = CONVERGING.replace("Wp52220, 0.2)", "Wp52220, 0.3)")
    with pytest.raises(nj.CaseError, match="exceeds the smallest cell size"):
        Scene(case_from_text(text))
