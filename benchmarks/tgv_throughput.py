"""Throughput of the Taylor-Green scenes (the printed A.2 file by default).

For L/dx = 50, 100, 200 in float32 and float64: compile time, particle-steps per second
(median over repeated frames from the same state, no output written), microseconds per
particle-step, mean neighbours per particle (within the kernel radius) and neighbour-list
capacity. Prints a table and saves benchmarks/results/tgv_throughput.json.

    python benchmarks/tgv_throughput.py [--scene cases/taylor_green_a2.yaml] [--n 50 100 200]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median_time, save

import nauticle_jax as nj
from nauticle_jax import neighbours as nb
from nauticle_jax.frames import FrameRunner

ROOT = Path(__file__).resolve().parents[1]


def measure(scene_file: Path, n: int, precision: str, frame_time: float, repeats: int) -> dict:
    scene = nj.load(
        scene_file, precision=precision, overrides={"dx": f"L/{n}", "print_interval": frame_time}
    )
    runner = FrameRunner(scene.program)
    state = scene.state

    def frame():
        out = runner.run_frame(scene.params, state, 0.0, frame_time)
        jax.block_until_ready(out.state)
        return out

    t = time.perf_counter()
    first = frame()
    first_s = time.perf_counter() - t
    med, times = median_time(frame, repeats)
    steps = first.steps
    inter = scene.program.interactions
    r = np.asarray(scene.fields(state)["r"])
    _, dist, mask = nb.pair_geometry(inter.spec, state.neighbours, r)
    within = np.asarray(mask & (dist < inter.radius) & (dist > 1e-6))
    particles = scene.plan.n
    return {
        "L/dx": n,
        "precision": precision,
        "particles": particles,
        "steps_per_frame": steps,
        "compile_seconds": first_s - med,
        "frame_seconds_median": med,
        "frame_seconds": times,
        "particle_steps_per_second": particles * steps / med,
        "microseconds_per_particle_step": med / (particles * steps) * 1e6,
        "mean_neighbours": float(within.sum(axis=1).mean()),
        "neighbour_capacity": int(state.neighbours.capacity),
        "radius": inter.radius,
        "skin": inter.skin,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", type=Path, default=ROOT / "cases" / "taylor_green_a2.yaml")
    ap.add_argument("--n", type=int, nargs="+", default=[50, 100, 200])
    ap.add_argument("--precision", nargs="+", default=["single", "double"])
    ap.add_argument("--frame-time", type=float, default=0.01)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--name", default="tgv_throughput")
    args = ap.parse_args()
    rows = []
    for n in args.n:
        for p in args.precision:
            rows.append(measure(args.scene, n, p, args.frame_time, args.repeats))
            r = rows[-1]
            print(
                f"L/dx={n:4d} {p:>6}: {r['particles']:7d} particles, {r['steps_per_frame']} "
                f"steps/frame, compile {r['compile_seconds']:.2f} s, "
                f"{r['microseconds_per_particle_step']:.3f} us/particle-step, "
                f"{r['mean_neighbours']:.1f} neighbours (K={r['neighbour_capacity']})",
                flush=True,
            )
    print(f"saved {save(args.name, {'scene': args.scene.name, 'results': rows})}")


if __name__ == "__main__":
    main()
