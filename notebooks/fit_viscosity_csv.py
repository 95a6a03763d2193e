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
# # Fitting the viscosity to a measured energy history in a CSV file
#
# The fit of `notebooks/fit_viscosity.py`, done the way a user with measured data would do
# it: the kinetic-energy history sits in a CSV file with a header line,
#
#     time,energy
#     0,1.000...
#     0.005,0.992...
#     ...
#
# and is read with `nj.read_target(path, column="energy")`. The "measurement" is again the
# Taylor-Green model's own E/E0(t) with nu = 0.005 (fixed-dt form, dt = 5e-4), here
# including the t = 0 value, plus **seeded Gaussian noise of standard deviation
# 1e-4** (absolute, on E/E0 ~ 0.9-1, i.e. ~0.01 %; `numpy.random.default_rng(2024)`) so that
# the fit no longer reaches zero loss. The fit starts from nu = 0.01 and must land within
# 1 % of 0.005.
#
# Full size: L/dx = 50 (2500 particles), 200 steps (t = 0.1), a sample every 10 steps; a few
# minutes on two CPU cores. `NAUTICLE_NOTEBOOK_QUICK=1`: L/dx = 20, 60 steps, a sample every
# 3 steps. Files go to `notebooks/output/` (or `$NAUTICLE_NOTEBOOK_OUTPUT`); the CSV is
# `notebooks/output/energy.csv`.

# %%
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from _setup import OUTPUT, QUICK, ROOT, print_fit_progress

import nauticle_jax as nj

ENERGY = "fsum(mass*transpose(v)*v)/2/E0"
DT = 5e-4
NU_TRUE, NU_START = 0.005, 0.01
NOISE, SEED = 1e-4, 2024
GTOL = 1e-8  # see "Stopping a fit to noisy data" below
if QUICK:
    RESOLUTION, STEPS, EVERY = 20, 60, 3
else:
    RESOLUTION, STEPS, EVERY = 50, 200, 10
print(
    f"{'quick' if QUICK else 'full-size'} run: L/dx = {RESOLUTION}, {STEPS} steps of "
    f"dt = {DT:g}, a sample every {EVERY} steps, noise sigma = {NOISE:g}"
)

# %% [markdown]
# ## Writing the "measured" series
#
# A rollout with nu = 0.005 gives E/E0 at t = EVERY*dt, 2*EVERY*dt, ...; the t = 0 value is
# the observable on the initial state. Noise is added to every sample, and the table is
# written with `numpy.savetxt` under the header `time,energy`.

# %%
started = time.perf_counter()
scene = nj.load(ROOT / "cases" / "taylor_green_coarse.yaml", overrides={"dx": f"L/{RESOLUTION}"})
roll = nj.Rollout(scene, steps=STEPS, observables={"E": ENERGY}, every=EVERY, dt=DT)
clean = np.asarray(roll(scene.params)["E"])
e_zero = float(roll.observe(scene.params, roll.initial_state(scene.params))["E"])
times = np.concatenate([[0.0], roll.times])
clean = np.concatenate([[e_zero], clean])
rng = np.random.default_rng(SEED)
measured = clean + rng.normal(0.0, NOISE, size=clean.shape)
csv = OUTPUT / "energy.csv"
np.savetxt(
    csv,
    np.column_stack([times, measured]),
    delimiter=",",
    header="time,energy",
    comments="",
    fmt="%.10g",
)
print(
    f"{scene.plan.n} particles; wrote {csv} ({len(times)} rows) in "
    f"{time.perf_counter() - started:.1f} s"
)
print("\n".join(csv.read_text().splitlines()[:4]), "\n...")

# %% [markdown]
# ## Reading it back and fitting
#
# `nj.read_target` takes the time from the first column and the value from the named
# column. How precisely can 1e-4 noise determine nu? Linearising E/E0 ~ exp(-16 pi^2 nu t),
# dE_i/dnu ~ -16 pi^2 t_i E_i, and the least-squares estimate has a standard deviation of
# sigma / sqrt(sum_i (dE_i/dnu)^2), printed below: a few hundredths of a per cent at full
# size, well inside the 1 % asserted.
#
# **Stopping a fit to noisy data.** With noise the loss has a non-zero minimum, and `nj.fit`'s
# default stopping rules (gradient norm below `gtol = 1e-10`, or a relative loss change below
# `tol = 1e-6` on three iterations in a row) are too strict for it at full size: the model's
# E/E0 at L/dx = 50 is a reproducible but slightly rough function of nu. From t ~ 0.07 on,
# the particle arrangement (driven by the particle-shifting term) amplifies round-off: a
# 1-ulp change of nu changes E/E0 by ~1e-9 at t = 0.1 (and by ~5e-5 at t = 0.2). Close to
# the minimum that roughness dominates the loss differences (~1e-6 relative), the gradient
# norm stalls at ~1e-9, and every further L-BFGS iteration spends its whole line search (20
# gradient evaluations, ~50 s here) without moving. `gtol = 1e-8` (on the gradient with
# respect to log nu) stops as soon as nu is fixed to ~1e-5 relative, far below the noise's
# ~5e-4. (Without the noise the minimum is exactly 0 and the default gtol is reached, as in
# `fit_viscosity.py`.)

# %%
target = nj.read_target(csv, column="energy")
assert np.allclose(target.times, times) and np.allclose(target.values, measured)
sensitivity = -16 * np.pi**2 * target.times * target.values
sigma_nu = NOISE / np.sqrt(np.sum(sensitivity**2))
print(
    f"target from {target.source}: {len(target.times)} points; expected scatter of the "
    f"fitted nu from the noise: {sigma_nu:.2e} ({sigma_nu / NU_TRUE:.2%} of nu)"
)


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
    gtol=GTOL,
    progress=print_fit_progress,
)
fit_seconds = time.perf_counter() - started
nu_fit = result.values["nu"]
rel_err = nu_fit / NU_TRUE - 1
print(
    f"recovered nu = {nu_fit:.8f} (true {NU_TRUE}): relative error {rel_err:+.2e} "
    f"({abs(nu_fit - NU_TRUE) / sigma_nu:.1f} expected standard deviations); "
    f"{len(result.history) - 1} iterations in {fit_seconds:.1f} s ({result.message})"
)
paths = result.save(OUTPUT / "fit_viscosity_csv")
print("wrote", ", ".join(str(p) for p in paths.values()))

# %%
fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
a.plot(target.times, target.values, "ko", ms=3, label="energy.csv (noisy)")
a.plot(result.model_times, result.model_initial, "--", label=f"initial guess (nu = {NU_START:g})")
a.plot(result.model_times, result.model_final, "-", label=f"fitted (nu = {nu_fit:.6f})")
a.set_xlabel("t")
a.set_ylabel("E/E0")
a.legend(fontsize=8)
model_at_data = np.interp(target.times, result.model_times, result.model_final)
b.plot(target.times, target.values - model_at_data, "ko", ms=3)
b.axhline(0, color="0.5", lw=0.8)
for s in (-NOISE, NOISE):
    b.axhline(s, color="C3", lw=0.8, ls=":")
b.set_xlabel("t")
b.set_ylabel("data - fitted model")
b.set_title(f"residuals (dotted: +-sigma = {NOISE:g})")
fig.tight_layout()
figure = OUTPUT / "fit_viscosity_csv.png"
fig.savefig(figure, dpi=120)
plt.close(fig)
print(f"figure: {figure}")
rms = float(np.sqrt(np.mean((target.values - model_at_data) ** 2)))
print(f"residual rms {rms:.2e} (noise sigma {NOISE:g})")
assert abs(rel_err) < 0.01, f"nu not recovered within 1 %: {nu_fit}"
print("nu recovered within 1 %")

# %% [markdown]
# ## The same fit from the command line
#
# `nauticle fit` does exactly this with the file written above (full size: the scene's own
# dx = L/50; for the quick-mode file add `--set dx=L/20`):
#
# ```
# nauticle fit cases/taylor_green_coarse.yaml --param nu=0.01 \
#     --target notebooks/output/energy.csv --target-column energy \
#     --observable "fsum(mass*transpose(v)*v)/2/E0" --dt 5e-4 \
#     --optimizer lbfgs --steps 25 --checkpoint step -o notebooks/output/fit_viscosity_cli
# ```
#
# It prints one line per iteration and writes `fit.json`, `fit_history.csv` and `fit.png`
# into the `-o` folder (the same files as `result.save(...)` above). Add `--gtol 1e-8` to
# stop where the notebook does: with the default `--gtol 1e-10` it stops on the noisy
# full-size file by the relative-loss-change rule instead, a few (slow) stalled iterations
# later. `--dt 5e-4` matters here: the "measurement" was made with that fixed step; without
# it the fit would replay the scene's own steps (about 3.1e-4), whose E/E0 differs.
