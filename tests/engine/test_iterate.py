"""Iterate blocks: a group of equations repeated inside a step until a condition holds."""

import re

import jax
import numpy as np
import pytest

import nauticle_jax as nj
from nauticle_jax.case import case_from_text
from nauticle_jax.cli import main
from nauticle_jax.errors import CaseError
from nauticle_jax.scene import Scene, apply_overrides
from sfl import SFLError

# Newton's iteration x <- (x + a/x)/2 for sqrt(a), one root per particle (a in [2, 9.5]).
NEWTON = """
simulation:
  case:
    workspace:
      constants:
        - a0: 2
        - tol: 1e-14
      variables:
        - dt: 0.1
      particle_system:
        domain: {cell_size: 1, minimum: 0, maximum: 16, boundary: cutoff}
        grid: {gid: 0, gpos: 0, gsize: 16, gip_dist: 1}
      fields:
        - a: a0 + r/2
        - x: 1
        - x_prev: 0
    equations:
      - guess: x = 1
      - iterate:
          name: root
          max_iterations: 50
          until: lte(fmax(abs(x - x_prev)), tol*fmax(x))
          equations:
            - keep: x_prev = x
            - newton: x = (x + a/x)/2
  parameter_space:
    simulated_time: 0.1
    print_interval: 0.1
"""


def scene_from(text, **overrides):
    return Scene(apply_overrides(case_from_text(text), overrides))


def roots(scene, state):
    fields = scene.fields(state)
    return np.asarray(fields["x"]), np.asarray(fields["a"])


def test_newton_iteration_reaches_sqrt_a_to_1e_12_within_its_limit():
    scene = scene_from(NEWTON)
    state = jax.jit(scene.step)(scene.params, scene.state)
    x, a = roots(scene, state)
    np.testing.assert_allclose(x, np.sqrt(a), rtol=0, atol=1e-12)
    assert int(state.counters["unconverged:root"]) == 0


def test_an_iteration_that_cannot_converge_is_counted_and_reported(tmp_path, capsys):
    # 3 Newton passes from x = 1 (every step) cannot reach 1e-14 for a up to 9.5
    text = NEWTON.replace("max_iterations: 50", "max_iterations: 3").replace(
        "simulated_time: 0.1", "simulated_time: 0.5"
    )
    scene = scene_from(text)
    result = scene.run(tmp_path / "api")
    assert result.unconverged == {"root": 5}  # every one of the 5 steps
    seen = []
    scene.run(progress=seen.append)
    assert [info.unconverged for info in seen] == [{"root": 1}] * 5
    path = tmp_path / "scene.yaml"
    path.write_text(text)
    assert main(["run", str(path), "-o", str(tmp_path / "cli"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "iterate block 'root' did not converge in 5 of the run's steps" in out
    log = (tmp_path / "cli" / "run.log").read_text()
    assert log.count("iterate block 'root' reached max_iterations") == 5


def test_converged_blocks_report_nothing():
    result = scene_from(NEWTON).run()
    assert result.unconverged == {}


def test_the_differentiable_form_gives_the_forward_values_and_exact_gradients():
    scene = scene_from(NEWTON)
    forward = scene.program.step(scene.params, scene.state)
    scanned = scene.program.step(scene.params, scene.state, differentiable=True)
    np.testing.assert_array_equal(np.asarray(forward.fields["x"]), np.asarray(scanned.fields["x"]))
    roll = nj.Rollout(scene, steps=1, observables={"x": "fsum(x)"})
    grad = jax.grad(lambda p: roll(p)["x"][0])(scene.params)["a0"]
    _, a = roots(scene, scene.state)
    np.testing.assert_allclose(float(grad), np.sum(0.5 / np.sqrt(a)), rtol=1e-10)


@pytest.mark.parametrize(
    "old, new, message",
    [
        (
            "- newton: x = (x + a/x)/2",
            "- newton: r = r + 0*x",
            "inside an iterate block cannot move the particles",
        ),
        (
            "until: lte(fmax(abs(x - x_prev)), tol*fmax(x))",
            "until: lte(abs(x - x_prev), tol)",
            "must be one value (true or false) for the whole scene",
        ),
        (
            "          max_iterations: 50\n",
            "          max_iterations: 0\n",
            "max_iterations must be a whole number >= 1",
        ),
        (
            "          until: lte(fmax(abs(x - x_prev)), tol*fmax(x))\n",
            "",
            "an iterate block needs 'until'",
        ),
        (
            "- newton: x = (x + a/x)/2",
            "- newton: x = (x + a/x)/2 + 0*urand(0, 1)",
            "cannot draw random numbers",
        ),
        (
            "- keep: x_prev = x",
            "- keep: x_prev = x\n            - iterate: {name: inner, until: 1, "
            "equations: [{k: x = x}]}",
            "cannot stand inside another iterate block",
        ),
    ],
)
def test_bad_iterate_blocks_are_reported(old, new, message):
    text = NEWTON.replace(old, new)
    assert text != NEWTON
    with pytest.raises((CaseError, SFLError), match=re.escape(message)):
        scene = scene_from(text)
        scene.check()


def test_newton_in_float32_converges_to_float32_round_off():
    case = apply_overrides(case_from_text(NEWTON), {"tol": 1e-6})
    scene = Scene(case, "single")
    state = jax.jit(scene.step)(scene.params, scene.state)
    x, a = roots(scene, state)
    assert x.dtype == np.float32
    np.testing.assert_allclose(x, np.sqrt(a.astype(np.float64)), rtol=4e-7)
    assert int(state.counters["unconverged:root"]) == 0


def test_a_variable_dt_scene_with_an_iterate_block_has_a_fixed_dt_form():
    text = NEWTON.replace(
        "      - guess: x = 1\n", "      - guess: x = 1\n      - step: dt = 0.1\n"
    )
    scene = scene_from(text)
    assert scene.plan.dt_mode == "variable"
    roll = nj.Rollout(scene, steps=1, observables={"x": "fsum(x)"}, dt=0.1)
    _, a = roots(scene, scene.state)
    np.testing.assert_allclose(float(roll(scene.params)["x"][0]), np.sum(np.sqrt(a)), rtol=1e-14)
