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
# # Hysteresis of spatially coupled oscillators with inertia (figure 6.1)
#
# The dissertation's chapter 6 couples N = 20 x 20 phase oscillators with inertia through a
# Shepard-normalised, first-order kernel of radius Delta (eq. 6.7, 6.12):
#
#     m theta_i'' + theta_i' = Omega_i + K sum_j sin(theta_j - theta_i) W_ij / sum_j W_ij
#
# and sweeps the coupling K from two initial conditions: IC 1, uniformly diffused phases
# (eq. 6.9), and IC 2, perfectly synchronised (eq. 6.10). Figure 6.1 plots the time-averaged
# order parameter R-bar against K. Its qualitative content, checked here:
#
# * **large relative kernel radius** (q = Delta/d_max ~ 0.46, `cases/kuramoto_q046.yaml`):
#   IC 1 leaves the incoherent state at K_C1, reaches a plateau of locally locked clusters,
#   *dips*, and jumps to the globally locked branch at K_C2; IC 2 stays on the locked branch
#   down to K_C3 < K_C2: a hysteresis loop;
# * **small relative kernel radius** (q ~ 0.14, `cases/kuramoto_q014.yaml`): local and
#   global behaviour separate, synchronisation starts near K = 0 and IC 1 and IC 2 give the
#   same curve: no hysteresis.
#
# Every R-bar-K curve is one `nj.sweep` call: all (K, IC) runs of a scene in one vmapped,
# jitted program. Set `NAUTICLE_NOTEBOOK_QUICK=1` for the reduced-size version the test
# suite runs (N = 10 x 10 at the same q, t = 150, K in steps of 2); the full-size run takes
# a few minutes on two CPU cores. Figures and sweep tables go to `notebooks/output/` (or to
# `$NAUTICLE_NOTEBOOK_OUTPUT`).

# %%
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from _setup import OUTPUT, QUICK, ROOT

import nauticle_jax as nj

# %% [markdown]
# ## Sizes
#
# Full size is the dissertation's setup (the scenes as they are): N = 400, RK4 with dt = 0.1
# to t = 500, R-bar averaged over the last 2000 steps, K = 0, 1, ..., 24.
#
# Quick mode keeps q (figure 6.8: the R-bar-K diagram is characterised by q, not by N):
# n = 10 oscillators per side at dx = 0.1 cover the same unit square with the same Delta,
# so d_max = sqrt(2)*0.9 and q stays ~0.47 and ~0.15. It runs to t = 150, averages over
# the last 50 time units, and takes K = 0, 2, ..., 24.

# %%
SCENES = {0.46: "cases/kuramoto_q046.yaml", 0.14: "cases/kuramoto_q014.yaml"}
if QUICK:
    N_SIDE, T_END, T_WINDOW = 10, 150.0, 50.0
    K_VALUES = np.arange(0.0, 24.0 + 1e-9, 2.0)
    OVERRIDES = {
        "n": N_SIDE,
        "dx": 1.0 / N_SIDE,
        "simulated_time": T_END,
        "print_interval": 10,
        "t_avg": T_END - T_WINDOW + 0.05,
    }
else:
    N_SIDE, T_END, T_WINDOW = 20, 500.0, 200.0
    K_VALUES = np.arange(0.0, 24.0 + 1e-9, 1.0)
    OVERRIDES = {}  # the scenes as written (t_avg = 300.05)
N_OSC = N_SIDE**2
print(
    f"{'quick' if QUICK else 'full-size'} run: N = {N_OSC}, t = {T_END:g}, "
    f"R-bar over the last {T_WINDOW:g}, {len(K_VALUES)} K values x 2 ICs per q"
)

# %% [markdown]
# ## The sweeps
#
# One sweep per q over every (K, IC) pair. Besides R-bar the sweep records R at every output
# frame (every 10 time units), which tells a globally locked state (R constant in time,
# figure 6.2A, K = 20) from a partially locked one (R oscillating).

# %%
results = {}
for q, path in SCENES.items():
    scene = nj.load(ROOT / path, overrides=OVERRIDES)
    started = time.perf_counter()
    res = nj.sweep(scene, {"K": K_VALUES, "ic": [1, 2]}, outputs=["Rbar", "R"])
    print(f"q = {q}: {len(res.values)} runs in {time.perf_counter() - started:.1f} s")
    assert not res.diverged.any(), f"q = {q}: a run diverged"
    res.save(OUTPUT / f"kuramoto_q{round(q * 100):03d}", plot=False)
    results[q] = res

# %% [markdown]
# ## Critical couplings: numerical definitions
#
# With R-bar(K) of IC 1 and IC 2 on the K grid:
#
# * **locked**: a run is on the globally locked branch when R at every output frame inside
#   the averaging window equals R-bar within `LOCK_TOL` = 1e-3 (R constant in time; partially
#   locked states oscillate by 0.1 or more, locked ones are constant to round-off).
# * **K_C1** (IC 1 leaves the incoherent level): the last up-crossing of
#   `R_INC` = 2/sqrt(N) (twice the finite-size order of N random phases) by R-bar of IC 1,
#   interpolated linearly between the two grid points around it; R-bar stays above R_INC
#   for every larger K of the grid.
# * **K_C2** (IC 1 jumps to the locked branch): IC 1 is locked on every grid point from some
#   K up to the end of the grid; K_C2 is the midpoint between the first of them and the
#   grid point below it (resolution +- half a grid step). Not reached if IC 1 is not locked
#   at the largest K.
# * **K_C3** (IC 2 drops from the locked branch as K decreases): the same on the IC 2 curve.
#
# With these definitions K_C3 < K_C2 exactly when IC 2 is locked at some grid K where IC 1
# is not: the hysteresis window.
#
# * **dip** (large q): the largest decrease of IC 1's R-bar with increasing K between K_C1
#   and K_C2 (max over K_a < K_b of R-bar(K_a) - R-bar(K_b), grid points strictly inside
#   (K_C1, K_C2)): a local maximum followed by a lower value before the jump. A dip is a
#   decrease of more than `DIP_MIN` = 0.05.
# * **IC agreement** (small q): D(K), the mean of R-bar(IC 2) - R-bar(IC 1) over the grid
#   points within `K_HALF` = 2 of K. Hysteresis is IC 2 systematically above IC 1 over a
#   window of K, so |D| stays below `AGREE_TOL` = 0.1 without it (at q = 0.46 it is ~0.2
#   in the hysteresis window). Pointwise, R-bar of a partially locked state depends on the
#   initial condition at the 0.1 level with either sign (different cluster patterns), so
#   the smoothed difference is the robust measure; the pointwise maximum is printed too.

# %%
R_INC = 2.0 / np.sqrt(N_OSC)
LOCK_TOL = 1e-3
DIP_MIN = 0.05
K_HALF = 2.0
AGREE_TOL = 0.1


def curves(res):
    """K grid, R-bar[ic] and locked[ic] (ic = 1, 2), each ordered by K."""
    in_window = res.times > T_END - T_WINDOW
    samples = res.history["R"][in_window]  # (frames, runs)
    spread = np.abs(samples - res.outputs["Rbar"][None, :]).max(axis=0)
    out = {}
    for ic in (1, 2):
        sel = res.column("ic") == ic
        order = np.argsort(res.column("K")[sel])
        out[ic] = (
            res.column("K")[sel][order],
            res.outputs["Rbar"][sel][order],
            spread[sel][order] < LOCK_TOL,
        )
    return out


def k_c1(k, rbar, level=R_INC):
    """Last up-crossing of ``level``, linearly interpolated (nan: never above it at the end,
    -inf: above it on the whole grid)."""
    below = np.flatnonzero(rbar < level)
    if len(below) == 0:
        return -np.inf
    i = below[-1]
    if i == len(k) - 1:
        return np.nan
    return k[i] + (level - rbar[i]) / (rbar[i + 1] - rbar[i]) * (k[i + 1] - k[i])


def locked_from(k, locked):
    """Midpoint below the contiguous locked run that ends the grid, its bracket, or
    (inf, None) when the largest K is not locked."""
    if not locked[-1]:
        return np.inf, None
    unlocked = np.flatnonzero(~locked)
    if len(unlocked) == 0:
        return -np.inf, (None, k[0])
    i = unlocked[-1]
    return 0.5 * (k[i] + k[i + 1]), (k[i], k[i + 1])


def dip(k, rbar, kc1, kc2):
    """The largest drop of IC 1's R-bar from a value to a later one (larger K) on the grid
    points strictly between K_C1 and K_C2: (K before, R-bar before, K after, drop)."""
    sel = (k > kc1) & (k < kc2)
    ks, rs = k[sel], rbar[sel]
    best = (np.nan, np.nan, np.nan, 0.0)
    for i in range(len(rs) - 1):
        j = i + 1 + int(np.argmin(rs[i + 1 :]))
        if rs[i] - rs[j] > best[3]:
            best = (ks[i], rs[i], ks[j], rs[i] - rs[j])
    return best


def ic_difference(k, r1, r2, half=K_HALF):
    """D(K): the mean of R-bar(IC 2) - R-bar(IC 1) over grid points within ``half`` of K."""
    diff = r2 - r1
    return np.array([diff[np.abs(k - kk) <= half + 1e-9].mean() for kk in k])


analysis = {}
for q, res in results.items():
    c = curves(res)
    (k, r1, lock1), (_, r2, lock2) = c[1], c[2]
    kc1 = k_c1(k, r1)
    kc2, bracket2 = locked_from(k, lock1)
    kc3, bracket3 = locked_from(k, lock2)
    window = k[lock2 & ~lock1]  # IC 2 locked, IC 1 not
    d = ic_difference(k, r1, r2)
    analysis[q] = dict(
        k=k,
        r1=r1,
        r2=r2,
        lock1=lock1,
        lock2=lock2,
        kc1=kc1,
        kc2=kc2,
        kc3=kc3,
        bracket2=bracket2,
        bracket3=bracket3,
        window=window,
        dip=dip(k, r1, kc1, kc2),
        d_max=float(np.abs(d).max()),
        k_d_max=float(k[np.argmax(np.abs(d))]),
        pointwise=float(np.abs(r2 - r1).max()),
    )

# %% [markdown]
# ## Both q on the large-q hysteresis window
#
# The small-q claim where hysteresis would show: on the K values of the q = 0.46 window
# (IC 2 locked, IC 1 not, in unit steps of K), the mean of R-bar(IC 2) - R-bar(IC 1) is
# above `HYST_MIN` = 0.1 at q = 0.46 (IC 2 stays on the locked branch, IC 1 does not) and
# below `WINDOW_TOL` = 0.05 in magnitude at q = 0.14 (both initial conditions end on the
# same partially locked states). Full size: 0.23 and -0.01 (window K = 12..15). The quick
# grid (step 2) has only three points in the window, so quick mode sweeps both scenes again
# across it with unit step (one more sweep per q, two runs per K, a few seconds): 0.20 and
# -0.01 (window K = 12..16); with dt changed by +-5 % they stay at 0.18-0.20 and within
# 0.02 of 0. Pointwise, single K values at q = 0.14 differ by up to 0.2 just below the
# window (K = 10 in quick mode), hence the mean.

# %%
HYST_MIN = 0.1
WINDOW_TOL = 0.05

win = analysis[0.46]["window"]
k_win = np.arange(win.min(), win.max() + 1e-9, 1.0) if len(win) else np.array([])
for q, path in SCENES.items():
    a = analysis[q]
    if len(k_win) == 0:
        a["window_diff"], a["window_each"] = np.nan, np.array([])
        continue
    if QUICK:
        res = nj.sweep(
            nj.load(ROOT / path, overrides=OVERRIDES),
            {"K": k_win, "ic": [1, 2]},
            outputs=["Rbar", "R"],
        )
        assert not res.diverged.any(), f"q = {q}: a window run diverged"
        c = curves(res)
        each = c[2][1] - c[1][1]
    else:
        sel = np.isin(a["k"], k_win)
        each = (a["r2"] - a["r1"])[sel]
    a["window_diff"], a["window_each"] = float(each.mean()), each
    print(
        f"q = {q}: R-bar(IC 2) - R-bar(IC 1) at K = {', '.join(f'{k:g}' for k in k_win)}: "
        f"{' '.join(f'{d:+.3f}' for d in each)}, mean {a['window_diff']:+.3f}"
    )

# %% [markdown]
# ## Table of the critical couplings

# %%
step = K_VALUES[1] - K_VALUES[0]


def fmt(value, bracket=None):
    if np.isposinf(value):
        return f"> {K_VALUES[-1]:g}"
    if np.isneginf(value):
        return f"< {K_VALUES[0]:g}"
    if np.isnan(value):
        return "-"
    return f"{value:.2f}" + (f" ({bracket[0]:g}-{bracket[1]:g})" if bracket else "")


rows = [("q", "K_C1", "K_C2", "K_C3", "hysteresis window", "dip", "max|D|", "max|dR|")]
for q, a in analysis.items():
    win = f"K = {a['window'].min():g}..{a['window'].max():g}" if len(a["window"]) else "none"
    rows.append(
        (
            f"{q:.2f}",
            fmt(a["kc1"]),
            fmt(a["kc2"], a["bracket2"]),
            fmt(a["kc3"], a["bracket3"]),
            win,
            f"{a['dip'][3]:.3f}" if np.isfinite(a["kc2"]) else "-",
            f"{a['d_max']:.3f}",
            f"{a['pointwise']:.3f}",
        )
    )
widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
for j, r in enumerate(rows):
    print("  ".join(s.ljust(w) for s, w in zip(r, widths)))
    if j == 0:
        print("  ".join("-" * w for w in widths))
print(
    f"(K grid step {step:g}: K_C2, K_C3 are +-{step / 2:g}; R_INC = {R_INC:.3f}; "
    f"dip = largest decrease of IC 1 on (K_C1, K_C2); D = IC 2 - IC 1 averaged over "
    f"+-{K_HALF:g} in K; dR = IC 2 - IC 1 pointwise)"
)

for q, a in analysis.items():
    print(f"\nq = {q}:  K    R-bar IC 1  R-bar IC 2  (L: locked)")
    for kk, a1, a2, l1, l2 in zip(a["k"], a["r1"], a["r2"], a["lock1"], a["lock2"]):
        print(f"        {kk:4g}  {a1:.4f} {'L' if l1 else ' '}    {a2:.4f} {'L' if l2 else ' '}")

# %% [markdown]
# ## Figure 6.1, reproduced in shape

# %%
fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
for ax, (q, a) in zip(axes, analysis.items()):
    ax.plot(a["k"], a["r1"], "o-", ms=4, label="IC 1 (diffused)")
    ax.plot(a["k"], a["r2"], "^--", ms=4, mfc="none", label="IC 2 (synchronised)")
    ax.axhline(R_INC, color="0.6", lw=0.8, ls=":")
    for name, value, colour in (
        ("$K_{C1}$", a["kc1"], "C2"),
        ("$K_{C2}$", a["kc2"], "C3"),
        ("$K_{C3}$", a["kc3"], "C4"),
    ):
        if np.isfinite(value):
            ax.axvline(value, color=colour, lw=0.9, ls="-.")
            ax.text(
                value,
                1.02,
                name,
                color=colour,
                ha="center",
                va="bottom",
                transform=ax.get_xaxis_transform(),
            )
    ax.set_title(f"q = {q}  ({'quick, ' if QUICK else ''}N = {N_OSC})", pad=16)
    ax.set_xlabel("K")
    ax.set_xlim(K_VALUES[0], K_VALUES[-1])
    ax.set_ylim(0, 1)
    ax.legend(loc="upper left", fontsize=8)
axes[0].set_ylabel(r"$\bar R$")
fig.tight_layout()
figure = OUTPUT / "kuramoto_hysteresis.png"
fig.savefig(figure, dpi=120)
plt.close(fig)
print(f"figure: {figure}")

# %% [markdown]
# ## The dissertation's qualitative results
#
# Full size: for q = 0.46, K_C3 < K_C2 (hysteresis, with IC 2 clearly above IC 1 in the
# window) and IC 1 dips before it locks; for q = 0.14, no hysteresis window and the IC 1 and
# IC 2 curves agree (|D| < AGREE_TOL). K_C1 < K_C3 < K_C2 orders the large-q loop.
#
# Quick mode (N = 100, t = 150, K step 2) still shows the large-q loop and the dip, and the
# small-q system never locks from either initial condition. On the large-q hysteresis
# window the two ICs differ at q = 0.46 and agree at q = 0.14 (checked in both modes); the
# small-q IC difference over the whole grid is noisier at N = 100 and is asserted at full
# size only.

# %%
big, small = analysis[0.46], analysis[0.14]
failures = []


def check(ok, text):
    print(("  ok    " if ok else "  FAIL  ") + text)
    if not ok:
        failures.append(text)


print("checks:")
check(
    np.isfinite(big["kc2"]) and np.isfinite(big["kc3"]),
    f"q = 0.46: both initial conditions reach the locked branch on the grid "
    f"(K_C2 = {big['kc2']:g}, K_C3 = {big['kc3']:g})",
)
check(
    big["kc3"] < big["kc2"], f"q = 0.46: hysteresis, K_C3 = {big['kc3']:g} < K_C2 = {big['kc2']:g}"
)
check(
    big["d_max"] > AGREE_TOL,
    f"q = 0.46: IC 2 above IC 1 in the window, max |D| = {big['d_max']:.3f} > {AGREE_TOL}",
)
check(big["kc1"] < big["kc3"], f"q = 0.46: K_C1 = {big['kc1']:.2f} < K_C3 = {big['kc3']:g}")
kmax, rmax, kmin, drop = big["dip"]
check(
    drop > DIP_MIN,
    f"q = 0.46: IC 1 dips before K_C2: R-bar {rmax:.3f} at K = {kmax:g} "
    f"falls to {rmax - drop:.3f} at K = {kmin:g} (drop {drop:.3f} > {DIP_MIN})",
)
check(
    len(small["window"]) == 0,
    "q = 0.14: no K where IC 2 is locked and IC 1 is not "
    f"(K_C2 = {fmt(small['kc2'])}, K_C3 = {fmt(small['kc3'])})",
)
check(
    big["window_diff"] > HYST_MIN,
    f"q = 0.46: on its hysteresis window IC 2 - IC 1 = "
    f"{big['window_diff']:.3f} on average > {HYST_MIN}",
)
check(
    abs(small["window_diff"]) < WINDOW_TOL,
    f"q = 0.14: on the q = 0.46 window IC 1 and "
    f"IC 2 agree, mean difference {small['window_diff']:.3f}, |.| < {WINDOW_TOL}",
)
if not QUICK:
    check(
        small["d_max"] < AGREE_TOL,
        f"q = 0.14: IC 1 and IC 2 agree, max |D| = "
        f"{small['d_max']:.3f} (at K = {small['k_d_max']:g}) < {AGREE_TOL}",
    )
    check(
        np.isfinite(small["kc1"]),
        f"q = 0.14: synchronisation starts on the grid "
        f"(K_C1 = {small['kc1']:.2f}; q = 0.46: {big['kc1']:.2f})",
    )
assert not failures, "qualitative results of figure 6.1 not reproduced: " + "; ".join(failures)
print("all checks passed")
