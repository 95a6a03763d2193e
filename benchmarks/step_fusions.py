"""Where a frame's time goes, XLA fusion by fusion (jax.profiler on the CPU).

Loads a scene (default: the validated Taylor-Green scene at L/dx = 100, float32), compiles
one frame, runs it twice to warm up, then once under ``jax.profiler.trace``; sums the
duration of every XLA operation of that frame by name, and takes each one's result shape
from the compiled program's text. Prints the ``--top`` operations (total ms, calls, ms per
call, result shape; an operation called once per step has as many calls as the frame has
steps, one of the neighbour rebuild as many as there were rebuilds) and saves them to
benchmarks/results/step_fusions.json (or ``--out``). This is how the pair sums were found
to recompute ``r_ji`` in every fusion (see nauticle_jax/neighbours.py ``pair_geometry``).

    python benchmarks/step_fusions.py [--scene cases/taylor_green.yaml] [--n 100]
        [--precision single] [--frame-time 0.01] [--top 30]
"""

from __future__ import annotations

import argparse
import collections
import gzip
import json
import re
import sys
import tempfile
from pathlib import Path

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import save

import nauticle_jax as nj
from nauticle_jax.frames import FrameRunner

ROOT = Path(__file__).resolve().parents[1]


def operation_times(trace_dir: Path) -> tuple[collections.Counter, collections.Counter]:
    """Total microseconds and call counts per XLA operation name in a profiler trace."""
    path = next(trace_dir.rglob("*.trace.json.gz"))
    events = json.loads(gzip.decompress(path.read_bytes()))["traceEvents"]
    total: collections.Counter = collections.Counter()
    calls: collections.Counter = collections.Counter()
    for e in events:
        name = e.get("name", "")
        if e.get("ph") != "X" or name.startswith(("$", "np.", "Pjit")) or "Thunk" in name:
            continue  # Python frames and executor spans, not XLA operations
        total[name] += e["dur"]
        calls[name] += 1
    return total, calls


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", type=Path, default=ROOT / "cases" / "taylor_green.yaml")
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--precision", default="single", choices=["single", "double"])
    ap.add_argument("--frame-time", type=float, default=0.01)
    ap.add_argument("--top", type=int, default=30)
    ap.add_argument("--name", default="step_fusions")
    ap.add_argument("--out", type=Path, help="the results file (default benchmarks/results/)")
    args = ap.parse_args()
    scene = nj.load(
        args.scene,
        precision=args.precision,
        overrides={"dx": f"L/{args.n}", "print_interval": args.frame_time},
    )
    runner = FrameRunner(scene.program)

    def frame():
        return runner.run_frame(scene.params, scene.state, 0.0, args.frame_time)

    steps = frame().steps
    frame()
    with tempfile.TemporaryDirectory() as tmp:
        with jax.profiler.trace(tmp, create_perfetto_trace=True):
            jax.block_until_ready(frame().state)
        total, calls = operation_times(Path(tmp))
    if scene.plan.dt_mode == "fixed":
        compiled = None  # the shapes come from the variable-dt frame's program only
    else:
        rows_hint = jnp.zeros(runner.rows)
        lowered = runner._variable.lower(scene.params, scene.state, args.frame_time, rows_hint)
        compiled = lowered.compile().as_text()
    shapes = {}
    if compiled:
        for m in re.finditer(r"^\s+%(\S+) = (\S+) ", compiled, re.M):
            shapes[m.group(1)] = m.group(2)
    all_us = sum(total.values())
    rows = [
        {
            "operation": name,
            "total_ms": us / 1e3,
            "calls": calls[name],
            "ms_per_call": us / 1e3 / calls[name],
            "share": us / all_us,
            "shape": shapes.get(name, ""),
        }
        for name, us in total.most_common(args.top)
    ]
    print(
        f"{args.scene.name}, L/dx = {args.n}, {scene.plan.n} particles, {args.precision}: "
        f"{steps} steps, XLA operations {all_us / 1e3:.1f} ms in all"
    )
    for r in rows:
        print(
            f"{r['total_ms']:8.2f} ms {r['calls']:5d} x {r['ms_per_call']:7.3f} ms "
            f"{100 * r['share']:5.1f}%  {r['operation'][:40]:40} {r['shape'][:50]}"
        )
    payload = {
        "scene": args.scene.name,
        "L/dx": args.n,
        "precision": args.precision,
        "steps": steps,
        "total_ms": all_us / 1e3,
        "operations": rows,
    }
    print(f"saved {save(args.name, payload, args.out)}")


if __name__ == "__main__":
    main()
