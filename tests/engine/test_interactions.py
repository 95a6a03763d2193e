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
    assert k1 > k0  # the list grew (particles got ~2x denser per axis)
    monkeypatch.setattr(Interactions, "capacity_multiplier", 8.0)
    roomy = Scene(case_from_text(CONVERGING))
    assert roomy.state.neighbours.capacity >= k1
    reference = roomy.run()
    assert not bool(reference.state.neighbours.did_overflow)
    np.testing.assert_allclose(
        np.asarray(result.state.fields["rho"]),
        np.asarray(reference.state.fields["rho"]),
        rtol=1e-13,
    )
    rho = np.asarray(result.state.fields["rho"])
    assert rho.max() > 4  # the density really rose (4x the lattice value 1)


def test_printed_appendix_a2_scene_loads_and_runs_unmodified():
    scene = nj.load("cases/taylor_green_a2.yaml")
    plan = scene.plan
    assert plan.n == 100 * 100 and plan.dt_mode == "variable" and plan.r_assigned
    assert plan.kernels == ("Wp32220", "Wp52220")
    result = scene.run(max_frames=1)  # t = 0.05, a few hundred steps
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


@pytest.mark.parametrize(
    "case, line",
    [
        ("cases/spring_chain.yaml", "bonds: 7 pairs from cases/spring_chain_bonds.txt"),
        ("cases/kepler_two_body.yaml", "all pairs: dense (N, N)"),
    ],
)
def test_plan_reports_the_pair_providers(case, line, capsys):
    """Scenes without cell-list operators build no neighbour list, only their provider."""
    from nauticle_jax.cli import main

    assert main(["plan", case]) == 0
    out = capsys.readouterr().out
    assert "neighbours: not needed" in out
    assert line in out
    assert "[neighbours]" not in out  # no equation uses the cell list


def test_cell_size_smaller_than_the_radius_is_an_error():
    text = CONVERGING.replace("Wp52220, 0.2)", "Wp52220, 0.3)")
    with pytest.raises(nj.CaseError, match="exceeds the smallest cell size"):
        Scene(case_from_text(text))


LEAVING = """
simulation:
  case:
    workspace:
      variables:
        - dt: 0.1
      particle_system:
        domain: {cell_size: 0.5|0.5, minimum: 0|0, maximum: 4|4, boundary: cutoff|periodic}
        grid: {gpos: 0|0, gsize: 2|2, gip_dist: 0.25|0.25}
      fields:
        - v: 1|0
        - rho: 0
    equations:
      - move: r = euler(r, v, dt)
      - density: rho = sph_S(1, 0.0625, 1, Wp52220, 0.5)
  parameter_space:
    simulated_time: 1
    print_interval: 0.5
"""


def test_particles_leaving_a_cutoff_boundary_are_deactivated_and_reported(tmp_path):
    from nauticle_jax.cli import main

    scene = Scene(case_from_text(LEAVING))
    frames = []
    result = scene.run(progress=frames.append)
    alive = np.asarray(result.state.alive)
    x0 = np.asarray(scene.fields(scene.state)["r"])[:, 0]
    np.testing.assert_array_equal(alive, x0 + 1.0 < 2.0)  # moved by 1 along x
    assert [f.left for f in frames] == [16, 16] and frames[-1].alive == 32  # 2 columns each
    rho = np.asarray(result.state.fields["rho"])
    assert np.all(np.isfinite(rho[alive]))
    path = tmp_path / "scene.yaml"
    path.write_text(LEAVING)
    assert main(["run", str(path), "-o", str(tmp_path / "out"), "-q"]) == 0
    log = (tmp_path / "out" / "run.log").read_text()
    assert "alive 48 (left 16)" in log and "alive 32 (left 16)" in log


SYMMETRIC = """
simulation:
  case:
    workspace:
      constants:
        - dx: 0.05
      particle_system:
        domain: {cell_size: 0.2|0.2, minimum: 0|0, maximum: 5|5, boundary: symmetric|periodic}
        grid: {gpos: 0|0, gsize: 1|1, gip_dist: dx|dx}
      fields:
        - u: 1|1
        - out: 0
    equations:
      - use: out = sph_S(1, dx^2, 1, Wp52220, 0.155)
"""


def test_mirror_ghosts_complete_the_kernel_at_symmetric_walls():
    scene = Scene(case_from_text(SYMMETRIC))
    shepard = np.asarray(scene.evaluate_global("sph_S(1, dx^2, 1, Wp52220, 0.155)", scene.state))
    # the wall sits half a spacing beyond the outer particles: mirrored, the lattice is
    # complete, so the Shepard sum is the same everywhere
    np.testing.assert_allclose(shepard, shepard.mean(), rtol=1e-12)
    smooth = np.asarray(scene.evaluate_global("sph_X(u, dx^2, 1, Wp52220, 0.155)", scene.state))
    r = np.asarray(scene.fields(scene.state)["r"])
    near = r[:, 0] < 0.155
    # ghosts flip the wall-normal component: a uniform (1, 1) field looks like (-1, 1) across
    # the wall, so XSPH smoothing pulls u_x down near the wall and leaves u_y alone
    assert np.all(smooth[near, 0] < 0) and np.max(np.abs(smooth[:, 1])) < 1e-12
    assert np.all(smooth[r[:, 0] < 0.05, 0] < -0.1)  # the column at the wall
    assert np.max(np.abs(smooth[(r[:, 0] > 0.2) & (r[:, 0] < 0.8), 0])) < 1e-12


def test_a_radius_known_only_during_the_run_is_searched_within_the_cell():
    """``fmax(hh)`` of a field is one value but not known before the run: the list uses the
    cell size and the operator masks to its radius, the same sums as the constant radius."""
    varying = CONVERGING.replace("        - rho: 0\n", "        - rho: 0\n        - hh: 0.15\n")
    varying = varying.replace("Wp52220, 0.2)", "Wp52220, fmax(hh))")
    fixed = CONVERGING.replace("Wp52220, 0.2)", "Wp52220, 0.15)")
    a = Scene(case_from_text(varying))
    b = Scene(case_from_text(fixed))
    assert a.program.interactions.radius == pytest.approx(0.2)  # the cell size
    assert b.program.interactions.radius == pytest.approx(0.15)
    ra, rb = a.run(max_frames=1), b.run(max_frames=1)
    rho_a, rho_b = np.asarray(ra.state.fields["rho"]), np.asarray(rb.state.fields["rho"])
    assert rho_a.max() > 1  # the particles were squeezed together
    np.testing.assert_allclose(rho_a, rho_b, rtol=1e-12)
