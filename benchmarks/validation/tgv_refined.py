"""Taylor-Green decay with a refined region against uniform coarse and fine runs (figure 3.8).

The dissertation's section 3.3.2 (figures 3.6-3.8): three configurations run to the same end
time,

* uniform coarse: cases/taylor_green_coarse.yaml (L/dx = 50),
* uniform fine: cases/taylor_green.yaml (L/dx = 100),
* coarse with refinement: cases/taylor_green_refined.yaml (L/dx = 50; particles entering the
  square |x|, |y| < 0.2 split into 4 daughters of the fine resolution, refined particles more
  than dx outside it merge 3 -> 2),

and, as a control that is not in figure 3.8, the uniform coarse scene with its time step
halved ("uniform coarse, fine dt": the refined run takes the fine run's time steps, since dt
follows the smallest h, and at L/dx = 50 most of the uniform coarse run's energy error is
the time step's). For each the kinetic energy E/E0 = sum m |v|^2 / sum m |v0|^2 against the exact decay
exp(-16 pi^2 nu t) (Krueger et al. 2010), nu = 0.005, at every frame: the error
|E/E0 - exact| (its largest value over the frames and its value at the end), the live particle
count, the merges and splits so far, the total mass, the wall time, the run's wall and compile
time (``RunResult.compile_seconds``, of the wall time) and the steps. Acceptance: the refined
run's error lies between the uniform runs' (coarse above, fine below), at the end and as the
largest over the frames.

The default end time is t v0/L = 1, not the dissertation's 2: on the 2-core machine these
numbers come from (shared with other jobs, load 7-15) the four runs to t = 1 took 36 min,
the refined one 1235 s of it: twice the coarse run's steps and 3x the fine run's time per
step (190 ms against 63 ms: its neighbour rows are sized for fine particles within the
coarse radius, see docs/validation/tgv_refined.json, "notes"). ``--t-end 2`` runs the
dissertation's time. Measured at t = 1: the refined run's error is between the uniform runs'
at the end (0.0017; coarse 0.0147, fine 0.0005) but below both as the largest over the
frames (0.0031; 0.0180, 0.0056), and the exit status is then 1.

Writes ``<out>/tgv_refined.json`` (numbers, the command, the machine, a ``summary`` for
``nauticle report``), ``.csv`` (one row per frame and run) and ``.png`` (E/E0 against t for the
three and the exact decay, as figure 3.8; the error and the particle count below).

    nice -n 10 python benchmarks/validation/tgv_refined.py --out docs/validation [--t-end 1]
    python benchmarks/validation/tgv_refined.py --fast --out /tmp/x   # L/dx = 20/40, t = 0.05
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks" / "validation"))
from _common import write_result  # noqa: E402

import nauticle_jax as nj  # noqa: E402
from nauticle_jax.case import case_from_text  # noqa: E402
from nauticle_jax.scene import Scene, apply_overrides  # noqa: E402

NAME = "tgv_refined"
CONTROL = "uniform coarse, fine dt"
NU = 0.005
SLOTS_AT_50 = 4500  # the refined scene's particle slots at L/dx = 50 (its constant `slots`)
NOTES = (
    "The refined run's neighbour list has one column count K for every slot, set by the "
    "densest rows: a fine particle's neighbours within the coarse radius (the list's radius is "
    "the largest operator radius, the coarse 2h), ~4x a coarse row; it is allocated at 4x the "
    "coarse start's K so the run does not outgrow it (each growth redoes a frame and compiles "
    "anew). Its step therefore costs about slots x K, more than the uniform fine run's step, "
    "and it takes the fine run's time steps (dt follows the smallest h). The scene refines "
    "every 10 steps (`every`)."
)
CONFIGS = {
    "uniform coarse": ("taylor_green_coarse.yaml", 1),
    "uniform fine": ("taylor_green.yaml", 2),
    "coarse with refinement": ("taylor_green_refined.yaml", 1),
    # a control, not one of figure 3.8's runs: the refined run takes the fine run's steps
    # (dt = 0.2 min(h)/c ...), and at L/dx = 50 most of the coarse run's error is its step
    CONTROL: ("taylor_green_coarse.yaml", 1),
}
FIGURE_RUNS = ("uniform coarse", "uniform fine", "coarse with refinement")
HALVED_DT = ("new_dt: dt=0.2*min(", "new_dt: dt=0.1*min(")


def exact(t):
    return np.exp(-16 * np.pi**2 * NU * np.asarray(t))


def masses(scene, state) -> np.ndarray:
    f = scene.fields(state)
    if "m" in f:
        return np.asarray(f["m"])
    return np.full(len(np.asarray(f["r"])), float(scene.setup.constant_values["mass"]))


def presize(scene, factor: int = 4) -> None:
    """Give the refined scene's neighbour list ``factor`` times the columns and cell room of
    its coarse start (4: the fine particles' density), so the run does not outgrow it as the
    region fills with daughters (each growth would redo a frame and compile anew)."""
    inter = scene.program.interactions
    k, g, cell = inter.sizes(scene.state)
    sizes = (factor * k, g, None if cell is None else factor * cell)
    scene.state = inter.attach(scene.state, scene.fields(scene.state), sizes=sizes)


def run(label: str, n_coarse: int, t_end: float, every: float, refine_every: int) -> dict:
    """One configuration to ``t_end``: a row per frame and the run's totals."""
    file, factor = CONFIGS[label]
    n = n_coarse * factor
    overrides: dict = {"dx": f"L/{n}", "simulated_time": t_end, "print_interval": every}
    if "refined" in file:
        overrides["slots"] = math.ceil(SLOTS_AT_50 * (n / 50) ** 2)
        overrides["every"] = refine_every
    path = ROOT / "cases" / file
    if label == CONTROL:  # the coarse scene with its time-step rule halved
        text = path.read_text()
        assert HALVED_DT[0] in text
        case = case_from_text(text.replace(*HALVED_DT), file=path)
        scene = Scene(apply_overrides(case, overrides))
    else:
        scene = nj.load(path, overrides=overrides)
    if "refined" in file:
        presize(scene)
    s0 = scene.state
    alive0 = np.ones(scene.program.n, bool) if s0.alive is None else np.asarray(s0.alive)
    m0 = masses(scene, s0)[alive0]
    v0 = np.asarray(scene.fields(s0)["v"])[alive0]
    e0 = 0.5 * np.sum(m0 * np.sum(v0**2, axis=1))
    n0 = int(alive0.sum())
    mass0 = float(np.sum(m0))
    rows = []
    started = time.perf_counter()

    def on_frame(info):
        st = info.state
        alive = np.ones(scene.program.n, bool) if st.alive is None else np.asarray(st.alive)
        f = scene.fields(st)
        m = masses(scene, st)[alive]
        v = np.asarray(f["v"])[alive]
        energy = 0.5 * np.sum(m * np.sum(v**2, axis=1)) / e0
        counters = {k: int(c) for k, c in st.counters.items()}
        merged = counters.get("merged", 0)
        # ids: 4 per split (4 daughters, no parent kept), 2 per merge
        splits = (counters.get("next_id", n0) - n0 - 2 * merged) // 4
        row = {
            "t": float(info.time),
            "E/E0": float(energy),
            "E/E0 exact": float(exact(info.time)),
            "error": float(abs(energy - exact(info.time))),
            "alive": int(alive.sum()),
            "merges": merged,
            "merge_skipped": counters.get("merge_skipped", 0),
            "splits": splits,
            "mass_error": float(abs(np.sum(m) - mass0) / mass0),
            "steps": int(info.total_steps),
            "wall_s": time.perf_counter() - started,
        }
        rows.append(row)
        print(
            f"  {label:24s} t={row['t']:.3f} E/E0={row['E/E0']:.5f} (exact "
            f"{row['E/E0 exact']:.5f}) err={row['error']:.5f} alive={row['alive']} "
            f"splits={splits} merges={merged} steps={row['steps']} wall={row['wall_s']:.0f}s",
            flush=True,
        )

    result = scene.run(progress=on_frame)
    errors = [r["error"] for r in rows]
    counts = [r["alive"] for r in rows]
    return {
        "label": label,
        "scene": f"cases/{file}",
        "L/dx": n,
        "particles_initial": n0,
        "slots": scene.program.n,
        "alive_min": min([n0] + counts),
        "alive_max": max([n0] + counts),
        "alive_end": counts[-1],
        "splits": rows[-1]["splits"],
        "merges": rows[-1]["merges"],
        "merge_skipped": rows[-1]["merge_skipped"],
        "mass_error_max": max(r["mass_error"] for r in rows),
        "error_max": max(errors),
        "error_end": errors[-1],
        "t_end": rows[-1]["t"],
        "steps": result.steps,
        "wall_s": result.seconds,
        "compile_s": result.compile_seconds,
        "trace_count": scene.program.trace_count,
        "ms_per_step_after_compile": 1e3 * (result.seconds - result.compile_seconds) / result.steps,
        "neighbour_columns": scene.program.interactions.sizes(result.state)[0],
        "frames": rows,
    }


def acceptance(runs: dict) -> dict:
    """Is the refined run's error between the uniform coarse and fine runs' errors?"""
    c, f, r = (runs[k] for k in FIGURE_RUNS)
    return {key: bool(f[key] < r[key] < c[key]) for key in ("error_end", "error_max")}


def summary(runs: dict, checks: dict) -> dict:
    """The ``nauticle report`` summary: |E/E0 - exact| at the last frame, per configuration."""
    rows = []
    for label, r in runs.items():
        row_checks = {
            f"max |E/E0 - exact| to t = {r['t_end']:g}": f"{r['error_max']:.4f}",
            "particles (min / max / end)": f"{r['alive_min']} / {r['alive_max']} / "
            f"{r['alive_end']}",
        }
        if "refinement" in label:
            row_checks["splits / merges (skipped)"] = (
                f"{r['splits']} / {r['merges']} ({r['merge_skipped']})"
            )
            row_checks["mass conserved (max rel. error)"] = f"{r['mass_error_max']:.1e}"
            row_checks["error between the uniform runs (end, max)"] = (
                f"{'yes' if checks['error_end'] else 'NO'}, "
                f"{'yes' if checks['error_max'] else 'NO'}"
            )
        rows.append(
            {
                "series": "float64",
                "label": f"{label} (L/dx = {r['L/dx']})",
                "particles": r["alive_end"],
                "steps": r["steps"],
                "wall_s": r["wall_s"],
                "compile_s": r["compile_s"],
                "error": r["error_end"],
                "checks": row_checks,
            }
        )
    return {
        "title": "Taylor-Green vortex with a refined region (dissertation section 3.3.2, "
        "figures 3.6-3.8)",
        "reference": "exact decay E/E0 = exp(-16 pi^2 nu t), nu = 0.005 (Krueger et al. 2010)",
        "metric": "|E/E0 - exact| at the last frame",
        "rows": rows,
        "figure": f"{NAME}.png",
    }


def write_csv(runs: dict, path: Path) -> None:
    keys = ["t", "E/E0", "E/E0 exact", "error", "alive", "splits", "merges", "steps", "wall_s"]
    with path.open("w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(["configuration", "L/dx"] + keys)
        for label, r in runs.items():
            for row in r["frames"]:
                out.writerow(
                    [label, r["L/dx"]]
                    + [f"{row[k]:.6g}" if isinstance(row[k], float) else row[k] for k in keys]
                )


def plot(runs: dict, path: Path) -> None:
    """E/E0 against t (figure 3.8), |E/E0 - exact| and the live particle count."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {
        "uniform coarse": "C0",
        "uniform fine": "goldenrod",
        "coarse with refinement": "C3",
        CONTROL: "C7",
    }
    fig, axes = plt.subplots(3, 1, figsize=(5.2, 8.4), sharex=True)
    t_end = max(r["t_end"] for r in runs.values())
    t = np.linspace(0, t_end, 200)
    axes[0].plot(t, exact(t), "k-", label="Krueger et al. (2010)")
    for label, r in runs.items():
        ts = [0.0] + [row["t"] for row in r["frames"]]
        colour = colours[label]
        style = ":" if label == CONTROL else "--"
        energies = [1.0] + [row["E/E0"] for row in r["frames"]]
        axes[0].plot(ts, energies, style, c=colour, label=label)
        axes[1].semilogy(ts[1:], [row["error"] for row in r["frames"]], style, c=colour)
        counts = [r["particles_initial"]] + [row["alive"] for row in r["frames"]]
        axes[2].plot(ts, counts, style, c=colour)
    axes[0].set_ylabel("E/E0")
    axes[0].legend(fontsize=8)
    axes[1].set_ylabel("|E/E0 - exact|")
    axes[2].set_ylabel("live particles")
    axes[2].set_xlabel("t v0/L")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument("--n", type=int, default=50, help="coarse L/dx (the fine run has twice)")
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--every", type=float, default=0.05, help="frame interval")
    ap.add_argument("--refine-every", type=int, default=10, help="the scene's `every` (steps)")
    ap.add_argument("--fast", action="store_true", help="L/dx = 20 and 40 to t = 0.05 (CI)")
    args = ap.parse_args()
    if args.fast:
        args.n, args.t_end, args.every = 20, 0.05, 0.025
    load0 = os.getloadavg()[0]
    runs = {}
    for label in CONFIGS:
        runs[label] = run(label, args.n, args.t_end, args.every, args.refine_every)
    checks = acceptance(runs)
    print(f"\n{'configuration':24s} {'L/dx':>5s} {'alive':>13s} {'err end':>9s} {'err max':>9s} "
          f"{'steps':>6s} {'wall s':>7s} {'compile':>7s}")  # fmt: skip
    for label, r in runs.items():
        print(
            f"{label:24s} {r['L/dx']:5d} {r['alive_min']:>6d}-{r['alive_max']:<6d} "
            f"{r['error_end']:9.5f} {r['error_max']:9.5f} {r['steps']:6d} {r['wall_s']:7.1f} "
            f"{r['compile_s']:7.1f}"
        )
    print(f"refined error between coarse and fine: at the end {checks['error_end']}, "
          f"largest over the frames {checks['error_max']}")  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    write_csv(runs, args.out / f"{NAME}.csv")
    plot(runs, args.out / f"{NAME}.png")
    payload = {
        "t_end": args.t_end,
        "fast": args.fast,
        "refine_every_steps": args.refine_every,
        "load_average_at_start": load0,
        "load_average_at_end": os.getloadavg()[0],
        "acceptance": checks,
        "notes": NOTES,
        "runs": runs,
        "summary": summary(runs, checks),
    }
    print(f"saved {write_result(args.out, NAME, payload)}")
    sys.exit(0 if all(checks.values()) or args.fast else 1)


if __name__ == "__main__":
    main()
