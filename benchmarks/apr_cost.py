"""What adaptive refinement costs: Taylor-Green steps with splitter and merger blocks, and merges
per second.

1. The validated Taylor-Green scene (cases/taylor_green.yaml, L/dx = 50 by default) as it is;
   with a splitter and a merger whose conditions select nobody (the particle count stays
   the same), once with ``particle_system.capacity`` equal to the particle count and once
   with the default slots (twice the particles: room to split every particle once); and
   with both blocks active (every step about 0.2 % of the particles split into 6 and 1 %
   start a triplet merge, on the fields ``hh``/``mm`` that the SPH equations do not read: a
   cost measurement, not a physical scene). Median frame time side by side in one process,
   the ratio to the plain scene, and the splits and merges per second of the active run.
2. The merge step of cases/frozen_taylor_green_merging.yaml (every particle a candidate,
   partners searched within 0.5, ~1,600 neighbours per particle): merges per second.

    python benchmarks/apr_cost.py [--n 50] [--repeats 5]

Prints a table and saves benchmarks/results/apr_cost.json.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median_time, save

from nauticle_jax.case import case_from_text
from nauticle_jax.frames import FrameRunner
from nauticle_jax.scene import Scene

ROOT = Path(__file__).resolve().parents[1]
TGV = ROOT / "cases" / "taylor_green.yaml"
FROZEN = ROOT / "cases" / "frozen_taylor_green_merging.yaml"

BLOCKS = """  splitter:
    condition: {split}
    radius_field: hh
    mass_field: mm
  merger:
    condition: {merge}
    radius_field: hh
    mass_field: mm
"""
IDLE = {"split": "0", "merge": "0"}
ACTIVE = {"split": "lt(rand(0,1), 0.002)", "merge": "lt(rand(0,1), 0.01)"}


def tgv_text(n: int, refinement: dict | None, capacity: int | None) -> str:
    """The Taylor-Green scene at L/dx = n, optionally with refinement blocks."""
    text = TGV.read_text().replace("        - dx: L/100\n", f"        - dx: L/{n}\n")
    assert f"L/{n}" in text
    if refinement is not None:
        text = text.replace(
            "      fields:\n", "      fields:\n        - hh: h\n        - mm: mass\n"
        )
        text = text.replace(
            "  parameter_space:\n", BLOCKS.format(**refinement) + "  parameter_space:\n"
        )
    if capacity is not None:
        text = text.replace(
            "          gip_dist: dx|dx\n",
            f"          gip_dist: dx|dx\n        capacity: {capacity}\n",
        )
    return text


def frame_time(scene: Scene, frame: float, repeats: int) -> dict:
    runner = FrameRunner(scene.program)
    state = scene.state

    def one():
        out = runner.run_frame(scene.params, state, 0.0, frame)
        jax.block_until_ready(out.state)
        return out

    first = one()  # compiles
    med, times = median_time(one, repeats)
    steps = first.steps
    counters = {k: int(v) for k, v in first.state.counters.items()}
    split_ids = 0  # ids handed out to daughters (each merge hands out two)
    if "next_id" in counters:
        split_ids = counters["next_id"] - scene.plan.n - 2 * counters.get("merged", 0)
    return {
        "merges_per_second": counters.get("merged", 0) / med,
        "daughters_per_second": split_ids / med,
        "particles": scene.plan.n,
        "slots": scene.program.n,
        "steps_per_frame": steps,
        "frame_seconds_median": med,
        "frame_seconds": times,
        "microseconds_per_particle_step": med / (scene.plan.n * steps) * 1e6,
    }


def merge_rate(repeats: int) -> dict:
    scene = Scene(case_from_text(FROZEN.read_text(), file=FROZEN))
    program, state = scene.program, scene.state
    step = jax.jit(lambda p, s: program.step(p, s))
    jax.block_until_ready(step(scene.params, state))
    out = step(scene.params, state)
    merges = int(out.counters["merged"])
    med, times = median_time(lambda: jax.block_until_ready(step(scene.params, state)), repeats)
    return {
        "particles": scene.plan.n,
        "merges_in_step": merges,
        "step_seconds_median": med,
        "step_seconds": times,
        "merges_per_second": merges / med,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--frame-time", type=float, default=0.01)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    particles = args.n * args.n
    variants = {
        "plain": tgv_text(args.n, None, None),
        "idle blocks, slots = particles": tgv_text(args.n, IDLE, particles),
        "idle blocks, default slots": tgv_text(args.n, IDLE, None),
        "active blocks, default slots": tgv_text(args.n, ACTIVE, None),
    }
    rows = {}
    for name, text in variants.items():
        scene = Scene(case_from_text(text, file=TGV))
        rows[name] = frame_time(scene, args.frame_time, args.repeats)
    base = rows["plain"]["frame_seconds_median"]
    print(
        f"Taylor-Green L/dx = {args.n} ({particles} particles), float64, median of {args.repeats}"
    )
    print(
        f"{'variant':32s} {'slots':>6s} {'us/particle-step':>17s} {'ratio':>6s} "
        f"{'merges/s':>9s} {'daughters/s':>12s}"
    )
    for name, row in rows.items():
        row["ratio_to_plain"] = row["frame_seconds_median"] / base
        print(
            f"{name:32s} {row['slots']:6d} {row['microseconds_per_particle_step']:17.3f} "
            f"{row['ratio_to_plain']:6.2f} {row['merges_per_second']:9.0f} "
            f"{row['daughters_per_second']:12.0f}"
        )
    merges = merge_rate(args.repeats)
    print(
        f"merge step of the frozen vortex: {merges['merges_in_step']} merges of "
        f"{merges['particles']} particles in {merges['step_seconds_median'] * 1e3:.1f} ms "
        f"({merges['merges_per_second']:,.0f} merges/s)"
    )
    path = save("apr_cost", {"n": args.n, "tgv": rows, "merge": merges})
    print(f"saved {path}")


if __name__ == "__main__":
    main()
