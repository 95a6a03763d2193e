"""Dam break against experiment: Lobovsky et al. 2014 pressures and levels, Martin & Moyce fronts.

Runs ``cases/dam_break.yaml`` at each ``--nH`` (particles over the column height H = 0.3 m):

* the Lobovsky column (A x H = 0.6 m x 0.3 m) to t sqrt(g/H) = 7: sensor 1's first rise above
  0.1 rho g H (experiment t* = 2.44, acceptance within 0.15), its mean over t* in [3, 5] after
  a Gaussian low-pass filter (standard deviation 0.01 s; the dissertation's section 3.3.3
  filters with a 0.02 s window; acceptance 0.6-0.8 rho g H), the same for sensors 2-4 against
  the experiment's means, and the water levels at H1-H4 (RMS of h/H against the experiment,
  which covers t* <= 11; compared where the run has data), and the surge's arrival at H2-H4
  (first t* with water at the gauge) against the experiment's first non-zero level;
* a square column (A = H = 0.3 m, ``--set A=0.3``) to T = t sqrt(g/a) = 3.4 in a tank
  Lt = 2.4 m long: the surge front Z = x/a against the Martin & Moyce 1952 table (acceptance:
  RMS relative deviation <= 10 %), the front speed dZ/dT over T in [2, 3] against the table's,
  and how far the table lags the run in T at its first three points. The longer tank keeps the
  far wall out of the measurement: no front passes Ritter's x = a (1 + 2T) = 2.34 m by T = 3.4,
  while in the 1.61 m tank a front reaches the wall (Z = 5.37) near the last table point (at
  H/dx = 40 at T = 3.32; without wall friction at T = 2.96) and is stopped there.

Prints a table and writes ``docs/validation/dam_break.json`` (numbers, wall times, the
command), ``dam_break.csv`` (one row per run) and ``dam_break.png`` (sensor 1 and the fronts).

    python benchmarks/validation/dam_break.py [--nH 40 60] [--out docs/validation]

``--set NAME=VALUE`` (repeatable) overrides a constant of the scene in every run, for the
diagnostics its header quotes (e.g. ``--set noslip=0``: free-slip walls; ``--set alpha=0.01``);
the committed results use none.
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
from common import machine  # noqa: E402

import nauticle_jax as nj  # noqa: E402
from nauticle_jax.cli import parse_sets  # noqa: E402
from nauticle_jax.errors import CaseError  # noqa: E402

SCENE = ROOT / "cases" / "dam_break.yaml"
DATA = Path(__file__).resolve().parent / "data" / "lobovsky2014"  # see data/README.md
G, H, RHO0 = 9.81, 0.3, 1000.0
LT_SQUARE = 2.4  # m, the tank of the square-column runs (see the docstring)
# Martin & Moyce 1952, square column (n^2 = 1): T = t sqrt(g/a), Z = x/a (validation.md section 2)
MARTIN_MOYCE = np.array(
    [
        (0.43, 1.11),
        (0.80, 1.44),
        (1.14, 1.89),
        (1.45, 2.33),
        (1.76, 2.78),
        (2.07, 3.22),
        (2.40, 3.67),
        (2.71, 4.11),
        (3.04, 4.56),
        (3.32, 5.00),
    ]
)
# sensor number -> file suffix of Fig18 (validation.md: _5 is sensor 1, _4 sensor 2, _2 sensor 3,
# _1 sensor 4); gauge -> Fig16 file
SENSOR_FILES = {1: 5, 2: 4, 3: 2, 4: 1}
LEVEL_FILES = {"H1": "H1_2", "H2": "H2_3", "H3": "H3_3", "H4": "H4_4"}
SIGMA = 0.01  # s, Gaussian filter of the pressure series
EXTRA: dict[str, str] = {}  # --set overrides, applied to every run


def gaussian_filter(t: np.ndarray, y: np.ndarray, sigma: float) -> np.ndarray:
    """``y`` (on the uniform times ``t``) low-passed by a Gaussian of standard deviation
    ``sigma`` truncated at 3 sigma, renormalised where the window leaves the series."""
    step = float(np.median(np.diff(t)))
    half = max(1, int(round(3 * sigma / step)))
    k = np.exp(-0.5 * (np.arange(-half, half + 1) * step / sigma) ** 2)
    y = np.nan_to_num(y)
    num = np.convolve(y, k, mode="same")
    den = np.convolve(np.ones_like(y), k, mode="same")
    return num / den


def experiment_sensor(n: int) -> np.ndarray:
    """Lobovsky's event 5, sensor ``n``: columns t sqrt(g/H), p/(rho g H)."""
    return np.loadtxt(DATA / f"Fig18_peak_event_5_sensors_{SENSOR_FILES[n]}.dat.gz")


def front_speed(T: np.ndarray, Z: np.ndarray, lo: float = 2.0, hi: float = 3.0) -> float:
    """Least-squares slope dZ/dT of the front over ``lo <= T <= hi``."""
    m = (T >= lo) & (T <= hi)
    return float(np.polyfit(T[m], Z[m], 1)[0])


def first_rise(tstar: np.ndarray, p: np.ndarray, level: float = 0.1) -> float:
    """First t* where p/(rho g H) exceeds ``level`` (NaN if never)."""
    above = np.nonzero(p > level)[0]
    return float(tstar[above[0]]) if above.size else float("nan")


def run(nH: int, overrides: dict) -> tuple[dict[str, np.ndarray], dict]:
    """One run of the scene: its output series as arrays, and timings."""
    overrides = {**EXTRA, **overrides}
    t0 = time.perf_counter()
    scene = nj.load(SCENE, overrides={"nH": nH, **overrides})
    loaded = time.perf_counter() - t0
    result = scene.run(None, vtk=False, hdf5=False)
    series = {}
    for k, name in enumerate(("levels", "sensors")):
        rows = [np.asarray(r) for frame in result.series for r in frame[k]]
        series[name] = np.vstack(rows)
    info = {
        "nH": nH,
        "particles": scene.plan.n,
        "steps": result.steps,
        "run_s": result.seconds,
        "compile_s": result.compile_seconds,
        "load_s": loaded,
        "overrides": {k: str(v) for k, v in overrides.items()},
    }
    return series, info


def lobovsky(nH: int) -> tuple[dict, dict]:
    """The Lobovsky column at resolution ``nH``: metrics and the series to plot."""
    series, info = run(nH, {})
    s, lv = series["sensors"], series["levels"]
    tstar = s[:, 0] * np.sqrt(G / H)
    metrics: dict = {"run": "lobovsky", **info}
    plots = {"tstar": tstar}
    for n in (1, 2, 3, 4):
        p = s[:, n] / (RHO0 * G * H)
        pf = gaussian_filter(s[:, 0], p, SIGMA)
        exp = experiment_sensor(n)
        window = (tstar >= 3) & (tstar <= 5)
        ewindow = (exp[:, 0] >= 3) & (exp[:, 0] <= 5)
        metrics[f"sensor{n}_rise"] = first_rise(tstar, p)
        metrics[f"sensor{n}_rise_exp"] = first_rise(exp[:, 0], exp[:, 1])
        metrics[f"sensor{n}_mean_3_5"] = float(np.mean(pf[window]))
        metrics[f"sensor{n}_mean_3_5_exp"] = float(np.mean(exp[ewindow, 1]))
        plots[f"p{n}"] = pf
    tl = lv[:, 0] * np.sqrt(G / H)
    for k, gauge in enumerate(("H1", "H2", "H3", "H4"), start=1):
        exp = np.loadtxt(DATA / f"Fig16_WaterLevels_{LEVEL_FILES[gauge]}.dat.gz")
        inside = exp[:, 0] <= tl[-1]
        sim = np.interp(exp[inside, 0], tl, lv[:, k] / H)
        metrics[f"level_{gauge}_rms"] = float(np.sqrt(np.mean((sim - exp[inside, 1]) ** 2)))
        if gauge != "H1":  # the surge's arrival: the first water at the gauge
            metrics[f"arrival_{gauge}"] = first_rise(tl, lv[:, k], 0.0)
            metrics[f"arrival_{gauge}_exp"] = first_rise(exp[:, 0], exp[:, 1], 0.0)
        plots[f"level_{gauge}"] = (tl, lv[:, k] / H)
    return metrics, plots


def martin_moyce(nH: int) -> tuple[dict, dict]:
    """The square column at resolution ``nH``: the surge front against Martin & Moyce."""
    a = H
    t_end = 3.4 / np.sqrt(G / a)
    series, info = run(nH, {"A": a, "Lt": LT_SQUARE, "simulated_time": round(t_end, 4)})
    lv = series["levels"]
    T = lv[:, 0] * np.sqrt(G / a)
    Z = lv[:, 5] / a
    sim = np.interp(MARTIN_MOYCE[:, 0], T, Z)
    rel = (sim - MARTIN_MOYCE[:, 1]) / MARTIN_MOYCE[:, 1]
    table = MARTIN_MOYCE[(MARTIN_MOYCE[:, 0] >= 2) & (MARTIN_MOYCE[:, 0] <= 3)]
    lag = MARTIN_MOYCE[:3, 0] - np.interp(MARTIN_MOYCE[:3, 1], Z, T)
    metrics = {
        "run": "martin_moyce",
        **info,
        "front_rms_rel": float(np.sqrt(np.mean(rel**2))),
        "front_max_rel": float(np.max(np.abs(rel))),
        "front_Z": [float(z) for z in sim],
        "front_speed_T2_3": front_speed(T, Z),
        "front_speed_T2_3_exp": float(np.polyfit(table[:, 0], table[:, 1], 1)[0]),
        "front_lag_T_early": [float(x) for x in lag],
    }
    return metrics, {"T": T, "Z": Z}


def summary(lob: list[tuple[dict, dict]], mm: list[tuple[dict, dict]]) -> dict:
    """The ``nauticle report`` summary: one row per run with its acceptance checks."""
    rows = []
    for m, _ in lob:
        levels = [m[f"level_H{k}_rms"] for k in (1, 2, 3, 4)]
        rise, plateau = m["sensor1_rise"], m["sensor1_mean_3_5"]
        rows.append(
            {
                "series": "Lobovsky: RMS of h/H at H1-H4",
                "label": f"H/dx = {m['nH']}",
                "particles": m["particles"],
                "steps": m["steps"],
                "wall_s": m["run_s"],
                "compile_s": m.get("compile_s"),
                "error": float(np.sqrt(np.mean(np.square(levels)))),
                "checks": {
                    "sensor-1 rise t* (2.44 +- 0.15)": f"{rise:.2f} "
                    + ("ok" if abs(rise - 2.44) <= 0.15 else "no"),
                    "p1 mean, t* in [3, 5] (0.6-0.8)": f"{plateau:.2f} "
                    + ("ok" if 0.6 <= plateau <= 0.8 else "no"),
                },
            }
        )
    for m, _ in mm:
        rows.append(
            {
                "series": "square column: front vs Martin & Moyce",
                "label": f"H/dx = {m['nH']}",
                "particles": m["particles"],
                "steps": m["steps"],
                "wall_s": m["run_s"],
                "compile_s": m.get("compile_s"),
                "error": m["front_rms_rel"],
                "checks": {
                    "front RMS <= 10 %": f"{100 * m['front_rms_rel']:.1f} % "
                    + ("ok" if m["front_rms_rel"] <= 0.10 else "no")
                },
            }
        )
    return {
        "title": "Dam break (Lobovsky et al. 2014; Martin & Moyce 1952)",
        "reference": "experiment: sensor pressures and water levels of Lobovsky et al. 2014 "
        "(event 5, H = 0.3 m), the surge front of Martin & Moyce 1952 (square column)",
        "metric": "Lobovsky runs: RMS of h/H over the gauges H1-H4; square column: RMS "
        "relative deviation of the front Z(T) from the table, T <= 3.32",
        "rows": rows,
        "figure": "dam_break.png",
    }


def plot(lob: list[tuple[dict, dict]], mm: list[tuple[dict, dict]], path: Path) -> None:
    """Sensor 1 and 4 against the experiment, the fronts against Martin & Moyce."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    for ax, n in zip(axes[0], (1, 4)):
        exp = experiment_sensor(n)
        ax.plot(exp[:, 0], exp[:, 1], "k", lw=0.6, label="Lobovsky et al. 2014 (event 5)")
        for m, pl in lob:
            ax.plot(pl["tstar"], pl[f"p{n}"], lw=0.9, label=f"SPH H/dx = {m['nH']}")
        ax.set(xlim=(2, 7), ylim=(-0.2, 2.5), xlabel="t sqrt(g/H)", ylabel="p / (rho g H)")
        ax.set_title(f"sensor {n}")
        ax.legend(fontsize=7)
    ax = axes[1][0]
    for k, gauge in enumerate(("H1", "H4")):
        exp = np.loadtxt(DATA / f"Fig16_WaterLevels_{LEVEL_FILES[gauge]}.dat.gz")
        ax.plot(exp[:, 0], exp[:, 1], "k" if k == 0 else "k--", lw=0.6, label=f"{gauge} exp.")
        for m, pl in lob:
            tl, lvl = pl[f"level_{gauge}"]
            ax.plot(tl, lvl, lw=0.9, label=f"{gauge} H/dx = {m['nH']}")
    ax.set(xlim=(0, 7), xlabel="t sqrt(g/H)", ylabel="h / H", title="water levels")
    ax.legend(fontsize=7)
    ax = axes[1][1]
    ax.plot(*MARTIN_MOYCE.T, "ko", label="Martin & Moyce 1952")
    for m, pl in mm:
        ax.plot(pl["T"], pl["Z"], lw=0.9, label=f"SPH H/dx = {m['nH']}")
    ax.set(xlim=(0, 3.5), xlabel="t sqrt(g/a)", ylabel="x / a", title="surge front, square column")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nH", type=int, nargs="+", default=[40, 60])
    ap.add_argument("--fast", action="store_true", help="H/dx = 10 and 14 only (for CI)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    args = ap.parse_args()
    try:
        EXTRA.update(parse_sets(args.set))
    except CaseError as err:
        ap.error(str(err))
    if args.fast:
        args.nH = [10, 14]
    lob = [lobovsky(n) for n in args.nH]
    mm = [martin_moyce(n) for n in args.nH]
    rows = [m for m, _ in lob] + [m for m, _ in mm]
    print(
        f"\n{'run':>13} {'H/dx':>4} {'N':>6} {'steps':>6} {'wall s':>7}  "
        f"{'rise1':>5} {'p1[3,5]':>7} {'p4[3,5]':>7} {'H1':>5} {'H2':>5} {'H3':>5} {'H4':>5}"
    )
    for m, _ in lob:
        print(
            f"{'lobovsky':>13} {m['nH']:>4} {m['particles']:>6} {m['steps']:>6} "
            f"{m['run_s']:>7.1f}  {m['sensor1_rise']:>5.2f} {m['sensor1_mean_3_5']:>7.2f} "
            f"{m['sensor4_mean_3_5']:>7.2f} "
            + " ".join(f"{m[f'level_H{k}_rms']:>5.3f}" for k in (1, 2, 3, 4))
        )
    e = lob[0][0]
    print(
        f"{'experiment':>13} {'':>4} {'':>6} {'':>6} {'':>7}  {e['sensor1_rise_exp']:>5.2f} "
        f"{e['sensor1_mean_3_5_exp']:>7.2f} {e['sensor4_mean_3_5_exp']:>7.2f}"
    )
    for m, _ in mm:
        print(
            f"{'martin_moyce':>13} {m['nH']:>4} {m['particles']:>6} {m['steps']:>6} "
            f"{m['run_s']:>7.1f}  front RMS {100 * m['front_rms_rel']:.1f} %, "
            f"max {100 * m['front_max_rel']:.1f} %, dZ/dT(T in [2, 3]) "
            f"{m['front_speed_T2_3']:.2f} (table {m['front_speed_T2_3_exp']:.2f})"
        )
    for m, _ in lob:
        print(
            f"arrival t* at H2/H3/H4, H/dx = {m['nH']}: "
            + " / ".join(f"{m[f'arrival_H{k}']:.2f}" for k in (2, 3, 4))
            + "; experiment "
            + " / ".join(f"{m[f'arrival_H{k}_exp']:.2f}" for k in (2, 3, 4))
        )
    args.out.mkdir(parents=True, exist_ok=True)
    command = "python " + " ".join(
        [str(Path(sys.argv[0]).resolve().relative_to(ROOT))] + sys.argv[1:]
    )
    payload = {"command": command, "machine": machine(), "runs": rows, "summary": summary(lob, mm)}
    (args.out / "dam_break.json").write_text(json.dumps(payload, indent=2) + "\n")
    keys = sorted({k for r in rows for k in r if not isinstance(r[k], (list, dict))})
    with open(args.out / "dam_break.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    plot(lob, mm, args.out / "dam_break.png")
    print(f"saved {args.out}/dam_break.json, .csv, .png")


if __name__ == "__main__":
    main()
