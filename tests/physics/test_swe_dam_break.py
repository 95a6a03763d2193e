"""Shallow-water SPH wet-bed dam break (cases/swe_dam_break.yaml) against Stoker's solution.

Exact (validation.md section 3): a left rarefaction, a middle state (h_m, u_m) from
u_m = 2 (sqrt(g h_L) - sqrt(g h_m)) = (h_m - h_R) sqrt(g (h_m + h_R) / (2 h_m h_R)) and a right
shock of speed S = h_m u_m / (h_m - h_R); g = 9.81, h_L = 10, h_R = 5: h_m = 7.269204,
u_m = 2.919933, S = 9.353758. The scene runs at nx = 50, 100, 200 particles over the upstream
1.5 m (75, 150, 300 particles) to t = 0.1 s (the dissertation's figure 5.2).

Gates (measured values in brackets, float64): L1(h) and L1(u) (mean absolute errors over the
3 m domain) fall with every refinement, and at nx = 200 L1(h) < 0.025 m [0.0204] and
L1(u) < 0.03 m/s [0.0245]; the shock (where h crosses (h_m + h_R)/2) lies within two particle
spacings of x0 + S t at nx = 200 [0.0012 m, 0.08 spacings]; the depth iteration converges in
every step; the volumes m never change; the kernel depths' water volume stays within
6e-4 of sum m [5.0e-4 at nx = 50, 2.5e-4 at nx = 100 over all frames]; the momentum balance
sum m v = t g (h_L^2 - h_R^2)/2 holds to 1e-5 [1.3e-6 at nx = 50, round-off above]. A lake at
rest over a 2 m bed bump keeps max |u| < 1e-10 m/s for 1 s [2e-13].
"""

from pathlib import Path

import numpy as np
import pytest

import nauticle_jax as nj

SCENE = Path(__file__).resolve().parents[2] / "cases" / "swe_dam_break.yaml"
G, H_L, H_R, X0, LH, T_END = 9.81, 10.0, 5.0, 0.0, 1.5, 0.1
RESOLUTIONS = (50, 100, 200)

try:
    from scipy.optimize import brentq
except ImportError:  # pragma: no cover - scipy is optional

    def brentq(f, lo, hi, xtol=1e-14, maxiter=200):
        """Bisection on the bracket [lo, hi] (the same contract as scipy's brentq here)."""
        flo = f(lo)
        for _ in range(maxiter):
            mid = 0.5 * (lo + hi)
            fm = f(mid)
            if (fm < 0) == (flo < 0):
                lo, flo = mid, fm
            else:
                hi = mid
            if hi - lo < xtol:
                break
        return 0.5 * (lo + hi)


def stoker(h_l=H_L, h_r=H_R, g=G):
    """(h_m, u_m, S) of the wet-bed dam break, h_m by bracketed root finding on (h_R, h_L)."""

    def mismatch(h):
        rarefaction = 2 * (np.sqrt(g * h_l) - np.sqrt(g * h))
        shock = (h - h_r) * np.sqrt(g * (h + h_r) / (2 * h * h_r))
        return rarefaction - shock

    hm = brentq(mismatch, h_r, h_l, xtol=1e-14)
    um = 2 * (np.sqrt(g * h_l) - np.sqrt(g * hm))
    return hm, um, hm * um / (hm - h_r)


def exact(x, t):
    """Exact depth and velocity at positions x, time t > 0."""
    hm, um, s = stoker()
    cl, cm = np.sqrt(G * H_L), np.sqrt(G * hm)
    xi = (x - X0) / t
    fan = (xi >= -cl) & (xi < um - cm)
    h = np.select([xi < -cl, fan, xi < s], [H_L, (2 * cl - xi) ** 2 / (9 * G), hm], H_R)
    u = np.select([xi < -cl, fan, xi < s], [0.0, 2 / 3 * (cl + xi), um], 0.0)
    return h, u


def cells(x):
    """Each particle's cell: from the half-way points to its neighbours (the walls at the ends)."""
    order = np.argsort(x)
    xs = x[order]
    edges = np.concatenate([[X0 - LH], 0.5 * (xs[1:] + xs[:-1]), [X0 + LH]])
    w = np.empty_like(xs)
    w[order] = np.diff(edges)
    return w


def shock_position(x, h, level):
    """The rightmost place where h falls through level, linear between particles."""
    order = np.argsort(x)
    xs, hs = x[order], h[order]
    k = np.nonzero((hs[:-1] >= level) & (hs[1:] < level))[0][-1]
    return xs[k] + (level - hs[k]) * (xs[k + 1] - xs[k]) / (hs[k + 1] - hs[k])


def arrays(scene, state):
    f = scene.fields(state)
    return {k: np.asarray(f[k], dtype=float).ravel() for k in ("r", "b", "v", "m", "z")}


def run(nx):
    scene = nj.load(SCENE, overrides={"nx": nx}, precision="double")
    initial = arrays(scene, scene.state)
    volumes = []

    def frame(info):
        a = arrays(scene, info.state)
        volumes.append(np.sum(a["b"] * cells(a["r"])))

    result = scene.run(None, vtk=False, hdf5=False, progress=frame)
    final = arrays(scene, result.state)
    t = float(result.state.time)
    x, b, v, m = final["r"], final["b"], final["v"], final["m"]
    he, ue = exact(x, t)
    w = cells(x)
    hm, _, s = stoker()
    diag = np.array([np.ravel(np.asarray(a)) for rows in result.series for a in rows[0]])
    return {
        "t": t,
        "L1_h": np.sum(np.abs(b - he) * w) / (2 * LH),
        "L1_u": np.sum(np.abs(v - ue) * w) / (2 * LH),
        "shock_error": shock_position(x, b, 0.5 * (hm + H_R)) - (X0 + s * t),
        "dxR": LH / nx * H_L / H_R,
        "unconverged": result.unconverged,
        "radius_over_cell": diag[:, 4].max(),
        "m0": initial["m"],
        "m": m,
        "volumes": np.array(volumes),
        "momentum": np.sum(m * v),
    }


@pytest.fixture(scope="module")
def runs():
    return {nx: run(nx) for nx in RESOLUTIONS}


def test_exact_solution_matches_the_check_values():
    hm, um, s = stoker()
    assert hm == pytest.approx(7.269204, abs=1e-6)
    assert um == pytest.approx(2.919933, abs=1e-6)
    assert s == pytest.approx(9.353758, abs=1e-6)
    # both wave families meet at the middle state
    assert um == pytest.approx((hm - H_R) * np.sqrt(G * (hm + H_R) / (2 * hm * H_R)), rel=1e-12)


@pytest.mark.slow
def test_errors_fall_with_resolution_and_are_small_at_the_finest(runs):
    l1h = [runs[n]["L1_h"] for n in RESOLUTIONS]
    l1u = [runs[n]["L1_u"] for n in RESOLUTIONS]
    assert all(a > b for a, b in zip(l1h, l1h[1:])), l1h
    assert all(a > b for a, b in zip(l1u, l1u[1:])), l1u
    assert l1h[-1] < 0.025
    assert l1u[-1] < 0.03
    assert all(runs[n]["t"] == pytest.approx(T_END, abs=1e-12) for n in RESOLUTIONS)


@pytest.mark.slow
def test_shock_within_two_spacings_of_the_exact_position(runs):
    fine = runs[RESOLUTIONS[-1]]
    assert abs(fine["shock_error"]) < 2 * fine["dxR"]


@pytest.mark.slow
def test_depth_iteration_converges_and_kernels_fit_the_cells(runs):
    for n in RESOLUTIONS:
        assert sum(runs[n]["unconverged"].values()) == 0
        assert runs[n]["radius_over_cell"] <= 1.0


@pytest.mark.slow
def test_volume_and_momentum(runs):
    for n in RESOLUTIONS:
        r = runs[n]
        np.testing.assert_array_equal(r["m"], r["m0"])  # volumes are never assigned
        total = H_L * LH + H_R * LH
        assert np.sum(r["m"]) == pytest.approx(total, rel=1e-12)
        # the kernel depths' water volume (cell-weighted) stays close to sum m in every frame
        assert np.max(np.abs(r["volumes"] - total)) < 6e-4 * total
        # the walls push with g h^2/2 each, the particles' forces cancel in pairs
        assert r["momentum"] == pytest.approx(r["t"] * G * (H_L**2 - H_R**2) / 2, rel=1e-5)


@pytest.mark.slow
def test_lake_at_rest_over_a_bump_stays_at_rest():
    # h_L = h_R: flat surface 10 m above the datum, over a 2 m Gaussian bump off the centre
    over = {"nx": 50, "hR": 10, "zb": 2, "xb": 0.3, "simulated_time": 1, "print_interval": 0.1}
    scene = nj.load(SCENE, overrides=over, precision="double")
    speeds = []
    result = scene.run(
        None,
        vtk=False,
        hdf5=False,
        progress=lambda info: speeds.append(np.max(np.abs(arrays(scene, info.state)["v"]))),
    )
    final = arrays(scene, result.state)
    assert len(speeds) == 10 and float(result.state.time) == pytest.approx(1.0)
    assert np.ptp(final["z"]) == pytest.approx(2.0, rel=1e-2)  # the bump is there
    assert max(speeds) < 1e-10
    np.testing.assert_allclose(final["b"] + final["z"], 10.0, rtol=0, atol=1e-10)
    assert sum(result.unconverged.values()) == 0
