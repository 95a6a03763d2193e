"""Taylor-Green vortex decay (cases/taylor_green.yaml) against the exact solution.

Exact: velocity amplitude exp(-8 pi^2 nu t), kinetic energy E/E0 = exp(-16 pi^2 nu t)
(nu = 0.005: 0.673825 at t = 0.5, 0.454041 at t = 1; validation.md §1). Error metrics as
PySPH's taylor_green example: L_inf of max|v| and normalised L1 of |v|. Gates: every error
shrinks from L/dx = 50 to 70, and at L/dx = 70 |E/E0 - exact| < 0.02 at t = 1 (the acceptance
criterion of the Taylor-Green issue, which named L/dx = 100; measured 0.0046 at 70, 0.0006 at
100); the fitted energy decay rate is within 2 % of 16 pi^2 nu. L/dx = 100 (6,400 steps of
10,000 particles) would cost the suite over 100 s on two cores, 70 costs 24 s; the 100 run's
figures are the validation report's (docs/validation/tgv_accuracy.json, python benchmarks/tgv_accuracy.py
--out docs/validation).
"""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from tgv_accuracy import run

SCENE = Path(__file__).resolve().parents[2] / "cases" / "taylor_green.yaml"
NU = 0.005
FINE = 70  # L/dx of the fine run


@pytest.fixture(scope="module")
def runs():
    return {
        n: {round(f["t"], 6): f for f in run(SCENE, n, 1.0, "double", 0.25)["frames"]}
        for n in (50, FINE)
    }


@pytest.mark.slow
def test_energy_decay_matches_the_exact_solution_at_fine_resolution(runs):
    fine = runs[FINE]
    assert fine[1.0]["E/E0 exact"] == pytest.approx(0.454041, abs=1e-6)
    assert abs(fine[1.0]["E/E0"] - fine[1.0]["E/E0 exact"]) < 0.02
    assert abs(fine[0.5]["E/E0"] - 0.673825) < 0.02


@pytest.mark.slow
@pytest.mark.parametrize("t", [0.5, 1.0])
def test_errors_shrink_with_resolution(runs, t):
    coarse, fine = runs[50][t], runs[FINE][t]
    assert abs(fine["E/E0"] - fine["E/E0 exact"]) < abs(coarse["E/E0"] - coarse["E/E0 exact"])
    assert fine["L1"] < coarse["L1"]
    assert fine["L1"] < 0.02  # PySPH's EDAC reached 2.0 % at L/dx = 50 (t = 2)


@pytest.mark.slow
def test_fitted_decay_rate(runs):
    frames = runs[FINE]
    t = np.array(sorted(frames))
    e = np.array([frames[k]["E/E0"] for k in t])
    rate = -np.polyfit(t, np.log(e), 1)[0]
    assert rate == pytest.approx(16 * np.pi**2 * NU, rel=0.02)
