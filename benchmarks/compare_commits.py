"""Side-by-side throughput of two commits: is a change slower?

Checks out ``--base`` (default ``HEAD~1``) into a temporary git worktree and runs
``tgv_throughput.py`` on the validated Taylor-Green scene (or ``--scene``) there and in this
tree, alternating the two ``--rounds`` times (base first in even rounds, head first in odd
ones) so that machine noise and order effects fall on both alike. Prints the median
microseconds per particle-step of each and their ratio (this tree / base; below 1 is faster),
and saves benchmarks/results/compare_commits.json (or ``--out``).

    python benchmarks/compare_commits.py --base 45437b1 [--n 100] [--rounds 3]
        [--scene cases/taylor_green_a2.yaml] [--out docs/benchmarks/NAME.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import save, short_rev, worktree

ROOT = Path(__file__).resolve().parents[1]


def throughput(tree: Path, name: str, args) -> list[dict]:
    """One run of tgv_throughput.py with ``tree``'s code; its result rows."""
    script = ROOT / "benchmarks" / "tgv_throughput.py"  # the same measurement for both
    cmd = [
        sys.executable,
        str(script),
        "--scene",
        str(args.scene),
        "--n",
        *map(str, args.n),
        "--precision",
        *args.precision,
        "--repeats",
        str(args.repeats),
        "--name",
        name,
        "--no-floor",
        "--no-one-core",
    ]
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, check=True)
    print(out.stdout.strip(), flush=True)
    return json.loads((ROOT / "benchmarks" / "results" / f"{name}.json").read_text())["results"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="HEAD~1")
    ap.add_argument("--scene", type=Path, default=ROOT / "cases" / "taylor_green.yaml")
    ap.add_argument("--n", type=int, nargs="+", default=[100])
    ap.add_argument("--precision", nargs="+", default=["single", "double"])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, help="the results file (default benchmarks/results/)")
    args = ap.parse_args()
    base_rev, head_rev = short_rev(args.base), short_rev("HEAD")
    samples: dict[tuple, dict[str, list[float]]] = {}
    with worktree(base_rev) as base:
        for k in range(args.rounds):
            order = (("base", base), ("head", ROOT))
            for label, tree in order if k % 2 == 0 else order[::-1]:  # ABBA: no order bias
                rev = base_rev if label == "base" else f"{head_rev} + working tree"
                print(f"round {k + 1}, {label} ({rev})", flush=True)
                for row in throughput(tree, f"compare_{label}", args):
                    key = (row["L/dx"], row["precision"])
                    samples.setdefault(key, {"base": [], "head": []})[label].append(
                        row["microseconds_per_particle_step"]
                    )
    rows = []
    print(
        f"\nTaylor-Green ({args.scene.name}), median of {args.rounds} alternating runs, "
        f"us/particle-step: base {base_rev}, head {head_rev} + working tree"
    )
    for (n, precision), s in sorted(samples.items()):
        b, h = statistics.median(s["base"]), statistics.median(s["head"])
        rows.append(
            {
                "L/dx": n,
                "precision": precision,
                "base_us": b,
                "head_us": h,
                "ratio_head_over_base": h / b,
                "base_samples": s["base"],
                "head_samples": s["head"],
            }
        )
        print(f"  L/dx={n:4d} {precision:>6}: base {b:.3f}  head {h:.3f}  ratio {h / b:.3f}")
    payload = {"scene": args.scene.name, "base": base_rev, "head": head_rev, "rows": rows}
    print(f"saved {save('compare_commits', payload, args.out)}")


if __name__ == "__main__":
    main()
