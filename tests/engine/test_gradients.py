"""Gradients of rollouts against central finite differences, guards, and fitting.

All in float64. The relative error of each gradient against a central difference with a
relative step of 1e-6 is asserted below 1e-6 (the difference's own truncation error is
~1e-10 relative, round-off ~1e-9).
"""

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


def central_difference(loss, params, name, rel=1e-6):
    h = rel * abs(float(params[name]))
    plus = float(loss({**params, name: params[name] + h}))
    minus = float(loss({**params, name: params[name] - h}))
    return (plus - minus) / (2 * h)


@pytest.fixture(scope="module")
def tgv():
    return nj.load(TGV, overrides={"dx": "L/20"})


def test_taylor_green_gradient_matches_finite_differences(tgv):
    roll = Rollout(tgv, steps=30, observables={"E": ENERGY}, dt=5e-4, every=5)
    weights = jnp.linspace(1.0, 2.0, roll.records)
    loss = nj.jit(lambda p: jnp.sum(weights * roll(p)["E"]))
    grad = nj.jit(jax.grad(loss))(tgv.params)
    for name in ("nu", "c"):
        fd = central_difference(loss, tgv.params, name)
        assert float(grad[name]) == pytest.approx(fd, rel=1e-6), name


def test_gradient_through_neighbour_list_rebuilds(tgv):
    from pathlib import Path

    text = (
        Path(TGV)
        .read_text()
        .replace("boundary: periodic|periodic", "boundary: periodic|periodic\n          skin: 1e-4")
    )
    text = text.replace("- dx: L/50", "- dx: L/20")  # a tiny skin: rebuilds every few steps
    scene = Scene(case_from_text(text, file=Path(TGV)))
    roll = Rollout(scene, steps=40, observables={"E": ENERGY}, dt=5e-4, every=40)
    final = roll.final_state(scene.params)
    moved = np.abs(
        np.asarray(final.neighbours.reference) - np.asarray(scene.state.neighbours.reference)
    ).max()
    assert moved > 0  # the list was rebuilt during the rollout
    loss = nj.jit(lambda p: roll(p)["E"][-1])
    grad = nj.jit(jax.grad(loss))(scene.params)
    fd = central_difference(loss, scene.params, "nu")
    assert float(grad["nu"]) == pytest.approx(fd, rel=1e-6)


@pytest.fixture(scope="module")
def oscillators():
    return nj.load("cases/kuramoto_q046.yaml", overrides={"n": 6, "Delta": 0.2, "K": 4.0})


def test_coupled_oscillator_gradient_matches_finite_differences(oscillators):
    roll = Rollout(oscillators, steps=60, observables=["R"], every=6)
    loss = nj.jit(lambda p: jnp.sum(roll(p)["R"] ** 2))
    grad = nj.jit(jax.grad(loss))(oscillators.params)
    for name in ("K", "m"):
        fd = central_difference(loss, oscillators.params, name)
        assert float(grad[name]) == pytest.approx(fd, rel=1e-6), name


def test_variable_dt_scenes_need_the_fixed_dt_form(tgv):
    with pytest.raises(nj.GradientError, match="fixed-dt form"):
        Rollout(tgv, steps=10, observables=[ENERGY])


def test_non_finite_gradient_names_the_parameter_and_the_time():
    text = """
simulation:
  case:
    workspace:
      constants:
        - k: 1
      variables:
        - dt: 0.1
        - T: 0
        - y: 1
    equations:
      - clock: T = T + dt
      - fall: y = max(1 - k*T, 0)
"""
    scene = Scene(case_from_text(text))
    times = np.arange(1, 16) * 0.1
    target = nj.Target(times, np.maximum(1 - 0.8 * times, 0) ** 0.5)
    with pytest.raises(nj.GradientError, match=r"'k'.*t = 1\b"):
        nj.fit(scene, {"k": 0.9}, target, "sqrt(y)", steps=3)


def test_fit_recovers_viscosity_within_one_percent(tgv):
    roll = Rollout(tgv, steps=60, observables={"E": ENERGY}, dt=5e-4, every=6)
    target = nj.Target(roll.times, np.asarray(roll(tgv.params)["E"]))  # nu = 0.005
    result = nj.fit(tgv, {"nu": 0.01}, target, ENERGY, dt=5e-4, optimizer="lbfgs", steps=25)
    assert result.values["nu"] == pytest.approx(0.005, rel=0.01)
    assert result.history[-1]["loss"] < 1e-3 * result.history[0]["loss"]


def test_fit_recovers_coupling_within_two_percent():
    # 36 oscillators, every pair coupled (Delta = 0.6), IC 1: R(t) over t = 10 is a smooth,
    # single-minimum function of K around K = 8 (checked on K = 4 ... 10)
    scene = nj.load("cases/kuramoto_q046.yaml", overrides={"n": 6, "K": 8.0, "ic": 1})
    roll = Rollout(scene, steps=100, observables=["R"], every=5)
    target = nj.Target(roll.times, np.asarray(roll(scene.params)["R"]))
    result = nj.fit(scene, {"K": 6.5}, target, "R", optimizer="lbfgs", steps=25)
    assert result.values["K"] == pytest.approx(8.0, rel=0.02)


def test_fit_command_reads_a_csv_target_and_writes_results(tmp_path, tgv, capsys):
    roll = Rollout(tgv, steps=40, observables={"E": ENERGY}, dt=5e-4, every=8)
    data = np.column_stack([roll.times, np.asarray(roll(tgv.params)["E"])])
    csv = tmp_path / "energy.csv"
    np.savetxt(csv, data, delimiter=",", header="time,E", comments="")
    code = main(
        [
            "fit",
            TGV,
            "--set",
            "dx=L/20",
            "--param",
            "nu=0.008",
            "--target",
            str(csv),
            "--observable",
            ENERGY,
            "--dt",
            "5e-4",
            "--steps",
            "15",
            "-o",
            str(tmp_path / "fit"),
        ]
    )
    assert code == 0
    import json

    fitted = json.loads((tmp_path / "fit" / "fit.json").read_text())["fitted"]["nu"]
    assert fitted == pytest.approx(0.005, rel=0.01)
    assert (tmp_path / "fit" / "fit.png").is_file()
    assert "iter" in capsys.readouterr().out


def test_checkpointing_reduces_gradient_memory(tgv):
    def loss_of(roll):
        return lambda p: roll(p)["E"][-1]

    plain = Rollout(tgv, steps=40, observables={"E": ENERGY}, dt=5e-4, checkpoint=None)
    stepwise = Rollout(tgv, steps=40, observables={"E": ENERGY}, dt=5e-4, checkpoint="step")
    assert (
        stepwise.memory(loss_of(stepwise))["temp_bytes"]
        < plain.memory(loss_of(plain))["temp_bytes"]
    )
    g1 = nj.jit(jax.grad(loss_of(plain)))(tgv.params)["nu"]
    g2 = nj.jit(jax.grad(loss_of(stepwise)))(tgv.params)["nu"]
    assert float(g1) == pytest.approx(float(g2), rel=1e-12)


def test_a_rollout_whose_neighbour_list_overflows_raises_instead_of_returning_a_gradient(tgv):
    # 4 neighbours per particle where the scene has ~28: the list is incomplete from the start
    roll = Rollout(tgv, steps=5, observables={"E": ENERGY}, dt=5e-4, neighbour_capacity=4)
    assert roll.neighbours.capacity == 4
    with pytest.raises(nj.CapacityError, match="neighbour list overflowed in a rollout"):
        roll(tgv.params)
    with pytest.raises(nj.CapacityError, match="Rollout\\(..., neighbour_capacity=K\\)"):
        jax.grad(lambda p: roll(p)["E"][-1])(tgv.params)
    # with the scene's own list the same rollout gives a finite gradient
    ok = Rollout(tgv, steps=5, observables={"E": ENERGY}, dt=5e-4)
    grad = jax.grad(lambda p: ok(p)["E"][-1])(tgv.params)
    assert np.isfinite(float(grad["nu"]))
