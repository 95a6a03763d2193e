"""Particles that come and go: capacity, alive mask, ids, sinks and emitters (features §3.7)."""

import re

import h5py
import jax
import meshio
import numpy as np
import pytest

import nauticle_jax as nj
from nauticle_jax.case import case_from_text
from nauticle_jax.errors import CaseError
from nauticle_jax.scene import Scene, apply_overrides
from sfl import SFLError
from tests.oracle import mirror_images

# Particles fall at 1 per unit time; a 2x1 emitter grid at the top adds particles while
# T < T_emit; a sink removes those below y = 6. A Shepard sum over neighbours and global
# reductions run over whatever lives.
RAIN = """
simulation:
  case:
    workspace:
      constants:
        - h: 1.5
        - T_emit: 0.45
      variables:
        - dt: 0.1
        - T: 0
        - live: 0
        - mean_age: 0
      particle_system:
        domain: {cell_size: 1.5|1.5, minimum: 0|0, maximum: 8|8}
        grid: {gid: 0, gpos: 0|7, gsize: 3|1, gip_dist: 1|1}
      fields:
        - v: 0|-1
        - age: id/10
        - w: 0
    equations:
      - fall: r = r + v*dt
      - older: age = age + dt
      - shepard: w = sph_S(1, 1, 1, Wp52220, h)
      - count: live = fsum(1)
      - average: mean_age = fmean(age)
      - clock: T = T + dt
  sink:
    condition: lt(elem(r,1,0), 6)
  emitter:
    condition: lt(T, T_emit)
    grid: {gid: 3, gpos: 5|10, gsize: 2|1, gip_dist: 1|1}
    initializer:
      v: 0|-2
      age: 100 + elem(r,0,0)
  parameter_space:
    simulated_time: 1.2
    print_interval: 0.3
  output:
    data: live
    time: T
    file: live.txt
"""
BOX = "boundary: cutoff|cutoff}"


def scene_from(text=RAIN, capacity=None, **overrides):
    text = text.replace("maximum: 8|8}", "maximum: 8|8, " + BOX)
    return Scene(apply_overrides(case_from_text(text), overrides), capacity=capacity)


def living(state, name):
    a = np.asarray(state.alive)
    ids = np.asarray(state.fields["id"])[a]
    order = np.argsort(ids)
    return np.asarray(state.fields[name])[a][order]


def test_a_sink_removes_exactly_the_particles_its_condition_selects():
    text = RAIN.replace("lt(elem(r,1,0), 6)", "gt(elem(r,0,0), 1.2)").replace(
        "lt(T, T_emit)", "false"
    )
    scene = scene_from(text)
    r0 = np.asarray(scene.state.fields["r"])[np.asarray(scene.state.alive)]
    assert len(r0) == 3 and scene.plan.capacity == 11
    state = scene.step(scene.params, scene.state)
    keep = r0[:, 0] <= 1.2
    np.testing.assert_array_equal(np.asarray(state.alive)[:3], keep)
    assert not np.asarray(state.alive)[3:].any()
    np.testing.assert_array_equal(living(state, "id"), np.flatnonzero(keep))
    np.testing.assert_allclose(float(state.variables["live"]), keep.sum())
    assert float(scene.evaluate_global("numparticles", state)) == keep.sum()
    ids = np.asarray(state.fields["id"])
    assert np.all(ids[:3][~keep] == -1)


def test_an_emitter_adds_its_grid_each_time_its_condition_holds():
    scene = scene_from(capacity=64)
    nodes = scene.setup.emitter_points[0]
    np.testing.assert_allclose(nodes, [[5.5, 10.5], [6.5, 10.5]])
    state = scene.state
    step = jax.jit(scene.step)
    for k in range(6):
        before = int(np.asarray(state.alive).sum())
        template_v = living(state, "v")[0]
        state = step(scene.params, state)
        emitting = k * 0.1 < 0.45  # T at the start of step k
        assert int(np.asarray(state.alive).sum()) == before + (2 if emitting else 0)
        assert template_v.tolist() == [0, -1]
        if not emitting:
            continue
        new = living(state, "id") >= 3 + 2 * k
        np.testing.assert_array_equal(living(state, "id")[new], [3 + 2 * k, 4 + 2 * k])
        np.testing.assert_array_equal(living(state, "gid")[new], [3, 3])
        # r: the node, moved by this step's fall with the initializer's v = (0, -2)
        np.testing.assert_allclose(living(state, "r")[new], nodes + [0, -0.2], atol=1e-12)
        np.testing.assert_allclose(living(state, "v")[new], [[0, -2], [0, -2]])
        # age: the initializer at the new particle (100 + x), then one step older
        np.testing.assert_allclose(living(state, "age")[new], 100 + nodes[:, 0] + 0.1)
    assert int(state.counters["next_id"]) == 3 + 2 * 5


def brute_shepard(r, radius):
    """W(0) + sum_j W(|r_i - r_j|) over the other living particles: 2-D Wendland C2 with
    support ``radius`` (L = radius/2, W = 7/(4 pi L^2) (1 - q/2)^4 (2q + 1), q = d/L)."""
    d = np.linalg.norm(r[:, None, :] - r[None, :, :], axis=-1)
    scale = radius / 2
    q = d / scale
    w = 7 / (4 * np.pi * scale**2) * np.where(q < 2, (1 - q / 2) ** 4 * (2 * q + 1), 0.0)
    return np.sum(np.where(d > 1e-6, w, 0.0), axis=1) + 7 / (4 * np.pi * scale**2)


def test_neighbour_sums_and_reductions_see_only_the_living():
    scene = scene_from(capacity=64)
    result = scene.run()
    state = result.state
    r = living(state, "r")
    assert 0 < len(r) < 64
    # w was computed after this step's fall: the living positions now
    np.testing.assert_allclose(living(state, "w"), brute_shepard(r, 1.5), rtol=1e-12)
    assert float(state.variables["live"]) == len(r)
    np.testing.assert_allclose(
        float(state.variables["mean_age"]), living(state, "age").mean(), rtol=1e-14
    )
    counts = [np.asarray(rows)[:, 1] for rows in result.series[-1]][0]
    assert counts[-1] == len(r)


def test_a_run_that_outgrows_its_capacity_equals_one_started_with_enough(tmp_path):
    small = scene_from()  # default: 3 + 4*2 = 11 slots
    assert small.plan.capacity == 11
    grown = small.run(tmp_path / "grown")
    roomy = scene_from(capacity=64).run(tmp_path / "roomy")
    assert grown.state.alive.shape[0] > 11  # it grew
    for name in ("id", "gid", "r", "v", "age", "w"):
        np.testing.assert_allclose(
            living(grown.state, name), living(roomy.state, name), rtol=1e-13, atol=1e-13
        )
    for name in ("live", "mean_age"):
        np.testing.assert_allclose(
            float(grown.state.variables[name]), float(roomy.state.variables[name]), rtol=1e-14
        )
    # the output files hold the living particles with their ids, frame by frame
    with h5py.File(tmp_path / "grown" / "scene.h5") as f:
        alive, ids = f["frames/alive"][...], f["frames/fields/id"][...]
        assert alive.shape == ids.shape and alive.shape[1] == grown.state.alive.shape[0]
        live_counts = alive.sum(axis=1)
        assert np.all(ids[alive] >= 0)
        assert not alive[0, 3:].any()  # frame 0: the 3 initial particles
    final = sorted((tmp_path / "grown").glob("step_*.vtk"))[-1]
    mesh = meshio.read(final)
    np.testing.assert_array_equal(np.sort(mesh.point_data["id"]), living(grown.state, "id"))
    assert len(mesh.points) == live_counts[-1]


def test_sweeps_and_rollouts_name_the_capacity_they_need():
    # without the neighbour sum (whose list would overflow first in this crowded column)
    text = RAIN.replace("      - shepard: w = sph_S(1, 1, 1, Wp52220, h)\n", "")
    scene = scene_from(text)
    with pytest.raises(nj.CapacityError, match=re.escape("set particle_system.capacity: 13")):
        nj.sweep(scene, {"h": [1.5, 1.6]}, outputs=["live"])
    roll = nj.Rollout(scene, steps=6, observables=["live"])
    with pytest.raises(nj.CapacityError, match=re.escape("set particle_system.capacity: 13")):
        roll(scene.params)
    enough = scene_from(text, capacity=13)
    out = nj.Rollout(enough, steps=6, observables=["live"])(enough.params)["live"]
    np.testing.assert_array_equal(np.asarray(out), [5, 7, 9, 11, 13, 13])


@pytest.mark.parametrize(
    "old, new, message",
    [
        (
            "grid: {gid: 0, gpos: 0|7",
            "capacity: 2\n        grid: {gid: 0, gpos: 0|7",
            "capacity 2 is smaller than the 3 particles",
        ),
        (
            "    grid: {gid: 3, gpos: 5|10, gsize: 2|1, gip_dist: 1|1}\n",
            "",
            "an emitter needs at least one 'grid' block",
        ),
        ("      v: 0|-2\n", "      u: 0|-2\n", "unknown key 'u'"),
        ("      v: 0|-2\n", "      v: 1\n", "'v' is a 2-vector"),
        ("lt(elem(r,1,0), 6)", "r", "a sink condition must be a scalar per particle"),
    ],
)
def test_bad_population_blocks_are_reported(old, new, message):
    text = RAIN.replace(old, new)
    assert text != RAIN
    with pytest.raises((CaseError, SFLError), match=re.escape(message)):
        scene_from(text).check()


def test_plan_and_run_commands_on_a_scene_whose_particles_come_and_go(tmp_path, capsys):
    from nauticle_jax.cli import main

    path = tmp_path / "rain.yaml"
    path.write_text(RAIN.replace("maximum: 8|8}", "maximum: 8|8, " + BOX))
    assert main(["plan", str(path)]) == 0
    out = capsys.readouterr().out
    assert "particles come and go: 11 slots" in out
    assert "emitter of 2 particles when lt(T, T_emit)" in out
    assert main(["run", str(path), "-o", str(tmp_path / "out"), "--quiet"]) == 0
    assert len(list((tmp_path / "out").glob("step_*.vtk"))) == 5


def test_float32_runs_come_and_go_like_float64():
    single = (
        Scene(
            apply_overrides(
                case_from_text(RAIN.replace("maximum: 8|8}", "maximum: 8|8, " + BOX)), None
            ),
            "single",
            capacity=64,
        )
        .run()
        .state
    )
    double = scene_from(capacity=64).run().state
    assert single.fields["r"].dtype == np.float32
    np.testing.assert_array_equal(living(single, "id"), living(double, "id"))
    np.testing.assert_allclose(living(single, "r"), living(double, "r"), atol=1e-5)
    np.testing.assert_allclose(living(single, "w"), living(double, "w"), rtol=1e-5)


def test_a_run_that_grew_resumes_with_its_slots(tmp_path):
    whole = scene_from().run(tmp_path / "whole")
    part = scene_from()
    part.run(tmp_path / "part", max_frames=2)  # grows in its second frame
    resumed = scene_from().run(tmp_path / "part", resume=True)
    assert resumed.state.alive.shape == whole.state.alive.shape
    for name in ("id", "r", "age", "w"):
        np.testing.assert_array_equal(living(resumed.state, name), living(whole.state, name))


def test_the_frame_loop_raises_or_leaves_growth_to_the_caller_by_its_policy():
    from nauticle_jax.frames import FrameRunner

    scene = scene_from()
    grow = FrameRunner(scene.program).run_frame(scene.params, scene.state, 0.0, 0.6)
    assert int(grow.state.counters["capacity_needed"]) == 13  # reported, not raised
    with pytest.raises(nj.CapacityError, match=re.escape("particle_system.capacity: 13")):
        FrameRunner(scene.program, on_overflow="raise").run_frame(
            scene.params, scene.state, 0.0, 0.6
        )
    with pytest.raises(ValueError, match="on_overflow"):
        FrameRunner(scene.program, on_overflow="ignore")


# Mirror walls with free slots: the lattice's corner particle is removed (its slot parked at
# the corner, where its mirror images would be neighbours of everything near it).
WALLED = """
simulation:
  case:
    workspace:
      constants:
        - h: 2
      particle_system:
        domain: {cell_size: 2|2, minimum: 0|0, maximum: 2|2, boundary: symmetric|symmetric}
        grid: {gid: 0, gpos: 0|0, gsize: 4|4, gip_dist: 1|1}
      fields:
        - w: 0
    equations:
      - shepard: w = sph_S(1, 1, 1, Wp52220, h)
  sink:
    condition: and(lt(elem(r,0,0), 1), lt(elem(r,1,0), 1))
  parameter_space:
    simulated_time: 0.002
    print_interval: 0.001
"""


def test_mirror_ghosts_come_from_living_particles_only():
    scene = Scene(case_from_text(WALLED))
    state = scene.run().state
    alive = np.asarray(state.alive)
    assert alive.sum() == 15 and not alive[0]
    r = living(state, "r")
    everything, _ = mirror_images(r, 0.0, 4.0)  # walls at 0 and 4 on both axes
    d = np.linalg.norm(r[:, None, :] - everything[None, :, :], axis=-1)
    scale = 1.0  # Wendland support h = 2: L = 1
    q = d / scale
    w = 7 / (4 * np.pi) * np.where(q < 2, (1 - q / 2) ** 4 * (2 * q + 1), 0.0)
    expected = np.sum(np.where(d > 1e-6, w, 0.0), axis=1) + 7 / (4 * np.pi)
    np.testing.assert_allclose(living(state, "w"), expected, rtol=1e-12)
