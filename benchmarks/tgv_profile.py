"""Where the time of a Taylor-Green step goes: neighbour rebuilds against the equations.

For one resolution and precision (default: the validated scene cases/taylor_green.yaml,
L/dx = 100, float32):
the median cost of a step inside a compiled frame (as in tgv_throughput.py), the median
cost of one forced neighbour-list rebuild (cell list + candidate search, jitted alone), the
cost of the per-step "has anything moved more than skin/2" check, and how many rebuilds
one frame does (counted by stepping the same frame one jitted step at a time). The rebuild
share is rebuilds x rebuild cost; the rest is the equations (pair geometry, kernels, the
SPH sums, the integrators). Prints a table and saves benchmarks/results/tgv_profile.json.

    python benchmarks/tgv_profile.py [--scene cases/taylor_green.yaml] [--n 100]
        [--precision single] [--frame-time 0.01]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median_time, save

import nauticle_jax as nj
from nauticle_jax import neighbours as nb
from nauticle_jax.frames import FrameRunner

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", type=Path, default=ROOT / "cases" / "taylor_green.yaml")
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--precision", default="single", choices=["single", "double"])
    ap.add_argument("--frame-time", type=float, default=0.01)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--name", default="tgv_profile")
    args = ap.parse_args()

    scene = nj.load(
        args.scene,
        precision=args.precision,
        overrides={"dx": f"L/{args.n}", "print_interval": args.frame_time},
    )
    n = scene.plan.n
    runner = FrameRunner(scene.program)
    state = scene.state
    frame = lambda: jax.block_until_ready(  # noqa: E731
        runner.run_frame(scene.params, state, 0.0, args.frame_time).state
    )
    frame()
    frame_s, _ = median_time(frame, args.repeats)
    steps = runner.run_frame(scene.params, state, 0.0, args.frame_time).steps

    inter = scene.program.interactions
    spec, nl = inter.spec, state.neighbours
    r = scene.fields(state)["r"]
    update = nj.jit(nb.update, static_argnums=0)  # the engine's compiler options, as in a frame
    stale = dataclasses.replace(nl, reference=nl.reference + spec.skin)  # forces a rebuild
    jax.block_until_ready(update(spec, stale, r))
    rebuild_s, _ = median_time(lambda: jax.block_until_ready(update(spec, stale, r)), args.repeats)
    jax.block_until_ready(update(spec, nl, r))
    check_s, _ = median_time(lambda: jax.block_until_ready(update(spec, nl, r)), args.repeats)

    step = nj.jit(scene.step)
    s, rebuilds = state, 0
    for _ in range(steps):
        new = step(scene.params, s)
        rebuilds += int(
            not np.array_equal(
                np.asarray(new.neighbours.reference), np.asarray(s.neighbours.reference)
            )
        )
        s = new

    per_step = frame_s / steps
    rebuild_share = rebuilds * rebuild_s / frame_s
    us = lambda seconds: seconds / n * 1e6  # noqa: E731  (per particle)
    rows = [
        ("step (inside a compiled frame)", per_step, 1.0),
        ("one forced neighbour rebuild", rebuild_s, None),
        (f"rebuilds: {rebuilds} in {steps} steps", rebuilds * rebuild_s / steps, rebuild_share),
        ("displacement check (no rebuild), jitted alone", check_s, None),
        ("equations and the rest", per_step - rebuilds * rebuild_s / steps, 1 - rebuild_share),
    ]
    print(
        f"{args.scene.name}, L/dx = {args.n}, {n} particles, {args.precision}, "
        f"{steps} steps per frame of {args.frame_time:g}"
    )
    print(f"{'':50} {'ms':>9} {'us/particle':>12} {'share':>7}")
    for label, seconds, share in rows:
        sh = f"{100 * share:6.1f}%" if share is not None else ""
        print(f"{label:50} {1e3 * seconds:9.3f} {us(seconds):12.4f} {sh:>7}")
    path = save(
        args.name,
        {
            "scene": args.scene.name,
            "L/dx": args.n,
            "particles": n,
            "precision": args.precision,
            "steps_per_frame": steps,
            "frame_seconds_median": frame_s,
            "step_seconds": per_step,
            "rebuild_seconds": rebuild_s,
            "rebuilds_per_frame": rebuilds,
            "check_seconds": check_s,
            "rebuild_share": rebuild_share,
            "microseconds_per_particle_step": us(per_step),
        },
    )
    print(f"saved {path}")


if __name__ == "__main__":
    main()
