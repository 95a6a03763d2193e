"""Coupled phase oscillators (the dissertation's chapter 6) against published results.

* Mean-field limit (cases/kuramoto_meanfield.yaml): m = 0, evenly spaced frequencies on
  [-gamma, gamma]: a first-order transition at K_c = 4 gamma/pi with R jumping to pi/4
  (Pazo 2005); above K_c every oscillator is locked and R solves
  R = (arcsin u + u sqrt(1 - u^2)) / (2u), u = gamma/(K R).
* With inertia (cases/kuramoto_q046.yaml, m = 0.85): IC 1 and IC 2 give different time
  averages R-bar inside the hysteresis window and the same outside it (Tanaka et al. 1997;
  the dissertation's figure 6.1).
"""

import math

import pytest

import nauticle_jax as nj


def locked_branch(K, gamma=1.0):
    """R on the fully locked branch of the uniform-frequency Kuramoto model (bisection)."""

    def f(R):
        u = gamma / (K * R)
        return R - (math.asin(u) + u * math.sqrt(1 - u * u)) / (2 * u)

    lo, hi = gamma / K * (1 + 1e-12), 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(lo) * f(mid) <= 0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def test_locked_branch_starts_at_pi_over_4_at_the_critical_coupling():
    assert locked_branch(4 / math.pi * (1 + 1e-9)) == pytest.approx(math.pi / 4, abs=1e-4)


@pytest.mark.slow
def test_mean_field_transition_at_4_gamma_over_pi_to_pi_over_4():
    scene = nj.load("cases/kuramoto_meanfield.yaml")
    ks = [1.2, 1.26, 1.29, 1.35, 1.5, 2.0]
    result = nj.sweep(scene, {"K": ks}, outputs=["Rbar"])
    rbar = dict(zip(ks, result.outputs["Rbar"]))
    k_c = 4 / math.pi  # 1.2732
    assert rbar[1.2] < 0.05 and rbar[1.26] < 0.05  # incoherent below K_c
    assert rbar[1.29] > 0.7  # jumped just above K_c
    for k in (1.35, 1.5, 2.0):  # the locked branch
        assert rbar[k] == pytest.approx(locked_branch(k), abs=5e-3)
    assert 1.26 < k_c < 1.29


@pytest.mark.slow
def test_inertia_gives_hysteresis_inside_the_window_only():
    scene = nj.load("cases/kuramoto_q046.yaml")
    result = nj.sweep(scene, {"K": [2.0, 12.0, 24.0], "ic": [1, 2]}, outputs=["Rbar"])
    rbar = {tuple(v): r for v, r in zip(result.values, result.outputs["Rbar"])}
    assert abs(rbar[(12.0, 2.0)] - rbar[(12.0, 1.0)]) > 0.05  # inside: IC 2 stays locked
    assert rbar[(12.0, 2.0)] > rbar[(12.0, 1.0)]
    for k in (2.0, 24.0):  # outside: the same
        assert abs(rbar[(k, 2.0)] - rbar[(k, 1.0)]) < 0.01
