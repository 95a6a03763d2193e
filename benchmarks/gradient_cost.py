"""Cost of gradients through Taylor-Green rollouts: time and memory, with and without checkpoints.

The Taylor-Green scene (cases/taylor_green_coarse.yaml) in its fixed-dt form (dt = 5e-4),
L/dx = 50 (2500 particles) by default, float64. For rollouts of 100, 500 and 2000 steps and
checkpoint None, 'step' and 'record' (E/E0 recorded every 10 steps in every mode, so
'record' checkpoints blocks of 10 steps): the wall time of one forward rollout and of one
gradient (``nj.jit(jax.grad(loss))``, loss = the final E/E0), each the median of a few
calls after a warm-up call (one call when a call takes longer than ``--budget`` seconds),
their ratio, and XLA's compiled memory of the gradient (``Rollout.memory``: temporaries,
arguments, outputs). A gradient whose temporaries would exceed ``--max-gb`` (default: 60 %
of the memory available at start) is not run; its row says so, with the size it would
need. Prints a table and saves benchmarks/results/gradient_cost.json.

    python benchmarks/gradient_cost.py [--n 50] [--steps 100 500 2000]
        [--checkpoint none step record] [--repeats 3] [--max-gb 12]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import jax

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import save

import nauticle_jax as nj

ROOT = Path(__file__).resolve().parents[1]
ENERGY = "fsum(mass*transpose(v)*v)/2/E0"
GB = 1e9


def available_bytes() -> float | None:
    """MemAvailable from /proc/meminfo (None where there is none)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return float(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def timed(fn, repeats: int, budget: float) -> dict:
    """Warm-up call (compilation included), then the median of ``repeats`` calls (1 call if
    the warm-up took longer than ``budget`` seconds)."""
    t = time.perf_counter()
    out = jax.block_until_ready(fn())
    first = time.perf_counter() - t
    runs = repeats if first < budget else 1
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        out = jax.block_until_ready(fn())
        times.append(time.perf_counter() - t)
    median = statistics.median(times)
    return {
        "first_seconds": first,
        "median_seconds": median,
        "seconds": times,
        "compile_seconds": max(first - median, 0.0),
        "value": out,
    }


def measure(
    scene,
    steps: int,
    checkpoint: str | None,
    every: int,
    repeats: int,
    budget: float,
    max_bytes: float,
) -> dict:
    roll = nj.Rollout(
        scene, steps=steps, observables={"E": ENERGY}, every=every, dt=5e-4, checkpoint=checkpoint
    )
    params = scene.params

    def loss(p):
        return roll(p)["E"][-1]

    row = {
        "steps": steps,
        "checkpoint": checkpoint or "none",
        "every": every,
        "particles": scene.plan.n,
    }
    t = time.perf_counter()
    row.update(roll.memory(loss))
    row["memory_compile_seconds"] = time.perf_counter() - t
    fwd = timed(lambda: roll(params)["E"], repeats, budget)
    row.update(
        forward_seconds=fwd["median_seconds"],
        forward_runs=fwd["seconds"],
        forward_compile_seconds=fwd["compile_seconds"],
        final_energy=float(fwd["value"][-1]),
    )
    if row["temp_bytes"] > max_bytes:
        row["status"] = (
            f"skipped: would need {row['temp_bytes'] / GB:.2f} GB of temporaries "
            f"(limit {max_bytes / GB:.2f} GB)"
        )
        return row
    grad = nj.jit(jax.grad(loss))
    g = timed(lambda: grad(params), repeats, budget)
    row.update(
        status="ok",
        gradient_seconds=g["median_seconds"],
        gradient_runs=g["seconds"],
        gradient_compile_seconds=g["compile_seconds"],
        ratio=g["median_seconds"] / fwd["median_seconds"],
        dE_dnu=float(g["value"]["nu"]),
    )
    return row


def table(rows: list[dict]) -> str:
    head = (
        "steps",
        "checkpoint",
        "forward s",
        "gradient s",
        "ratio",
        "temp MB",
        "temp/step MB",
        "arg B",
        "out B",
        "dE/dnu",
        "status",
    )
    lines = []
    for r in rows:
        ok = r["status"] == "ok"
        lines.append(
            (
                str(r["steps"]),
                r["checkpoint"],
                f"{r['forward_seconds']:.3f}",
                f"{r['gradient_seconds']:.3f}" if ok else "-",
                f"{r['ratio']:.1f}" if ok else "-",
                f"{r['temp_bytes'] / 1e6:.1f}",
                f"{r['temp_bytes'] / 1e6 / r['steps']:.3f}",
                str(r["argument_bytes"]),
                str(r["output_bytes"]),
                f"{r['dE_dnu']:.8g}" if ok else "-",
                r["status"],
            )
        )
    widths = [max(len(x[i]) for x in [head] + lines) for i in range(len(head))]
    out = ["  ".join(h.ljust(w) for h, w in zip(head, widths)), "  ".join("-" * w for w in widths)]
    out += ["  ".join(c.ljust(w) for c, w in zip(x, widths)) for x in lines]
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", type=Path, default=ROOT / "cases" / "taylor_green_coarse.yaml")
    ap.add_argument("--n", type=int, default=50, help="L/dx (50: 2500 particles)")
    ap.add_argument("--steps", type=int, nargs="+", default=[100, 500, 2000])
    ap.add_argument(
        "--checkpoint",
        nargs="+",
        default=["none", "step", "record"],
        choices=["none", "step", "record"],
    )
    ap.add_argument(
        "--every", type=int, default=10, help="steps per record (and per 'record' checkpoint block)"
    )
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--budget",
        type=float,
        default=20.0,
        help="seconds per call above which only one timed call is made",
    )
    ap.add_argument(
        "--max-gb",
        type=float,
        help="largest gradient temporaries to run (default: 60%% of MemAvailable)",
    )
    ap.add_argument("--name", default="gradient_cost")
    args = ap.parse_args()
    avail = available_bytes()
    max_bytes = args.max_gb * GB if args.max_gb else (0.6 * avail if avail else 16 * GB)
    scene = nj.load(args.scene, overrides={"dx": f"L/{args.n}"})
    print(
        f"{args.scene.name}, L/dx = {args.n}: {scene.plan.n} particles, dt = 5e-4, float64; "
        f"gradients with more than {max_bytes / GB:.1f} GB of temporaries are skipped",
        flush=True,
    )
    rows = []
    for steps in args.steps:
        for ck in args.checkpoint:
            started = time.perf_counter()
            row = measure(
                scene,
                steps,
                None if ck == "none" else ck,
                args.every,
                args.repeats,
                args.budget,
                max_bytes,
            )
            row["total_seconds"] = time.perf_counter() - started
            rows.append(row)
            grad = (
                f"gradient {row['gradient_seconds']:.3f} s (x{row['ratio']:.1f})"
                if row["status"] == "ok"
                else row["status"]
            )
            print(
                f"{steps:5d} steps, checkpoint {ck:6s}: forward {row['forward_seconds']:.3f} s, "
                f"{grad}, temp {row['temp_bytes'] / 1e6:.1f} MB "
                f"[{row['total_seconds']:.0f} s]",
                flush=True,
            )
    print()
    print(table(rows))
    path = save(
        args.name,
        {
            "scene": args.scene.name,
            "L/dx": args.n,
            "particles": scene.plan.n,
            "dt": 5e-4,
            "precision": "double",
            "loss": f"final {ENERGY}",
            "max_bytes": max_bytes,
            "results": rows,
        },
    )
    print(f"saved {path}")


if __name__ == "__main__":
    main()
