"""Integrator convergence on per-particle ODE scenes with analytic solutions (cases/*.yaml).

Orders are fitted from a log-log least-squares slope over several dt; tolerances are on
the fitted order. The scenes are the shipped cases, run through the public API.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import nauticle_jax as nj

CASES = "cases"


def fitted_order(dts, errors):
    """Slope of log(error) against log(dt)."""
    return float(np.polyfit(np.log(dts), np.log(errors), 1)[0])


def final_error(scene_file, dt, field, exact, t_end=1.0, precision="double"):
    scene = nj.load(f"{CASES}/{scene_file}", precision=precision,
                    overrides={"dt": dt, "simulated_time": t_end, "print_interval": t_end})
    result = scene.run()
    f = scene.fields(result.state)
    assert float(result.state.time) == t_end  # the output time is hit exactly
    return float(np.max(np.abs(np.asarray(f[field]) - np.asarray(f[exact]))))


def test_euler_is_first_order():
    dts = [0.02, 0.01, 0.005, 0.0025]
    errors = [final_error("exponential_decay.yaml", dt, "y", "y_exact") for dt in dts]
    assert 0.95 < fitted_order(dts, errors) < 1.05
    # the leading error term of Euler for y' = -k y at t=1 is dt k^2 t e^{-k t}/2, k up to ~4
    k = 2 * (1 + np.linspace(0, 1, 64, endpoint=False) + 0.5 / 64)
    leading = np.max(0.01 * k**2 * np.exp(-k) / 2)
    assert errors[1] == pytest.approx(leading, rel=0.1)


def test_midpoint_predictor_corrector_is_second_order():
    dts = [0.01, 0.005, 0.0025]
    errors = [final_error("damped_oscillators.yaml", dt, "x", "x_exact") for dt in dts]
    assert 1.95 < fitted_order(dts, errors) < 2.05


def _verlet_energy_history(dt, n_steps):
    scene = nj.load(f"{CASES}/harmonic_verlet.yaml", overrides={"dt": dt})

    def body(state, _):
        state = scene.step(scene.params, state)
        f = scene.fields(state)
        return state, (f["x"], f["energy"])

    final, (xs, energies) = jax.jit(lambda s: jax.lax.scan(body, s, None, length=n_steps))(
        scene.state)
    w = np.asarray(scene.fields(scene.state)["w"])
    return final, np.asarray(xs), np.asarray(energies), w


def test_velocity_verlet_energy_error_is_bounded_by_theory():
    dt = 0.05
    _, _, energies, w = _verlet_energy_history(dt, 2000)   # t = 100: 16-32 periods
    e0 = w**2 / 2
    rel = np.abs(energies / e0[None, :] - 1)
    bound = (w * dt) ** 2 / 4           # max relative energy error of velocity Verlet
    assert np.all(rel.max(axis=0) <= bound * 1.0001)
    assert np.all(rel.max(axis=0) >= bound * 0.97)        # the bound is attained (x = 0)
    # no secular drift: the mean energy error over the last five periods equals the first's
    for p in range(len(w)):
        window = int(round(5 * 2 * np.pi / (w[p] * dt)))
        first, last = rel[:window, p].mean(), rel[-window:, p].mean()
        assert last == pytest.approx(first, rel=0.02)


def test_velocity_verlet_is_second_order_in_position():
    errors = []
    dts = [0.04, 0.02, 0.01]
    for dt in dts:
        n = int(round(4.0 / dt))
        final, xs, _, w = _verlet_energy_history(dt, n)
        errors.append(np.max(np.abs(xs[-1] - np.cos(w * n * dt))))
    assert 1.95 < fitted_order(dts, errors) < 2.05


@pytest.mark.parametrize("precision,tol", [("single", 1e-4), ("double", 1e-12)])
def test_float32_and_float64_agree(precision, tol):
    ref = final_error("damped_oscillators.yaml", 0.005, "x", "x_exact")
    got = final_error("damped_oscillators.yaml", 0.005, "x", "x_exact", precision=precision)
    assert got == pytest.approx(ref, abs=tol)
    scene = nj.load(f"{CASES}/damped_oscillators.yaml", precision=precision)
    want = jnp.float32 if precision == "single" else jnp.float64
    assert all(v.dtype == want for v in scene.state.fields.values())


def _rk_errors(scheme, dts):
    from pathlib import Path

    from nauticle_jax.case import case_from_text
    from nauticle_jax.scene import Scene, apply_overrides

    path = Path(CASES) / "damped_oscillators_rk4.yaml"
    text = path.read_text().replace("scheme: rk4", f"scheme: {scheme}")
    out = []
    for dt in dts:
        case = apply_overrides(case_from_text(text, file=path),
                               {"dt": dt, "simulated_time": 1, "print_interval": 1})
        scene = Scene(case)
        f = scene.fields(scene.run().state)
        out.append((np.max(np.abs(np.asarray(f["x"]) - np.asarray(f["x_exact"]))),
                    np.max(np.abs(np.asarray(f["y"]) - np.asarray(f["y_exact"])))))
    return np.array(out)


@pytest.mark.parametrize("scheme,order,dts", [("rk4", 4, [0.02, 0.01, 0.005]),
                                               ("rk2", 2, [0.01, 0.005, 0.0025]),
                                               ("heun", 2, [0.01, 0.005, 0.0025]),
                                               ("euler", 1, [0.004, 0.002, 0.001])])
def test_runge_kutta_convergence_orders(scheme, order, dts):
    errors = _rk_errors(scheme, dts)
    assert order - 0.1 < fitted_order(dts, errors[:, 0]) < order + 0.15
    if scheme != "euler":   # the forced clock needs the stage times to keep its order
        assert order - 0.1 < fitted_order(dts, errors[:, 1]) < order + 0.3
