"""Solitary-wave speed against amplitude (dissertation chapter 4, figs. 4.3 and 4.4).

Runs cases/solitary_wave.yaml (a wet-bed dam break in a channel of still-water depth
H = 0.103 m with penalty-force walls, docs/walls.md) for each column height H' and resolution
nH = H/dx, and treats the crest trajectory as the dissertation does: the crest position and
height (sampled every 5 ms of simulated time) are smoothed with a moving average over 20
samples (dT = 0.1 s), the smoothed series is resampled on a grid of step dT, and the speed
is the central difference of the smoothed position on that grid, (x(t + dT) - x(t - dT))/2dT
(``central``; differences of neighbouring samples of the smoothed series are several times
noisier). ``fit`` is the least-squares slope of the raw x(t) over the same 3 dT of samples
(for white noise about as noisy as ``central``: both are reported, the figure shows
``--speed``). Only the crest's first passage through a window away from both ends is used:
by default from 2 m past the gate to 1.5 m before the far wall of a 5 m channel (the
dissertation's window is 4-9 m past the gate of a 10 m channel). Nearer the gate the crest is
still forming (at H/dx >= 13 it is up to 0.08 c0 slower than c2 of its amplitude 1-1.6 m past
the gate, and back on c2 by ~2 m); nearer the far wall the water there has begun to rise
(``crest distance to the far wall when its level rises 2 mm``: 1.4-1.6 m in the 5 m
channel) and the crest runs 0.03-0.05 c0 faster than c2. Each point is an instantaneous
amplitude A/H and speed c/sqrt(gH), compared with the first-order (KdV) speed
c1 = c0 (1 + A/2H) and the second-order (Laitone 1960) speed c2 = c0 (1 + A/2H - 3A^2/20H^2);
sigma_II and sigma_I are the RMS deviations from c2 and c1 over the points, relative to c0
(the dissertation's eq. 4.11), bias_II and bias_I the mean deviations. Every run's sigma_II
is also given for the windows that start at 1.2 m or end at 0.6 m ("sigma_II by window").

Two crest trackers, both written by the scene and both reported:

* ``highest`` (the dissertation's): the x and y of the highest particle (y + dx/2 is the
  surface, as the still water's top row sits dx/2 below it). At these resolutions the surface
  particles near the crest differ in height by less than their jitter, so this x jumps
  between particles several dx apart and its central differences stay noise after smoothing.
* ``cap`` (the default, figure and CSV): x is the centroid of the particles above half the
  crest height, weighted by their height above that level (continuous in the positions);
  A is the water depth there, the particles' volume m/rho per unit length under a hat of
  half-width 2 dx, above the still-water depth measured the same way at x = 0.5 m before the
  wave comes.

Realisations: a run's sigma_II is mostly scatter, and the scatter depends on round-off: runs
that differ only in a jitter of the initial positions by 1e-3 dx (or in the frame length, which
shortens a step at each frame's end) give sigma_II from 0.017 to 0.041 at H' = 0.17 m, H/dx =
10. So each (H', H/dx) is run ``--realisations`` times (2 by default) with the positions
jittered by ``--jitter`` dx (1e-3) from seeds 1, 2, ...; sigma_II and bias_II are over the
pooled points of all of them, with each realisation's own sigma_II and the standard error of
their mean.

Writes docs/validation/NAME.csv (``--name``, solitary_wave by default; one row per point and
estimator), .png (c/sqrt(gH) against A/H with the c1 and c2 curves, as fig. 4.3, and
sigma_II against H/dx, as fig. 4.4) and .json (the command, the machine, a summary per
run). The crest series of each run are kept in benchmarks/results/solitary_wave/ (not
committed); ``--reuse`` reads them instead of running again. ``--fast`` (CI: ``nauticle
report --run --fast``) is a smoke run of the pipeline, H' = 0.24 m at H/dx = 6 in a 2.5 m
channel, ~30 s; its numbers are not a validation. ::

    python benchmarks/validation/solitary_wave.py [--nH 10 13 15] [--Hc 0.17 0.24] [--Lc 5]
        [--start 2.0] [--stop 1.5] [--speed central|fit] [--realisations 2] [--jitter 1e-3]
        [--set cfac=40 ...] [--reuse] [--cached-only] [--out docs/validation] [--name NAME]
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
from common import RESULTS, save  # noqa: E402

import nauticle_jax as nj  # noqa: E402
from nauticle_jax.cli import parse_sets, positive_int  # noqa: E402
from nauticle_jax.errors import CaseError  # noqa: E402

SCENE = ROOT / "cases" / "solitary_wave.yaml"
G, H = 9.81, 0.103
C0 = np.sqrt(G * H)
GATE = 0.13  # the column's length: the gate stands this far from the end wall
COLUMNS = ["t", "x_highest", "y_highest", "x_cap", "depth_cap", "depth_ahead", "y_left"]


def c1(a):
    """First-order (KdV) speed over c0 at relative amplitude a = A/H."""
    return 1 + a / 2


def c2(a):
    """Second-order (Laitone 1960) speed over c0."""
    return 1 + a / 2 - 3 * a**2 / 20


def run_tag(hc: float, nh: int, lc: float, precision: str, sets: dict) -> str:
    return f"Hc{hc:g}_nH{nh}_Lc{lc:g}_{precision}" + "".join(f"_{k}{v}" for k, v in sets.items())


def cached(hc: float, nh: int, lc: float, precision: str, sets: dict, cache: Path) -> bool:
    tag = run_tag(hc, nh, lc, precision, sets)
    return (cache / f"{tag}.npz").exists() and (cache / f"{tag}.json").exists()


def simulate(hc: float, nh: int, lc: float, precision: str, sets: dict, cache: Path, reuse: bool):
    """One run: the crest series (COLUMNS) and its cost; cached as .npz + .json."""
    tag = run_tag(hc, nh, lc, precision, sets)
    npz, meta = cache / f"{tag}.npz", cache / f"{tag}.json"
    if reuse and npz.exists() and meta.exists():
        print(f"  reusing {npz}", flush=True)
        return {**json.loads(meta.read_text()), "series": np.load(npz)["series"]}
    started = time.perf_counter()
    scene = nj.load(SCENE, overrides={"Hc": hc, "nH": nh, "Lc": lc, **sets}, precision=precision)
    consts = scene.setup.constant_values
    n = int(scene.plan.n)
    last = {"print": started, "alive": None}

    def progress(info):
        last["alive"] = info.alive
        now = time.perf_counter()
        if now - last["print"] > 60 or info.time >= info.simulated_time - 1e-9:
            last["print"] = now
            print(
                f"  H'={hc} nH={nh}: t={info.time:.2f}/{info.simulated_time:.2f} s "
                f"steps={info.total_steps} wall={now - started:.0f} s",
                flush=True,
            )

    result = scene.run(vtk=False, hdf5=False, progress=progress)
    info = {
        "Hc": hc,
        "nH": nh,
        "Lc": lc,
        "set": sets,
        "precision": precision,
        "L": float(consts["L"]),
        "dx": float(consts["dx"]),
        "c/c0": float(consts["c"]) / C0,
        "particles": n,
        "lost": 0 if last["alive"] is None else n - int(last["alive"]),
        "steps": int(result.steps),
        "run_s": round(float(result.seconds), 1),
        "compile_s": round(float(result.compile_seconds), 2),
        "wall_s": round(time.perf_counter() - started, 1),
    }
    series = np.concatenate([frame[0] for frame in result.series])
    cache.mkdir(parents=True, exist_ok=True)
    np.savez(npz, series=series)
    meta.write_text(json.dumps(info, indent=1) + "\n")
    return {**info, "series": series}


def moving_average(a: np.ndarray, n: int) -> np.ndarray:
    return np.convolve(a, np.ones(n) / n, mode="valid")


def crest_points(
    run: dict, crest: str, start: float, stop: float, width: int, speed: str = "central"
) -> dict:
    """Instantaneous (t, x, A/H, c/c0) of the crest in the window, on a grid of ``width``.

    ``speed``: ``central`` (the dissertation's: moving average over ``width`` samples, then
    central differences over +-width on the grid) or ``fit`` (the least-squares slope of the
    raw x(t) over the same 3 width samples that a central difference draws on; A/H is averaged
    over them too).
    """
    col = dict(zip(COLUMNS, run["series"].T))
    t = col["t"]
    if crest == "cap":
        x = col["x_cap"]
        amp = (col["depth_cap"] - col["depth_ahead"][t < 0.5].mean()) / H
    else:
        x = col["x_highest"]
        amp = (col["y_highest"] + run["dx"] / 2 - H) / H
    # from the first sample of a real wave (A/H > 0.05: before it comes, the highest particle
    # is surface noise anywhere) past the window's start, to its first arrival at the far end
    begin = np.nonzero((x < run["L"] - GATE - start) & (amp > 0.05))[0]
    if len(begin) == 0:
        raise SystemExit(f"H'={run['Hc']} nH={run['nH']}: no crest reached the window")
    i0 = begin[0]
    past = np.nonzero(x[i0:] <= stop)[0]
    i1 = i0 + past[0] if len(past) else len(t)
    if i1 - i0 < 3 * width:
        raise SystemExit(f"H'={run['Hc']} nH={run['nH']}: the crest spent too little time there")
    if speed == "fit":
        tw, xw_, aw = t[i0:i1], x[i0:i1], amp[i0:i1]
        half = (3 * width) // 2
        idx = np.arange(half, len(tw) - half, width)
        c, ts, xs, amps = [], [], [], []
        for j in idx:
            sl = slice(j - half, j + half + 1)
            slope = np.polyfit(tw[sl] - tw[j], xw_[sl], 1)[0]
            c.append(-slope / C0)
            ts.append(tw[sl].mean())
            xs.append(xw_[sl].mean())
            amps.append(aw[sl].mean())
        return {"t": np.array(ts), "x": np.array(xs), "A/H": np.array(amps), "c/c0": np.array(c)}
    ts, xs, amps = (moving_average(a[i0:i1], width) for a in (t, x, amp))
    # resampled on a grid of the filter width dT; speed: central differences on that grid
    idx = np.arange(width, len(ts) - width, width)
    c = -(xs[idx + width] - xs[idx - width]) / (ts[idx + width] - ts[idx - width]) / C0
    return {"t": ts[idx], "x": xs[idx], "A/H": amps[idx], "c/c0": c}


def summarise(run: dict, pts: dict) -> dict:
    a, c = pts["A/H"], pts["c/c0"]
    keys = ("Hc", "nH", "L", "c/c0", "particles", "lost", "steps", "run_s", "wall_s")
    return {
        **{("sound speed/c0" if k == "c/c0" else k): run[k] for k in keys},
        "compile_s": run.get("compile_s"),
        "set": run.get("set", {}),
        "H/dx": round(H / run["dx"], 3),
        "points": len(a),
        "t range": [round(float(pts["t"][0]), 3), round(float(pts["t"][-1]), 3)],
        "x range": [round(float(pts["x"][0]), 3), round(float(pts["x"][-1]), 3)],
        "A/H range": [round(float(a.max()), 4), round(float(a.min()), 4)],
        "mean A/H": float(a.mean()),
        "mean A/dx": float(a.mean() * H / run["dx"]),  # the crest's height in particle rows
        "mean c/c0": float(c.mean()),
        "mean c2/c0": float(c2(a).mean()),
        "mean c1/c0": float(c1(a).mean()),
        "bias_II": float(np.mean(c - c2(a))),
        "bias_I": float(np.mean(c - c1(a))),
        "sigma_II": float(np.sqrt(np.mean((c - c2(a)) ** 2))),
        "sigma_I": float(np.sqrt(np.mean((c - c1(a)) ** 2))),
        "crest distance to the far wall when its level rises 2 mm": far_wall_rise(run),
    }


def realisation(sets: dict, args, seed: int) -> dict:
    """The overrides of one realisation: the user's, the initial jitter and the seed."""
    return {**sets, "jit": args.jitter, "rseed": seed}


def pooled(per: list[dict], seeds: list[int]) -> dict:
    """The points of every realisation together, with the seed of each point."""
    out = {k: np.concatenate([p[k] for p in per]) for k in per[0]}
    out["seed"] = np.concatenate([np.full(len(p["t"]), k) for p, k in zip(per, seeds)])
    return out


def summarise_ensemble(ensemble: list[dict], per: list[dict], pts: dict, seeds: list[int]):
    """:func:`summarise` of the pooled points, with each realisation's sigma_II and cost.

    sigma_II of the pool is the RMS over all realisations' points; its standard error is the
    spread of the realisations' own sigma_II over sqrt(R) (None with one realisation).
    """
    s = summarise(ensemble[0], pts)
    each = [summarise(run, p) for run, p in zip(ensemble, per)]
    sig = [e["sigma_II"] for e in each]
    s["realisations"] = len(ensemble)
    s["seeds"] = seeds
    s["sigma_II of each realisation"] = [round(v, 5) for v in sig]
    s["sigma_II standard error"] = (
        float(np.std(sig, ddof=1) / np.sqrt(len(sig))) if len(sig) > 1 else None
    )
    s["bias_II of each realisation"] = [round(e["bias_II"], 5) for e in each]
    for k in ("run_s", "wall_s"):
        s[k] = round(float(np.mean([run[k] for run in ensemble])), 1)  # per realisation
    s["compile_s"] = ensemble[0].get("compile_s")
    return s


def far_wall_rise(run: dict, rise: float = 0.002) -> float | None:
    """Where the crest (cap tracker) is when the water at the far wall has risen by ``rise``.

    The water ahead of the SPH crest rises long before a KdV profile's tail would reach it (a
    few mm more than 1 m ahead); once the crest runs into that raised water near the far wall
    it is no longer a wave on still water of depth H, so the window ends before it.
    """
    col = dict(zip(COLUMNS, run["series"].T))
    level = col["y_left"] + run["dx"] / 2 - H
    # after the crest is 1.2 m past the gate (the start's slosh at the wall has died down)
    amp = (col["depth_cap"] - col["depth_ahead"][col["t"] < 0.5].mean()) / H
    passed = np.nonzero((col["x_cap"] < run["L"] - GATE - 1.2) & (amp > 0.05))[0]
    if len(passed) == 0:
        return None
    late = np.nonzero((level > rise) & (np.arange(len(level)) > passed[0]))[0]
    return None if len(late) == 0 else round(float(col["x_cap"][late[0]]), 3)


def plot(results: list[tuple[dict, dict]], path: Path, crest: str) -> None:
    """Figure 4.3 (speed against amplitude) and figure 4.4 (sigma_II against resolution)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.6), gridspec_kw={"width_ratios": [3, 2]})
    lo = min(p["A/H"].min() for _, p in results)
    hi = max(p["A/H"].max() for _, p in results)
    a = np.linspace(max(0.0, lo - 0.03), hi + 0.03, 200)
    ax.plot(a, c1(a), "k--", lw=1, label="1st order (KdV) c1")
    ax.plot(a, c2(a), "k-", lw=1, label="2nd order (Laitone) c2")
    markers = "osD^vP*X"
    resolutions = sorted({s["nH"] for s, _ in results})
    colours = {0.17: "tab:blue", 0.24: "tab:red"}
    for s, p in results:
        ax.plot(
            p["A/H"],
            p["c/c0"],
            markers[resolutions.index(s["nH"]) % len(markers)],
            ms=4.5,
            mfc="none",
            color=colours.get(s["Hc"], "tab:green"),
            label=f"H' = {s['Hc']} m, H/dx = {s['nH']}: σII = {s['sigma_II']:.4f}",
        )
    ax.set_xlabel("A/H")
    ax.set_ylabel("c/√(gH)")
    ax.set_title(f"Solitary wave, 2-D SPH with penalty walls (crest: {crest})", fontsize=9)
    ax.legend(fontsize=7)
    for hc in sorted({s["Hc"] for s, _ in results}):
        rows = sorted((s for s, _ in results if s["Hc"] == hc), key=lambda s: s["nH"])
        colour = colours.get(hc, "tab:green")
        nh = [s["nH"] for s in rows]
        err = [s.get("sigma_II standard error") or 0.0 for s in rows]
        bx.errorbar(
            nh,
            [s["sigma_II"] for s in rows],
            yerr=err,
            fmt="o-",
            capsize=3,
            color=colour,
            label=f"H' = {hc} m (bars: standard error over the seeds)",
        )
        bx.plot(
            nh,
            [abs(s["bias_II"]) for s in rows],
            "x:",
            color=colour,
            label=f"|bias_II|, H' = {hc} m",
        )
    bx.set_xlabel("H/dx")
    bx.set_ylabel("σII (RMS of c - c2, over c0)")
    bx.set_ylim(bottom=0)
    bx.set_xticks(resolutions)
    bx.set_title("RMS deviation from c2 against resolution (fig. 4.4)", fontsize=9)
    bx.legend(fontsize=7)
    bx.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nH", type=int, nargs="+", default=[10, 13, 15], help="rows over H")
    ap.add_argument("--Hc", type=float, nargs="+", default=[0.17, 0.24], help="column height H'")
    ap.add_argument("--Lc", type=float, default=5.0, help="channel length, m")
    ap.add_argument("--set", nargs="*", default=[], metavar="NAME=VALUE", help="more overrides")
    ap.add_argument("--precision", default="double")
    ap.add_argument("--crest", choices=["cap", "highest"], default="cap", help="for the figure")
    ap.add_argument("--speed", choices=["central", "fit"], default="central", help="for the figure")
    ap.add_argument("--start", type=float, default=2.0, help="window start, m past the gate")
    ap.add_argument("--stop", type=float, default=1.5, help="window end, m from the far wall")
    ap.add_argument("--width", type=int, default=20, help="moving-average samples")
    ap.add_argument(
        "--realisations",
        type=positive_int,
        default=2,
        help="runs per (H', H/dx) that differ only in the initial jitter's seed",
    )
    ap.add_argument("--jitter", type=float, default=1e-3, help="initial position jitter, over dx")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "validation")
    ap.add_argument(
        "--name",
        default="solitary_wave",
        help="stem of the files written into --out (NAME.json, .csv, .png)",
    )
    ap.add_argument("--cache", type=Path, default=RESULTS / "solitary_wave")
    ap.add_argument("--reuse", action="store_true", help="read cached runs instead of running")
    ap.add_argument(
        "--cached-only",
        action="store_true",
        help="with --reuse: leave out the (H', nH) pairs that have no cached run",
    )
    ap.add_argument(
        "--fast",
        action="store_true",
        help="CI smoke run: H' = 0.24 m, H/dx = 6, 2.5 m channel, window 1.2 to 0.6 m (no reuse)",
    )
    args = ap.parse_args()
    if args.fast:
        args.Hc, args.nH, args.Lc, args.reuse, args.realisations = [0.24], [6], 2.5, False, 1
        args.start, args.stop = 1.2, 0.6
    try:
        sets = parse_sets(args.set)
    except CaseError as err:
        ap.error(str(err))
    # the same runs seen through the earlier window too (from 1.2 to 0.6 m)
    windows = sorted({(1.2, 0.6), (1.2, args.stop), (args.start, 0.6), (args.start, args.stop)})

    runs, left_out = [], []
    # realisation by realisation, so that an interrupted ladder has whole ensembles of fewer
    done = {}
    for k in range(1, args.realisations + 1):
        for hc in args.Hc:
            for nh in args.nH:
                over = realisation(sets, args, k)
                if args.cached_only and not cached(
                    hc, nh, args.Lc, args.precision, over, args.cache
                ):
                    continue
                done[(hc, nh, k)] = simulate(
                    hc, nh, args.Lc, args.precision, over, args.cache, args.reuse
                )
    for hc in args.Hc:
        for nh in args.nH:
            seeds = [k for k in range(1, args.realisations + 1) if (hc, nh, k) in done]
            if not seeds:  # only with --cached-only
                print(f"  H'={hc} nH={nh}: no cached run, left out (--cached-only)")
                left_out.append({"Hc": hc, "nH": nh})
                continue
            ensemble = [done[(hc, nh, k)] for k in seeds]
            pts, summ = {}, {}
            for m in ("cap", "highest"):
                for sp in ("central", "fit"):
                    key = m if sp == "central" else f"{m} fit"
                    per = [
                        crest_points(run, m, args.start, args.stop, args.width, sp)
                        for run in ensemble
                    ]
                    pts[key] = pooled(per, seeds)
                    summ[key] = summarise_ensemble(ensemble, per, pts[key], seeds)
            by_window = {}
            for st, sp in windows:
                row = {}
                for m in ("cap", "highest"):
                    try:
                        per = [crest_points(r, m, st, sp, args.width, args.speed) for r in ensemble]
                        row[m] = round(summarise(ensemble[0], pooled(per, seeds))["sigma_II"], 5)
                    except SystemExit:
                        row[m] = None
                by_window[f"{st:g} m past the gate to {sp:g} m before the far wall"] = row
            summ["cap"]["sigma_II by window"] = by_window
            runs.append({"summary": summ, "points": pts})

    head = (
        f"{'H/dx':>4} {'Hc':>5} {'parts':>6} {'steps':>6} {'wall s':>6} {'pts':>3} {'A/H':>6} "
        f"{'c/c0':>6} {'c2/c0':>6} {'c1/c0':>6} {'biasII':>7} {'sigII':>6} {'biasI':>7} {'sigI':>6}"
    )
    figure_key = args.crest if args.speed == "central" else f"{args.crest} fit"
    for method in ("cap", "cap fit", "highest", "highest fit"):
        print(f"\ncrest: {method}" + (" (figure, CSV, summary)" if method == figure_key else ""))
        print(head)
        for r in runs:
            s = r["summary"][method]
            print(
                f"{s['nH']:>4} {s['Hc']:>5} {s['particles']:>6} {s['steps']:>6} "
                f"{s['wall_s']:>6.0f} {s['points']:>3} {s['mean A/H']:>6.3f} "
                f"{s['mean c/c0']:>6.3f} {s['mean c2/c0']:>6.3f} {s['mean c1/c0']:>6.3f} "
                f"{s['bias_II']:>7.4f} {s['sigma_II']:>6.4f} {s['bias_I']:>7.4f} "
                f"{s['sigma_I']:>6.4f}"
            )
    print(f"\nsigma_II ({args.speed} speeds, cap/highest) by window:")
    for r in runs:
        s = r["summary"]["cap"]
        print(f"  H'={s['Hc']} H/dx={s['nH']}:")
        for k, v in s["sigma_II by window"].items():
            print(f"    {k}: {v['cap']} / {v['highest']}")

    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / f"{args.name}.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["crest", "Hc", "nH", "seed", "t", "x", "A/H", "c/c0", "c1/c0", "c2/c0"])
        for r in runs:
            for method in ("cap", "cap fit", "highest", "highest fit"):
                s, p = r["summary"][method], r["points"][method]
                for k in range(len(p["t"])):
                    a = p["A/H"][k]
                    values = (p["t"][k], p["x"][k], a, p["c/c0"][k], c1(a), c2(a))
                    row = [method, s["Hc"], s["nH"], int(p["seed"][k])]
                    w.writerow(row + [f"{v:.6g}" for v in values])
    results = [(r["summary"][figure_key], r["points"][figure_key]) for r in runs]
    plot(results, args.out / f"{args.name}.png", figure_key)

    def shown(v):
        if not isinstance(v, Path):
            return v
        v = v.resolve()
        return str(v.relative_to(ROOT)) if v.is_relative_to(ROOT) else str(v)

    payload = {
        "scene": str(SCENE.relative_to(ROOT)),
        "settings": {k: shown(v) for k, v in vars(args).items()},
        "runs": [r["summary"] for r in runs],
        "left out (not run)": left_out,
        "summary": report_summary([r["summary"] for r in runs], figure_key, args),
    }
    print(f"saved {save(args.name, payload, args.out / f'{args.name}.json')}")
    print(f"saved {args.out / f'{args.name}.csv'} and {args.out / f'{args.name}.png'}")


def convergence_order(n_h, sigma) -> tuple[float, float | None]:
    """The order ``p`` of ``sigma ~ (H/dx)^-p``: the least-squares slope of ``log sigma``
    against ``log(H/dx)``, negated, and its standard error (None with fewer than 3 points)."""
    x, y = np.log(np.asarray(n_h, float)), np.log(np.asarray(sigma, float))
    if x.size < 2:
        raise ValueError("a convergence order needs at least two resolutions")
    slope, intercept = np.polyfit(x, y, 1)
    if x.size < 3:
        return float(-slope), None
    resid = y - (slope * x + intercept)
    se = np.sqrt(np.sum(resid**2) / (x.size - 2) / np.sum((x - x.mean()) ** 2))
    return float(-slope), float(se)


def report_summary(runs: list[dict], crest: str = "cap", args=None) -> dict:
    """The ``nauticle report`` summary: RMS deviation of the crest speed from c2 per run.

    The check "below coarser" compares sigma_II with the same column height's next coarser
    H/dx (figure 4.4's claim: it decreases with resolution); "order p (fit)", on each column
    height's finest row, is the order of a power-law fit over all its resolutions
    (:func:`convergence_order`, with its standard error): the trend that single steps
    within the scatter of the metric may hide.
    """
    rows = []
    previous: dict[float, float] = {}
    ordered = sorted(runs, key=lambda r: (r[crest]["Hc"], r[crest]["nH"]))
    series: dict[float, list] = {}
    for r in ordered:
        series.setdefault(r[crest]["Hc"], []).append((r[crest]["nH"], r[crest]["sigma_II"]))
    for r in ordered:
        s = r[crest]
        coarser = previous.get(s["Hc"])
        previous[s["Hc"]] = s["sigma_II"]
        points = series[s["Hc"]]
        order = ""
        if len(points) >= 2 and s["nH"] == points[-1][0]:
            p, se = convergence_order(*zip(*points))
            order = f"{p:.2f}" + ("" if se is None else f" ± {se:.2f}")
            order += f" (H/dx {points[0][0]:g}-{points[-1][0]:g})"
        rows.append(
            {
                "series": f"H' = {s['Hc']:g} m",
                "label": f"H/dx = {s['nH']:g}",
                "particles": s["particles"],
                "steps": s["steps"],
                "wall_s": s["wall_s"],
                "compile_s": s.get("compile_s"),
                "error": s["sigma_II"],
                "checks": {
                    "mean A/H": f"{s['mean A/H']:.3f}",
                    "mean A/dx": f"{s['mean A/dx']:.2f}",
                    "mean c/c0 (c2/c0)": f"{s['mean c/c0']:.3f} ({s['mean c2/c0']:.3f})",
                    "realisations": str(s.get("realisations", 1)),
                    "standard error": ""
                    if s.get("sigma_II standard error") is None
                    else f"{s['sigma_II standard error']:.4f}",
                    "bias_II": f"{s['bias_II']:+.4f}",
                    "closer to c2 than c1": "yes" if s["sigma_II"] < s["sigma_I"] else "no",
                    "below coarser": ""
                    if coarser is None
                    else ("yes" if s["sigma_II"] < coarser else "no"),
                    "order p (fit)": order,
                },
            }
        )
    where, channel, name = "", "", "solitary_wave"
    if args is not None:
        where = (
            f"; L = {args.Lc:g} m channel, window from {args.start:g} m past the gate to "
            f"{args.stop:g} m before the far wall; the points of up to {args.realisations} "
            f"realisation(s) pooled (the column realisations), initial positions jittered by "
            f"{args.jitter:g} dx"
        )
        channel, name = f", {args.Lc:g} m channel", args.name
    return {
        "title": f"Solitary wave in a wave channel{channel} (dissertation chapter 4, "
        "figures 4.3-4.4)",
        "reference": "first-order (KdV) c1 = c0(1 + A/2H) and second-order (Laitone) "
        "c2 = c0(1 + A/2H - 3A^2/20H^2), c0 = sqrt(gH)",
        "metric": f"RMS deviation of the crest speed from c2, over c0 ({crest} tracker{where})",
        "rows": rows,
        "figure": f"{name}.png",
    }


if __name__ == "__main__":
    main()
