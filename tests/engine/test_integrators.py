"""Integrator convergence on per-particle ODE scenes with analytic solutions (cases/*.yaml).

Orders are fitted from a log-log least-squares slope over several dt; tolerances are on
the fitted order. The scenes are the shipped cases, run through the public API.
"""

import jax
import numpy as np
import pytest

import nauticle_jax as nj

CASES = "cases"


def fitted_order(dts, errors):
    """Slope of log(error) against log(dt)."""
    return float(np.polyfit(np.log(dts), np.log(errors), 1)[0])


def final_error(scene_file, dt, field, exact, t_end=1.0, precision="double"):
    scene = nj.load(
        f"{CASES}/{scene_file}",
        precision=precision,
        overrides={"dt": dt, "simulated_time": t_end, "print_interval": t_end},
    )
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
        scene.state
    )
    w = np.asarray(scene.fields(scene.state)["w"])
    return final, np.asarray(xs), np.asarray(energies), w


def test_velocity_verlet_energy_error_is_bounded_by_theory():
    dt = 0.05
    _, _, energies, w = _verlet_energy_history(dt, 2000)  # t = 100: 16-32 periods
    e0 = w**2 / 2
    rel = np.abs(energies / e0[None, :] - 1)
    bound = (w * dt) ** 2 / 4  # max relative energy error of velocity Verlet
    assert np.all(rel.max(axis=0) <= bound * 1.0001)
    assert np.all(rel.max(axis=0) >= bound * 0.97)  # the bound is attained (x = 0)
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


def midpoint_reference(w, zeta, dt, n_steps):
    """NumPy float64 explicit midpoint for x'' = -w^2 x - 2 zeta w x', x(0) = 1, x'(0) = 0."""
    x, v = np.ones_like(w), np.zeros_like(w)
    for _ in range(n_steps):
        a = -(w**2) * x - 2 * zeta * w * v
        x_half, v_half = x + v * dt / 2, v + a * dt / 2
        a_half = -(w**2) * x_half - 2 * zeta * w * v_half
        x, v = x + v_half * dt, v + a_half * dt
    return x


@pytest.mark.parametrize("precision,dtype", [("single", np.float32), ("double", np.float64)])
def test_float32_and_float64_match_a_numpy_reference(precision, dtype):
    """Each precision against the same scheme in NumPy float64 (damped_oscillators.yaml).

    Tolerance: n_steps machine epsilons of the precision (one rounding per step, accumulated
    linearly, |x| <= 1): 200 eps = 2.4e-5 in float32, 4.4e-14 in float64; both observed ~60x
    below. The float64 reference takes w and zeta from a float64 load of the scene.
    """
    dt, t_end = 0.005, 1.0
    n_steps = round(t_end / dt)
    overrides = {"dt": dt, "simulated_time": t_end, "print_interval": t_end}
    base = nj.load(f"{CASES}/damped_oscillators.yaml", precision="double", overrides=overrides)
    w = np.asarray(base.fields(base.state)["w"])
    zeta = float(base.evaluate_global("zeta", base.state))
    want = midpoint_reference(w, zeta, dt, n_steps)
    # the reference is the scheme, not the solution: its midpoint phase error, about
    # n (w dt)^3/6 = 0.025 rad at the fastest oscillator (amplitude ~0.16), stays in it
    wd = w * np.sqrt(1 - zeta**2)
    analytic = np.exp(-zeta * w * t_end) * (np.cos(wd * t_end) + zeta * w / wd * np.sin(wd * t_end))
    assert 1e-3 < np.max(np.abs(want - analytic)) < 5e-3

    scene = nj.load(f"{CASES}/damped_oscillators.yaml", precision=precision, overrides=overrides)
    assert all(v.dtype == dtype for v in scene.state.fields.values())
    result = scene.run()
    assert float(result.state.time) == t_end
    got = np.asarray(scene.fields(result.state)["x"])
    assert got.dtype == dtype
    np.testing.assert_allclose(
        got.astype(np.float64), want, rtol=0, atol=n_steps * np.finfo(dtype).eps
    )


def _rk_errors(scheme, dts):
    from pathlib import Path

    from nauticle_jax.case import case_from_text
    from nauticle_jax.scene import Scene, apply_overrides

    path = Path(CASES) / "damped_oscillators_rk4.yaml"
    text = path.read_text().replace("scheme: rk4", f"scheme: {scheme}")
    out = []
    for dt in dts:
        case = apply_overrides(
            case_from_text(text, file=path), {"dt": dt, "simulated_time": 1, "print_interval": 1}
        )
        scene = Scene(case)
        f = scene.fields(scene.run().state)
        out.append(
            (
                np.max(np.abs(np.asarray(f["x"]) - np.asarray(f["x_exact"]))),
                np.max(np.abs(np.asarray(f["y"]) - np.asarray(f["y_exact"]))),
            )
        )
    return np.array(out)


@pytest.mark.parametrize(
    "scheme,order,dts",
    [
        ("rk4", 4, [0.02, 0.01, 0.005]),
        ("rk2", 2, [0.01, 0.005, 0.0025]),
        ("heun", 2, [0.01, 0.005, 0.0025]),
        ("euler", 1, [0.004, 0.002, 0.001]),
    ],
)
def test_runge_kutta_convergence_orders(scheme, order, dts):
    errors = _rk_errors(scheme, dts)
    assert order - 0.1 < fitted_order(dts, errors[:, 0]) < order + 0.15
    if scheme != "euler":  # the forced clock needs the stage times to keep its order
        assert order - 0.1 < fitted_order(dts, errors[:, 1]) < order + 0.3
