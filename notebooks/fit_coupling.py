# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Recovering the coupling K of an oscillator lattice from its R(t) history
#
# `cases/kuramoto_q046.yaml` couples phase oscillators with inertia through a
# Shepard-normalised kernel:
#
#     m theta_i'' + theta_i' = Omega_i + K sum_j sin(theta_j - theta_i) W_ij / sum_j W_ij
#
# and records the order parameter R(t) = |mean exp(i theta)|. Here the lattice is 6 x 6 = 36
# oscillators (`n = 6`; Delta = 0.6 then couples every pair), started from IC 1 (diffused
# phases). The synthetic "measurement" is R(t) over t = 10 (100 RK4 steps of dt = 0.1),
# produced with K = 8; `nj.fit` starts from K = 6.5 and must recover K within 2 %.
#
# The second half of the notebook looks at longer records: why the loss becomes rugged there,
# and what truncated gradients (`window=`) do and do not buy.
#
# Set `NAUTICLE_NOTEBOOK_QUICK=1` for the reduced version the test suite runs (the same fits,
# coarser loss scans); figures go to `notebooks/output/` (or `$NAUTICLE_NOTEBOOK_OUTPUT`).

# %%
import time

import matplotlib

matplotlib.use("Agg")
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
from _setup import OUTPUT, QUICK, ROOT

import nauticle_jax as nj

K_TRUE, K_START = 8.0, 6.5
SCAN_POINTS = 21 if QUICK else 61  # K values in the loss scans
HORIZONS = (10.0, 30.0) if QUICK else (10.0, 30.0, 100.0)
print(
    f"{'quick' if QUICK else 'full-size'} run: {SCAN_POINTS} K values per loss scan, "
    f"horizons {HORIZONS}"
)

# %% [markdown]
# ## The target
#
# A differentiable rollout (`nj.Rollout`) of the scene with K = 8, R recorded every 5 steps:
# 20 samples over t = 10.

# %%
scene = nj.load(ROOT / "cases" / "kuramoto_q046.yaml", overrides={"n": 6, "K": K_TRUE, "ic": 1})
print(f"{scene.plan.n} oscillators, dt = {scene.plan.dt}")
roll = nj.Rollout(scene, steps=100, observables=["R"], every=5)
target = nj.Target(roll.times, np.asarray(roll(scene.params)["R"]), source="K = 8 rollout")
print("t:", np.round(target.times[:5], 3), "...", "R:", np.round(target.values[:5], 4), "...")

# %% [markdown]
# ## The fit
#
# L-BFGS (optax, zoom line search) on log K; the loss is the relative mean squared error
# between the model's R, recorded at every step and interpolated to the target times, and
# the target.

# %%
started = time.perf_counter()
result = nj.fit(scene, {"K": K_START}, target, "R", optimizer="lbfgs", steps=25)
fit_seconds = time.perf_counter() - started
k_fit = result.values["K"]
rel_err = k_fit / K_TRUE - 1
print(
    f"K: start {K_START}, fitted {k_fit:.6f}, true {K_TRUE} (relative error {rel_err:+.2e}); "
    f"{len(result.history) - 1} iterations, {fit_seconds:.1f} s; {result.message}"
)
print(f"loss {result.history[0]['loss']:.3e} -> {result.history[-1]['loss']:.3e}")
result.save(OUTPUT / "fit_coupling")
assert abs(rel_err) < 0.02, f"K not recovered within 2 %: {k_fit}"

# %% [markdown]
# ## Why long or incoherent records give a rugged loss
#
# Over t = 10 the loss is a smooth function of K with a single minimum at K = 8 (scan below).
# The oscillators are then still in their transient from the diffused IC: R(t) rises in a
# way that depends smoothly on K.
#
# Over longer records the lattice is partially locked: a drifting cluster of oscillators
# keeps slipping against a locked one, and these states are chaotic. Two runs with slightly
# different K follow trajectories that separate exponentially, so their R(t) agree only in
# a statistical sense (similar mean, similar fluctuation level), not sample by sample. The
# squared error of R(t) against the target is then, for any K != 8, essentially the
# variance of two uncorrelated fluctuating signals: a plateau with random ripples, with a
# single narrow notch at K = 8. Its derivative is worse: d(R(t))/dK grows like exp(lambda t)
# with the largest Lyapunov exponent lambda, so exact gradients of long rollouts are huge and
# of random sign (in the full-size scan: |dL/dK| up to ~1e5 at t = 30 and ~1e11 at t = 100,
# with 10 and 14 sign changes between K = 4 and 8), and no local optimiser can follow them.
# Above K ~ 9 the same starts already at t = 10.


# %%
def loss_scan(steps, k_values, window=None):
    """Loss and dL/dK on a K grid for a target of ``steps`` steps (R recorded every step)."""
    truth = nj.Rollout(scene, steps=steps, observables=["R"])(scene.params)["R"]
    r = nj.Rollout(scene, steps=steps, observables=["R"], window=window)

    def loss(k):
        model = r({**scene.params, "K": k})["R"]
        return jnp.mean((model - truth) ** 2) / jnp.mean(truth**2)

    value_and_grad = nj.jit(jax.vmap(jax.value_and_grad(loss)))
    values, grads = value_and_grad(jnp.asarray(k_values, scene.program.dtype))
    return np.asarray(values), np.asarray(grads)


k_grid = np.linspace(4.0, 12.0, SCAN_POINTS)
scans = {}
for horizon in HORIZONS:
    t0 = time.perf_counter()
    scans[horizon] = loss_scan(int(round(horizon / scene.plan.dt)), k_grid)
    values, grads = scans[horizon]
    print(
        f"t = {horizon:5g}: scan in {time.perf_counter() - t0:.1f} s; max |dL/dK| = "
        f"{np.abs(grads).max():.2e}; sign changes of dL/dK on [4, 8): "
        f"{int(np.sum(np.diff(np.sign(grads[k_grid < K_TRUE])) != 0))}"
    )

fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
for horizon, (values, grads) in scans.items():
    a.semilogy(k_grid, np.maximum(values, 1e-12), ".-", ms=3, label=f"t = {horizon:g}")
    b.semilogy(k_grid, np.abs(grads) + 1e-12, ".-", ms=3, label=f"t = {horizon:g}")
for ax in (a, b):
    ax.axvline(K_TRUE, color="0.5", lw=0.8, ls=":")
    ax.set_xlabel("K")
    ax.legend(fontsize=8)
a.set_ylabel("loss")
b.set_ylabel("|dL/dK|")
a.set_title("loss against K (target: K = 8)")
b.set_title("exact gradient magnitude")
fig.tight_layout()
fig.savefig(OUTPUT / "fit_coupling_landscape.png", dpi=120)
plt.close(fig)
print(f"figure: {OUTPUT / 'fit_coupling_landscape.png'}")

# %% [markdown]
# ## Truncated gradients: `window=`
#
# `nj.fit(..., window=W)` (`nauticle fit --window W`) stops the gradient at the rollout state
# every W records (the fit records every step, so W is in steps). The loss value is
# unchanged; its gradient becomes a sum over windows of the sensitivity of R inside each
# window to K, with the window's initial state held fixed. That bounds the exponential
# growth to exp(lambda W dt) and averages the per-window sensitivities, so the gradient keeps
# its *systematic* part (more coupling -> more order) and loses most of the chaotic
# amplification. The price: it is the gradient of a different (surrogate) objective, biased
# wherever the model's own state at a window start differs from the target's.
#
# At this size it helps on intermediate records. Over t = 15 (150 steps), the exact loss
# already has small ripples between K = 6.5 and 7: a first-order method (Adam) started at
# 6.5 stops in one. With W = 50 steps (5 time units) the windowed gradient points towards
# K = 8 on the whole interval [6, 8] and the same Adam run reaches K = 8. (L-BFGS with its
# line search happens to jump over the ripple from this start even without a window.)

# %%
target15 = nj.Rollout(scene, steps=150, observables=["R"], every=5)
target15 = nj.Target(target15.times, np.asarray(target15(scene.params)["R"]), "t = 15")
runs = {}
for label, window in (("exact gradient", None), ("window = 50 steps", 50)):
    t0 = time.perf_counter()
    runs[label] = nj.fit(
        scene, {"K": K_START}, target15, "R", optimizer="adam", lr=0.02, steps=100, window=window
    )
    r = runs[label]
    print(
        f"Adam, t = 15, {label:18s}: K = {r.values['K']:.5f} (relative error "
        f"{r.values['K'] / K_TRUE - 1:+.2e}), loss {r.history[0]['loss']:.3e} -> "
        f"{r.history[-1]['loss']:.3e}, {time.perf_counter() - t0:.1f} s"
    )

k_near = np.linspace(6.0, 8.6, 14 if QUICK else 27)
exact15 = loss_scan(150, k_near)
windowed15 = loss_scan(150, k_near, window=50)

fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
a.plot(k_near, exact15[1], "o-", ms=3, label="exact dL/dK")
a.plot(k_near, windowed15[1], "s-", ms=3, label="windowed (W = 50)")
a.axhline(0, color="0.5", lw=0.8)
a.axvline(K_TRUE, color="0.5", lw=0.8, ls=":")
a.set_xlabel("K")
a.set_ylabel("dL/dK")
a.set_title("t = 15: gradient sign")
a.legend(fontsize=8)
for label, r in runs.items():
    b.plot([h["iteration"] for h in r.history], [h["params"]["K"] for h in r.history], label=label)
b.axhline(K_TRUE, color="0.5", lw=0.8, ls=":")
b.set_xlabel("Adam iteration")
b.set_ylabel("K")
b.set_title("t = 15: Adam from K = 6.5")
b.legend(fontsize=8)
fig.tight_layout()
fig.savefig(OUTPUT / "fit_coupling_window.png", dpi=120)
plt.close(fig)
print(f"figure: {OUTPUT / 'fit_coupling_window.png'}")
wrong_sign = int(np.sum(exact15[1][k_near < K_TRUE - 1e-9] > 0))
print(
    f"grid points in [6, 8) where dL/dK > 0 (wrong direction): exact {wrong_sign}, "
    f"windowed {int(np.sum(windowed15[1][k_near < K_TRUE - 1e-9] > 0))}"
)
k_windowed = runs["window = 50 steps"].values["K"]
assert abs(k_windowed / K_TRUE - 1) < 0.02, f"windowed fit missed K = 8: {k_windowed}"

# %% [markdown]
# ## What windows do not fix
#
# Windows do not restore information the record no longer holds. Over t = 20 (200 steps) at
# this size, neither the exact nor a windowed gradient (W = 25 or 50) brings Adam or L-BFGS
# from K = 6.5 to 8 (they stop near K = 6.4-7.0, loss ~0.2-0.3; measured while writing this
# notebook, not re-run here): every window starts from the *model's* state, which after a few
# Lyapunov times has nothing to do with the target's, so the windowed residual measures
# statistical, not pointwise, disagreement and its gradient can point either way. A record
# of R(t) alone cannot give the target's full state (all theta_i, omega_i) at the window
# starts, which is what multiple shooting would need. For long chaotic records fit a
# *statistic* instead (the time-averaged R-bar against K, as in
# `notebooks/kuramoto_hysteresis.py`), or a short transient like the t = 10 record above.
