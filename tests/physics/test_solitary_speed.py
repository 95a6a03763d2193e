"""The crest-speed analysis of benchmarks/validation/solitary_wave.py on made-up crest series.

No simulation: a crest that runs at a known speed c2(A) (Laitone) with a known amplitude is
written in the scene's crest.txt layout, and both speed estimators (the dissertation's
moving average + central differences, and the least-squares slope over the same samples)
must give that speed back in the window (to round-off for a straight x(t); sigma_II ~ 0),
and the mean of an x(t) with a decelerating crest within the estimators' truncation.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location(
    "solitary_validation", ROOT / "benchmarks" / "validation" / "solitary_wave.py"
)
sw = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(sw)


def made_up_run(amp, speed, L=5.0, dx=0.01):
    """A crest leaving the gate at t = 0.5 s with A/H = amp(t) and speed(t) (over c0)."""
    t = np.arange(0, 4.5, 0.005)
    a = amp(t)
    x = np.full_like(t, L - sw.GATE)
    after = t > 0.5
    # x(t) = gate - integral of c(t) c0 dt (trapezoid on the samples)
    v = speed(t) * sw.C0 * after
    x = x - np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    depth_ahead = np.full_like(t, sw.H)
    series = np.stack(
        [t, x, sw.H * (1 + a) - dx / 2, x, sw.H * (1 + a), depth_ahead, np.full_like(t, sw.H)],
        axis=1,
    )
    return {"Hc": 0.24, "nH": 10, "L": L, "dx": dx, "series": series}


@pytest.mark.parametrize("crest", ["cap", "highest"])
@pytest.mark.parametrize("speed", ["central", "fit"])
def test_a_crest_at_the_laitone_speed_has_no_deviation(crest, speed):
    run = made_up_run(lambda t: 0.3 + 0 * t, lambda t: sw.c2(0.3) + 0 * t)
    pts = sw.crest_points(run, crest, 2.0, 0.6, 20, speed)
    assert len(pts["c/c0"]) >= 10
    np.testing.assert_allclose(pts["c/c0"], sw.c2(0.3), rtol=1e-9)
    np.testing.assert_allclose(pts["A/H"], 0.3, rtol=1e-9)
    # the window: first sample 2 m past the gate, last before 0.6 m from the far wall
    assert pts["x"].max() < run["L"] - sw.GATE - 2.0 and pts["x"].min() > 0.6


@pytest.mark.parametrize("speed", ["central", "fit"])
def test_a_decaying_wave_that_follows_c2_is_measured_on_c2(speed):
    # the amplitude decays from 0.45 to ~0.3 over the run; the speed is c2 of it at each time
    def amp(t):
        return 0.3 + 0.15 * np.exp(-t / 1.5)

    run = made_up_run(amp, lambda t: sw.c2(amp(t)))
    pts = sw.crest_points(run, "cap", 2.0, 0.6, 20, speed)
    s = sw.summarise({**run, "c/c0": 20.0, "particles": 0, "lost": 0, "steps": 0,
                      "run_s": 0.0, "wall_s": 0.0}, pts)  # fmt: skip
    # both estimators are second-order accurate in the sampling: for this smooth decay
    # |c - c2(A)| stays below 1e-4 c0, far under the 1e-2 scale of the SPH deviations
    assert s["sigma_II"] < 1e-4
    assert s["sigma_I"] > 0.01  # and c1 is visibly off at A/H ~ 0.3-0.4


def test_an_ensemble_pools_the_points_of_its_realisations():
    # two realisations whose crests run 0.01 c0 above and below c2: each has sigma_II = 0.01,
    # the pool too, the pool's bias is the points' mean, and the standard error is the spread
    base = {"c/c0": 20.0, "particles": 0, "lost": 0, "steps": 0, "compile_s": 1.0}
    runs = []
    for e, s in ((0.01, 10.0), (-0.01, 20.0)):
        run = made_up_run(lambda t: 0.3 + 0 * t, lambda t, e=e: sw.c2(0.3) + e + 0 * t)
        runs.append({**run, **base, "run_s": s, "wall_s": s + 1})
    per = [sw.crest_points(r, "cap", 2.0, 0.6, 20, "central") for r in runs]
    pts = sw.pooled(per, [1, 2])
    assert len(pts["c/c0"]) == sum(len(p["c/c0"]) for p in per)
    assert set(pts["seed"]) == {1, 2}
    s = sw.summarise_ensemble(runs, per, pts, [1, 2])
    np.testing.assert_allclose(s["sigma_II of each realisation"], [0.01, 0.01], rtol=1e-6)
    np.testing.assert_allclose(s["sigma_II"], 0.01, rtol=1e-6)
    np.testing.assert_allclose(s["bias_II of each realisation"], [0.01, -0.01], rtol=1e-4)
    n1, n2 = (len(p["c/c0"]) for p in per)  # the faster crest leaves the window sooner
    np.testing.assert_allclose(s["bias_II"], 0.01 * (n1 - n2) / (n1 + n2), atol=1e-6)
    assert s["sigma_II standard error"] < 1e-6  # both realisations' sigma_II are equal
    assert s["realisations"] == 2 and s["run_s"] == 15.0 and s["wall_s"] == 16.0


def test_the_convergence_order_of_a_power_law_and_of_noisy_points():
    n_h = np.array([8.0, 10.0, 13.0, 15.0, 20.0])
    p, se = sw.convergence_order(n_h, 3.0 * n_h**-1.5)
    np.testing.assert_allclose(p, 1.5, rtol=1e-12)
    assert se < 1e-12
    # +-10 % scatter about the same law: the order within its standard error's reach
    rng = np.random.default_rng(3)
    p, se = sw.convergence_order(n_h, 3.0 * n_h**-1.5 * (1 + 0.1 * rng.uniform(-1, 1, 5)))
    assert abs(p - 1.5) < 3 * se and 0 < se < 0.5
    p, se = sw.convergence_order(n_h[:2], [0.04, 0.02])  # two points: no error estimate
    np.testing.assert_allclose(p, np.log(2) / np.log(10 / 8))
    assert se is None
    with pytest.raises(ValueError, match="two resolutions"):
        sw.convergence_order([8.0], [0.04])
