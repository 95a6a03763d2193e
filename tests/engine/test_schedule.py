"""Differentiating a variable-dt scene on its own time steps (nauticle_jax/schedule.py).

A run records its steps; the rollout replays them as a fixed schedule. Checked: the replay
is the run (Taylor-Green, L/dx = 50, t <= 0.1, float64); gradients on the replayed schedule
match central differences of the same replay, with the dt rule held fixed or followed;
fits recover the constant that made the data on the scene's own steps (the Taylor-Green
viscosity from the run's own energy.txt, issue 16; a decay rate whose dt rule depends on
it, which needs the schedule recorded again).
"""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import nauticle_jax as nj
from nauticle_jax.case import case_from_text
from nauticle_jax.cli import main
from nauticle_jax.rollout import Rollout
from nauticle_jax.scene import Scene

TGV = "cases/taylor_green_coarse.yaml"
ENERGY = "fsum(mass*transpose(v)*v)/2/E0"

# y' = -k y (explicit Euler) with a dt rule that depends on k
DECAY = """
simulation:
  case:
    workspace:
      constants:
        - k: 1
      variables:
        - dt: 0.05
        - T: 0
        - y: 1
    equations:
      - clock: T = T + dt
      - decay: y = y - k*y*dt
      - rule: dt = 0.3/(1 + k)
  parameter_space:
    simulated_time: 1
    print_interval: 0.25
  output:
    data: y
    time: T
    file: y.txt
    condition: write_case
"""


def central_difference(loss, params, name, rel=1e-6):
    h = rel * abs(float(params[name]))
    plus = float(loss({**params, name: params[name] + h}))
    minus = float(loss({**params, name: params[name] - h}))
    return (plus - minus) / (2 * h)


def run_series(scene, **kw):
    """The run's output rows (time, value), and the result."""
    res = scene.run(None, **kw)
    return np.concatenate([frame[0] for frame in res.series]), res


def test_replay_equals_the_run():
    scene = nj.load(TGV, overrides={"simulated_time": 0.1})
    rows, res = run_series(scene)
    roll = Rollout(scene, t_end=0.1, observables={"E": ENERGY})
    sched = roll.schedule
    assert sched.steps == res.steps and sched.frames == 2
    # the frames end exactly on the output times, each on a shortened step
    ends = np.nonzero(sched.last)[0]
    assert list(roll.times[ends]) == [0.05, 0.1]
    np.testing.assert_allclose(rows[:, 0], [0.05, 0.1], rtol=1e-14)
    assert sched.dt[ends[0]] < sched.dt[ends[0] - 1]
    series = np.asarray(roll(scene.params)["E"])
    np.testing.assert_allclose(series[ends], rows[:, 1], rtol=0, atol=1e-12)
    final = roll.final_state(scene.params)
    for name in ("r", "v", "rho"):
        diff = np.abs(np.asarray(final.fields[name]) - np.asarray(res.state.fields[name])).max()
        assert diff <= 1e-12, name
    assert float(final.time) == 0.1 and int(final.step) == res.steps


@pytest.fixture(scope="module")
def small_tgv():
    return nj.load(TGV, overrides={"dx": "L/20"})


@pytest.mark.parametrize("dt_rule", ["hold", "differentiate"])
def test_gradient_on_the_replayed_schedule_matches_finite_differences(small_tgv, dt_rule):
    roll = Rollout(small_tgv, t_end=0.1, observables={"E": ENERGY}, every=5, dt_rule=dt_rule)
    assert roll.schedule.frames == 2 and roll.records == -(-roll.steps // 5)
    weights = jnp.linspace(1.0, 2.0, roll.records)
    loss = nj.jit(lambda p: jnp.sum(weights * roll(p)["E"]))
    grad = nj.jit(jax.grad(loss))(small_tgv.params)
    # c sets the rule's acoustic limit 0.2 h/c: held, c enters through the pressure only;
    # followed, also through every step's length (measured: dloss/dc = -0.0129 held,
    # +0.0348 followed; the finite differences of each replay agree with its own)
    for name in ("nu", "c"):
        fd = central_difference(loss, small_tgv.params, name)
        assert float(grad[name]) == pytest.approx(fd, rel=1e-6), name


def test_a_rollout_of_a_variable_dt_scene_needs_t_end_a_schedule_or_dt(small_tgv):
    with pytest.raises(nj.GradientError, match="t_end=.*fixed-dt form"):
        Rollout(small_tgv, steps=10, observables=[ENERGY])
    roll = Rollout(small_tgv, t_end=0.05, observables={"E": ENERGY})
    part = Rollout(small_tgv, schedule=roll.schedule, steps=7, observables={"E": ENERGY})
    np.testing.assert_array_equal(part.times, roll.times[:7])
    np.testing.assert_allclose(
        np.asarray(part(small_tgv.params)["E"]), np.asarray(roll(small_tgv.params)["E"])[:7]
    )
    with pytest.raises(ValueError, match="schedule="):
        Rollout(small_tgv, schedule=roll.schedule, dt=5e-4, steps=7)
    # records every 4 steps in windows of 2 records: the last record covers the steps left
    # (padded with inactive ones), the values are those of the plain replay
    sparse = Rollout(
        small_tgv, schedule=roll.schedule, every=4, window=2, observables={"E": ENERGY}
    )
    assert roll.steps % 4 and sparse.records == -(-roll.steps // 4)
    at = np.minimum(np.arange(4, 4 * sparse.records + 1, 4), roll.steps) - 1
    np.testing.assert_array_equal(sparse.times, roll.times[at])
    np.testing.assert_allclose(
        np.asarray(sparse(small_tgv.params)["E"]),
        np.asarray(roll(small_tgv.params)["E"])[at],
        rtol=1e-13,
    )


def decay_target(scene):
    rows, _ = run_series(scene)
    return nj.Target(rows[:, 0], rows[:, 1], "the run's y.txt")


def test_fit_follows_a_dt_rule_that_depends_on_the_fitted_constant():
    scene = Scene(case_from_text(DECAY))
    target = decay_target(scene)  # k = 1: dt = 0.15, 9 steps to t = 1
    # the rule followed: the recorded step counts hold at k = 1, and k is recovered exactly
    result = nj.fit(scene, {"k": 0.5}, target, "y", optimizer="lbfgs", dt_rule="differentiate")
    assert result.values["k"] == pytest.approx(1.0, rel=1e-9)
    assert result.converged and "the fitted values take the same steps" in result.message
    assert result.schedule is not None and result.schedule.steps == 9
    # the rule held: each round fits on the steps of the previous round's values (k = 0.5
    # first: dt = 0.2), converging on k = 1 round by round, but not in 3 rounds
    held = nj.fit(scene, {"k": 0.5}, target, "y", optimizer="lbfgs", rounds=3)
    assert "recorded 3 times" in held.time_steps
    first = [h["params"]["k"] for h in held.history if h["round"] == 1][-1]
    assert abs(held.values["k"] - 1) < 0.1 * abs(first - 1)
    assert not held.converged and "other steps" in held.message


def test_fit_command_fits_a_variable_dt_scene_on_its_own_steps(tmp_path, capsys):
    # the recipe, small: L/dx = 20 to t = 0.05 in two frames, the run's energy.txt
    # fitted without --dt
    sets = ["--set", "dx=L/20", "--set", "print_interval=0.025"]
    run = ["run", TGV, *sets, "--set", "simulated_time=0.05", "-o", str(tmp_path / "run")]
    assert main(run) == 0
    code = main(
        [
            "fit",
            TGV,
            *sets,
            "--param",
            "nu=0.008",
            "--target",
            str(tmp_path / "run" / "energy.txt"),
            "--observable",
            ENERGY,
            "--gtol",
            "1e-8",
            "-o",
            str(tmp_path / "fit"),
            "--no-plot",
        ]
    )
    assert code == 0
    out = json.loads((tmp_path / "fit" / "fit.json").read_text())
    assert out["fitted"]["nu"] == pytest.approx(0.005, rel=1e-4)
    assert out["final_loss"] < 1e-14
    assert out["time_steps"].startswith("the scene's own steps")
    assert "time steps: the scene's own" in capsys.readouterr().out


@pytest.mark.slow
def test_fit_recovers_the_viscosity_from_the_runs_own_energy_history():
    """Issue 16's acceptance: L/dx = 50, the run's own E/E0 at t = 0.05 and 0.1 (its
    energy.txt), L-BFGS from nu = 0.01 on the scene's own steps."""
    scene = nj.load(TGV, overrides={"simulated_time": 0.1})
    target = nj.Target(*run_series(scene)[0].T)
    result = nj.fit(scene, {"nu": 0.01}, target, ENERGY, optimizer="lbfgs", gtol=1e-8)
    assert result.values["nu"] == pytest.approx(0.005, rel=0.005)
    # round-off level: this scene amplifies round-off to ~3e-8 in E/E0 by t = 0.1 (README)
    assert result.history[-1]["loss"] < 1e-14
    assert "the fitted values take the same steps" in result.message
