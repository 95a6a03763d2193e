"""Wall time of the README's default command, ``nauticle run cases/taylor_green.yaml``.

Runs the command line as a new user does (a fresh process, output written to a temporary
directory), first with an empty compilation cache and then again with the cache the first
run filled (``NAUTICLE_JAX_CACHE`` pointed at a temporary directory, so the user's own cache
is neither used nor touched); ``nauticle check`` and ``nauticle plan`` of the same scene
each with an empty cache of its own, then with the filled one (the median of ``--repeats``
fresh processes, each cold one with a new empty cache). Prints the seconds and saves
benchmarks/results/default_run.json (or ``--out``).

    python benchmarks/default_run.py [--scene cases/taylor_green.yaml] [--set NAME=VALUE ...]
        [--repeats 3] [--out docs/benchmarks/default_run.json]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import save

from nauticle_jax.cli import positive_int

ROOT = Path(__file__).resolve().parents[1]


def timed(args: list[str], cache: Path) -> float:
    """Seconds of one ``nauticle ARGS`` in a fresh process with the given cache directory."""
    env = {**os.environ, "NAUTICLE_JAX_CACHE": str(cache)}
    t = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "nauticle_jax.cli", *args],
        check=True,
        capture_output=True,
        env=env,
        cwd=ROOT,
    )
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", type=Path, default=ROOT / "cases" / "taylor_green.yaml")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--name", default="default_run")
    ap.add_argument("--repeats", type=positive_int, default=3, help="processes per check, plan")
    ap.add_argument("--out", type=Path, help="the results file (default benchmarks/results/)")
    args = ap.parse_args()
    sets = [x for item in args.set for x in ("--set", item)]
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        shared = Path(tmp) / "cache"  # filled by the first run, reused by the warm ones
        for label in ("cold cache", "warm cache"):
            out = Path(tmp) / label.replace(" ", "_")
            run = ["run", str(args.scene), "-o", str(out), *sets]
            cold = label == "cold cache"
            rows[label] = {"run_seconds": timed(run, shared)}
            for command in ("check", "plan"):
                times = [
                    timed(
                        [command, str(args.scene), *sets],
                        Path(tmp) / f"empty_{command}_{i}" if cold else shared,
                    )
                    for i in range(args.repeats)
                ]
                rows[label][f"{command}_seconds"] = statistics.median(times)
                rows[label][f"{command}_seconds_each"] = times
            r = rows[label]
            print(
                f"{label}: run {r['run_seconds']:.1f} s, check {r['check_seconds']:.2f} s, "
                f"plan {r['plan_seconds']:.2f} s",
                flush=True,
            )
    payload = {"scene": args.scene.name, "set": args.set, "results": rows}
    print(f"saved {save(args.name, payload, args.out)}")


if __name__ == "__main__":
    main()
