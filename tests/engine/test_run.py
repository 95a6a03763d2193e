"""The run loop: output schedule, resume, compile-once, what the plan leaves out, hot start."""

import h5py
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import nauticle_jax as nj
from nauticle_jax import neighbours
from nauticle_jax.case import case_from_text
from nauticle_jax.scene import Scene

WALK = """
simulation:
  case:
    workspace:
      constants:
        - sigma: 0.5
      variables:
        - dt: 0.03
        - T: 0
      particle_system:
        domain: {cell_size: 1|1, minimum: 0|0, maximum: 4|4, boundary: cutoff|cutoff}
        grid: {gid: 0, gpos: 0|0, gsize: 4|4, gip_dist: 1|1}
      fields:
        - x: 0
        - v: 0
    equations:
      - walk: x = x + v*dt + sigma*nrand(0, sqrt(dt))
      - drag: v = euler(v, -x, dt)
      - clock: T = T + dt
  parameter_space:
    simulated_time: 1
    print_interval: 0.1
  output:
    data: fmean(x)
    time: T
    file: mean.txt
    condition: write_case
"""


def scene_from(text, **overrides):
    from nauticle_jax.scene import apply_overrides

    return Scene(apply_overrides(case_from_text(text), overrides))


def frames(path):
    with h5py.File(path / "scene.h5") as f:
        return {
            "time": f["frames/time"][...],
            "step": f["frames/step"][...],
            "x": f["frames/fields/x"][...],
            "T": f["frames/variables/T"][...],
        }


def test_output_times_land_exactly_on_print_interval_multiples(tmp_path):
    scene = scene_from(WALK)
    scene.run(tmp_path)
    got = frames(tmp_path)
    np.testing.assert_array_equal(got["time"], [0] + [round(0.1 * k, 12) for k in range(1, 11)])
    # dt = 0.03 does not divide 0.1: each frame is 3 full steps and one of 0.01
    np.testing.assert_array_equal(np.diff(got["step"]), 4)
    # the user's clock T = T + dt also lands on the output times (to round-off)
    np.testing.assert_allclose(got["T"], got["time"], atol=1e-12)
    rows = np.loadtxt(tmp_path / "mean.txt")
    np.testing.assert_allclose(rows[:, 0], got["time"][1:], atol=1e-12)
    np.testing.assert_allclose(rows[:, 1], got["x"][1:].mean(axis=1), rtol=1e-12)


def test_variable_dt_frames_land_exactly(tmp_path):
    text = WALK.replace(
        "      - clock: T = T + dt", "      - clock: T = T + dt\n      - adapt: dt = 0.02 + 0.01*T"
    )
    scene = scene_from(text)
    assert scene.plan.dt_mode == "variable"
    scene.run(tmp_path, vtk=False)
    got = frames(tmp_path)
    np.testing.assert_allclose(got["time"], np.arange(11) * 0.1, atol=1e-15)
    np.testing.assert_allclose(got["T"], got["time"], atol=1e-12)


def test_partial_last_frame_and_one_trace(tmp_path):
    scene = scene_from(WALK, simulated_time="0.95")
    result = scene.run()
    assert result.times[-1] == 0.95 and len(result.times) == 10
    assert float(result.state.time) == 0.95
    # frames of 4 steps and a last one of 2 reuse one compiled program
    assert scene.program.trace_count == 1


def test_resume_equals_uninterrupted_run(tmp_path):
    full, part = tmp_path / "full", tmp_path / "part"
    scene_from(WALK).run(full)
    stopped = scene_from(WALK).run(part, max_frames=4)
    assert stopped.frames == 4
    scene_from(WALK).run(part, resume=True)
    a, b = frames(full), frames(part)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])  # bit for bit, random draws included
    np.testing.assert_array_equal(np.loadtxt(full / "mean.txt"), np.loadtxt(part / "mean.txt"))


def test_resumed_sph_run_continues_with_the_same_neighbour_list(tmp_path):
    """A Taylor-Green run (neighbours rebuilt every ~10 steps, frames of ~16) stopped after two
    frames and resumed equals the uninterrupted run bit for bit: the checkpoint keeps the
    list's reference positions, and the resumed run rebuilds that list, not one of the
    checkpoint's positions (whose other column order changes the sums' round-off)."""
    overrides = {"dx": "L/16", "simulated_time": "0.1", "print_interval": "0.02"}
    full, part = tmp_path / "full", tmp_path / "part"
    whole = nj.load("cases/taylor_green.yaml", overrides=overrides)
    whole.run(full, vtk=False)
    nj.load("cases/taylor_green.yaml", overrides=overrides).run(part, vtk=False, max_frames=2)
    with h5py.File(part / "scene.h5") as f:
        reference = f["checkpoint/neighbours/reference"][...]
        positions = f["checkpoint/fields/r"][...]
    assert np.max(np.abs(reference - positions)) > 0  # the list was built before the stop
    nj.load("cases/taylor_green.yaml", overrides=overrides).run(part, vtk=False, resume=True)
    with h5py.File(full / "scene.h5") as a, h5py.File(part / "scene.h5") as b:
        assert a["frames/time"].shape == b["frames/time"].shape == (6,)
        for name in a["frames/fields"]:
            np.testing.assert_array_equal(a[f"frames/fields/{name}"], b[f"frames/fields/{name}"])


def test_resumed_refined_run_continues_with_the_patched_neighbour_list(tmp_path):
    """Splits in every step patch the list (neighbours.update_placed: the same pairs as a
    rebuild, in another column order); the checkpoint keeps those columns, so a run stopped
    after a frame and resumed equals the uninterrupted run bit for bit."""
    overrides = {
        "dx": "L/24",
        "w": "0.3*L",
        "slots": "1600",
        "every": "1",
        "simulated_time": "0.075",
        "print_interval": "0.0375",  # in a spell of patches (a rebuild at 0.0338 and 0.0426)
    }
    full, part = tmp_path / "full", tmp_path / "part"
    scene = "cases/taylor_green_refined.yaml"
    nj.load(scene, overrides=overrides).run(full, vtk=False)
    stopped = nj.load(scene, overrides=overrides)
    stopped.run(part, vtk=False, max_frames=1)
    with h5py.File(part / "scene.h5") as f:
        saved = {k: f[f"checkpoint/neighbours/{k}"][...] for k in ("idx", "reference", "alive")}
        k, g, cells = (int(x) for x in f["checkpoint/neighbours/sizes"][...])
    spec = stopped.program.interactions.spec
    rebuilt = neighbours.allocate_sized(spec, saved["reference"], saved["alive"], k, g, cells)
    assert not np.array_equal(np.asarray(rebuilt.idx), saved["idx"])  # a patched list
    nj.load(scene, overrides=overrides).run(part, vtk=False, resume=True)
    with h5py.File(full / "scene.h5") as a, h5py.File(part / "scene.h5") as b:
        assert a["frames/time"].shape == b["frames/time"].shape == (3,)
        for name in a["frames/fields"]:
            np.testing.assert_array_equal(a[f"frames/fields/{name}"], b[f"frames/fields/{name}"])


def test_compiled_step_traced_once_per_run():
    scene = nj.load("cases/damped_oscillators.yaml")
    scene.run()
    assert scene.program.trace_count == 1


def test_scene_without_interactions_builds_no_neighbour_list(monkeypatch):
    import jax_md.partition

    def forbidden(*args, **kwargs):
        raise AssertionError("a neighbour list was built")

    monkeypatch.setattr(jax_md.partition, "neighbor_list", forbidden)
    scene = nj.load("cases/damped_oscillators.yaml")
    assert not scene.plan.needs_neighbours
    assert scene.state.neighbours is None and scene.program.interactions is None
    scene.run(max_frames=2)


def test_plan_carries_only_what_is_written():
    scene = nj.load("cases/damped_oscillators.yaml")
    assert set(scene.state.fields) == {"x", "v", "a", "x_exact"}  # w and r are frozen
    assert scene.program.frozen_names == ("r", "w")
    assert scene.plan.history == ("v", "x")  # corrector's operands
    assert scene.state.key is None and scene.state.alive is None


def test_params_are_differentiable_leaves():
    scene = nj.load("cases/exponential_decay.yaml", overrides={"dt": 0.01})
    assert set(scene.params) == {"k0"}

    def y_final(k0):
        state = scene.init({"k0": k0})
        state = jax.lax.fori_loop(0, 100, lambda i, s: scene.step({"k0": k0}, s), state)
        return scene.fields(state, {"k0": k0})["y"][0]

    k = 2 * (1 + 0.5 / 64)  # the first particle sits at r = 1/128
    g = jax.grad(y_final)(jnp.asarray(2.0))
    # y = (1 - k dt)^n with k = k0 (1 + r): dy/dk0 = -n dt (1 + r) (1 - k dt)^(n-1)
    expected = -100 * 0.01 * (1 + 0.5 / 64) * (1 - k * 0.01) ** 99
    assert float(g) == pytest.approx(expected, rel=1e-10)


STATIC = """
simulation:
  case:
    workspace:
      constants:
        - n: 4
        - k0: 1
        - k1: 2*k0
      particle_system:
        domain: {cell_size: 1, minimum: 0, maximum: 8, boundary: cutoff}
        grid: {gpos: 0, gsize: n, gip_dist: 1}
      fields:
        - y: 1
    equations:
      - decay: y = euler(y, -k1*y, dt)
"""


def test_constants_split_into_static_parameters_and_derived():
    scene = Scene(case_from_text(STATIC))
    assert scene.plan.static_constants == ("n",)  # it sets the grid size
    assert scene.plan.param_names == ("k0",)
    assert scene.plan.derived_constants == ("k1",)  # recomputed from k0 inside the step
    assert scene.plan.n == 4
    with pytest.raises(nj.StaticParameterError, match="decide shapes"):
        scene.program.constants({"k0": 1.0, "n": 5.0})
    # derived constants follow their parameter under grad: d/dk0 of one Euler step
    g = jax.grad(lambda k0: scene.step({"k0": k0}, scene.state).fields["y"][0])(1.0)
    assert float(g) == pytest.approx(-2 * 0.001)


def test_hot_start_from_hdf5_continues_the_run(tmp_path):
    first = tmp_path / "first"
    scene_from(WALK, simulated_time="0.5").run(first)
    hot = WALK.replace(
        "simulation:\n", f"simulation:\n  initial_condition:\n    file: {first / 'scene.h5'}\n"
    )
    scene = scene_from(hot)
    assert float(scene.state.time) == pytest.approx(0.5)
    np.testing.assert_array_equal(np.asarray(scene.state.fields["x"]), frames(first)["x"][-1])
    assert float(scene.state.variables["T"]) == pytest.approx(0.5)
    result = scene.run()
    assert result.times[0] == pytest.approx(0.6) and result.times[-1] == 1.0


def test_hot_start_from_vtk_restores_particle_fields(tmp_path):
    first = tmp_path / "first"
    scene_from(WALK, simulated_time="0.2").run(first)
    hot = WALK.replace(
        "simulation:\n", f"simulation:\n  initial_condition:\n    file: {first / 'step_0002.vtk'}\n"
    )
    scene = scene_from(hot)
    np.testing.assert_allclose(
        np.asarray(scene.state.fields["x"]), frames(first)["x"][-1], rtol=1e-15
    )


DRIFT = """
simulation:
  case:
    workspace:
      variables:
        - dt: 0.1
        - T: 0
      particle_system:
        domain: {cell_size: 1|1, minimum: 0|0, maximum: 2|2, boundary: periodic|periodic}
        grid: {gpos: 0|0, gsize: 2|2, gip_dist: 1|1}
      fields:
        - v: 1.3|-0.7
        - start: r
        - unwrapped: r
    equations:
      - move: r = euler(r, v, dt)
      - clock: T = T + dt
      - unwrap: unwrapped = r + 2*periodic_jump
  parameter_space:
    simulated_time: 5
    print_interval: 1
"""


def test_periodic_jump_counts_wraps_and_unwraps_positions():
    scene = scene_from(DRIFT)
    f = scene.fields(scene.run().state)
    r, start = np.asarray(f["r"]), np.asarray(f["start"])
    assert np.all((r >= 0) & (r < 2))  # wrapped into the box
    expected = start + 5 * np.array([1.3, -0.7])  # 50 steps of 0.1
    np.testing.assert_allclose(np.asarray(f["unwrapped"]), expected, atol=1e-12)
    assert np.abs(np.asarray(f["periodic_jump"])).max() >= 3  # several wraps on x


def test_runs_with_other_params_reuse_the_program_and_rebuild_the_initial_state():
    scene = nj.load("cases/exponential_decay.yaml")
    first = scene.run()
    traces = scene.program.trace_count
    second = scene.run(params={"k0": 1.0})  # a Python float: cast, not retraced
    assert scene.program.trace_count == traces
    y1, y2 = (np.asarray(scene.fields(r.state)["y"]) for r in (first, second))
    assert np.all(y2 > y1)  # slower decay with k0 = 1
    other = nj.load("cases/exponential_decay.yaml", overrides={"k0": 1.0}).run()
    np.testing.assert_allclose(y2, np.asarray(other.state.fields["y"]), rtol=1e-14)
