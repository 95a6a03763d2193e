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
# # Recovering the viscosity of the Taylor-Green vortex from its kinetic-energy history
#
# The Taylor-Green vortex decays as E/E0 = exp(-16 pi^2 nu t). Here the "measurement" is the
# SPH model's own E/E0(t) (`cases/taylor_green_coarse.yaml`, the constant `nu` = 0.005), and
# `nj.fit` recovers nu from it by gradient descent through the whole particle simulation,
# starting from nu = 0.01. Because the target comes from the same model, the fit must find
# nu = 0.005 up to the optimiser's tolerance; asserted: within 1 %.
#
# The scene chooses its time step from an equation (`dt = 0.2*min(...)`). Here both the
# target rollout and the fit use the scene's *fixed-dt form* with dt = 5e-4 (`dt=`: the
# `dt` equation is dropped), so target and model take the same steps and the fit must
# find nu exactly. (Without `dt=`, `nj.Rollout` and `nj.fit` replay the scene's own steps,
# recorded by a run: what a fit to a run's own `energy.txt` or to a measurement needs,
# README "Gradients and fitting".) The scene's own rule is limited by 0.2 h/c: 3.1e-4 at
# L/dx = 50 and 8.3e-4 at L/dx = 20; 5e-4 (acoustic Courant number c dt/h = 0.32 at
# L/dx = 50) stays stable over the short records used here.
#
# Full size: L/dx = 50 (2500 particles), 200 steps (t = 0.1), E/E0 sampled every 10 steps;
# it takes ~2.5 minutes on two CPU cores. `NAUTICLE_NOTEBOOK_QUICK=1` (used by the test
# suite): L/dx = 20 (400 particles), 40 steps, under a minute, almost all of it compilation.
# Figures and the fit files go to `notebooks/output/` (or `$NAUTICLE_NOTEBOOK_OUTPUT`).

# %%
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from _setup import OUTPUT, QUICK, ROOT, print_fit_progress

import nauticle_jax as nj

ENERGY = "fsum(mass*transpose(v)*v)/2/E0"  # E/E0, the observable (and the target)
DT = 5e-4
NU_TRUE, NU_START = 0.005, 0.01
if QUICK:
    RESOLUTION, STEPS, EVERY = 20, 40, 8
else:
    RESOLUTION, STEPS, EVERY = 50, 200, 10
print(
    f"{'quick' if QUICK else 'full-size'} run: L/dx = {RESOLUTION}, {STEPS} steps of "
    f"dt = {DT:g} (t = {STEPS * DT:g}), E/E0 every {EVERY} steps"
)

# %% [markdown]
# ## The synthetic target
#
# One differentiable rollout (`nj.Rollout`) with the scene's nu = 0.005, recording E/E0
# every `EVERY` steps.

# %%
started = time.perf_counter()
scene = nj.load(ROOT / "cases" / "taylor_green_coarse.yaml", overrides={"dx": f"L/{RESOLUTION}"})
assert float(scene.params["nu"]) == NU_TRUE
roll = nj.Rollout(scene, steps=STEPS, observables={"E": ENERGY}, every=EVERY, dt=DT)
target = nj.Target(roll.times, np.asarray(roll(scene.params)["E"]), source="nu = 0.005 rollout")
print(
    f"{scene.plan.n} particles; target: {len(target.times)} samples, E/E0 from "
    f"{target.values[0]:.5f} to {target.values[-1]:.5f} "
    f"(exp(-16 pi^2 nu t) at the end: {np.exp(-16 * np.pi**2 * NU_TRUE * target.times[-1]):.5f}); "
    f"{time.perf_counter() - started:.1f} s"
)

# %% [markdown]
# ## The fit
#
# L-BFGS on log nu, loss = relative mean squared error between the model's E/E0 (recorded
# at every step, interpolated to the target times) and the target.
#
# `checkpoint="step"` re-computes each step during the reverse pass instead of storing its
# intermediates. Without it, reverse mode keeps ~23 kB per particle-step (~59 MB per step at
# 2500 particles: 200 steps would need ~12 GB); with it, ~0.7 MB per step, and on this
# machine the gradient is also several times faster (`benchmarks/gradient_cost.py`).

# %%
started = time.perf_counter()
result = nj.fit(
    scene,
    {"nu": NU_START},
    target,
    ENERGY,
    dt=DT,
    optimizer="lbfgs",
    steps=25,
    checkpoint="step",
    progress=print_fit_progress,
)
fit_seconds = time.perf_counter() - started
nu_fit = result.values["nu"]
rel_err = nu_fit / NU_TRUE - 1
print(
    f"recovered nu = {nu_fit:.8f} (true {NU_TRUE}, start {NU_START}): relative error "
    f"{rel_err:+.2e}; {len(result.history) - 1} iterations in {fit_seconds:.1f} s "
    f"({result.message})"
)
paths = result.save(OUTPUT / "fit_viscosity")
print("wrote", ", ".join(str(p) for p in paths.values()))

# %% [markdown]
# ## Target, initial guess and fitted curve; loss history

# %%
fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
a.plot(target.times, target.values, "ko", ms=4, label=f"target (nu = {NU_TRUE:g})")
a.plot(result.model_times, result.model_initial, "--", label=f"initial guess (nu = {NU_START:g})")
a.plot(result.model_times, result.model_final, "-", label=f"fitted (nu = {nu_fit:.6f})")
a.set_xlabel("t")
a.set_ylabel("E/E0")
a.set_title(f"Taylor-Green, L/dx = {RESOLUTION}, dt = {DT:g}")
a.legend(fontsize=8)
its = [h["iteration"] for h in result.history]
b.semilogy(its, [h["loss"] for h in result.history], "o-", ms=3, label="loss")
b.semilogy(
    its,
    [abs(h["params"]["nu"] / NU_TRUE - 1) for h in result.history],
    "s--",
    ms=3,
    label="|nu/0.005 - 1|",
)
b.set_xlabel("L-BFGS iteration")
b.set_title("loss history")
b.legend(fontsize=8)
fig.tight_layout()
figure = OUTPUT / "fit_viscosity.png"
fig.savefig(figure, dpi=120)
plt.close(fig)
print(f"figure: {figure}")

# %% [markdown]
# The relative error bottoms out around 1e-8 at full size rather than at round-off: from
# t ~ 0.07 on, the L/dx = 50 particle arrangement (driven by the particle-shifting term)
# amplifies round-off, so E/E0(t = 0.1) is a reproducible but ~1e-9-rough function of nu
# (see `fit_viscosity_csv.py`, where this matters for stopping the fit). L/dx = 20 shows no
# such amplification over these times.

# %%
assert abs(rel_err) < 0.01, f"nu not recovered within 1 %: {nu_fit}"
assert result.history[-1]["loss"] < 1e-3 * result.history[0]["loss"]
print("nu recovered within 1 %")
