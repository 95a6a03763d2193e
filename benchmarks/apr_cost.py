"""What adaptive refinement costs: Taylor-Green steps with splitter and merger blocks, and merges
per second.

1. The validated Taylor-Green scene (cases/taylor_green.yaml, L/dx = 50 by default) as it is;
   with a splitter and a merger whose conditions select nobody (the particle count stays
   the same), once with ``particle_system.capacity`` equal to the particle count and once
   with the default slots (twice the particles: room to split every particle once); and
   with both blocks active (in an active step about 0.2 % of the particles split into 6 and
   1 % start a triplet merge, on the fields ``hh``/``mm`` that the SPH equations do not read:
   a cost measurement, not a physical scene), once in every step (the original's schedule)
   and once in every 10th step (the schedule of cases/taylor_green_refined.yaml and
   cases/dam_break_refined.yaml). Median frame time, the variants timed in turn repeat
   after repeat, the ratio to the plain scene, and the splits and merges per second of the
   active runs. A step whose blocks change the particles patches the neighbour list
   (neighbours.update_placed: the changed particles are taken out and put back, 7-10 ms
   against a 100 ms rebuild on the refined scene of 2.) instead of rebuilding it, and the
   merger searches only its candidates' rows. A stress test, not the figure for
   users: the SPH sums take the constant mass, so every daughter counts as a whole
   particle, the flow is disturbed, and the skin test rebuilds the list about three times
   as often as in the plain scene (13 rebuilds in a 33-step frame against 3). The particles
   also crowd: every variant runs with a neighbour list fitted to its frame, as a run
   refits after an overflow (K = 72-76 columns active every step, 68 every 10th, 45
   plain), so the ratios include the wider rows. History of the active ratios (every step,
   every 10th): 15.2 and 6.1 with two rebuilds per active step, 11.1 and 4.5 with one,
   9.1 and 3.8 with the patch (docs/benchmarks/apr_cost.json).
2. The scene users run, cases/taylor_green_refined.yaml (split 1 -> 4 inside a square,
   triplet merging outside, the blocks gated by ``every``, a parameter): from one state
   after ``--refined-warm`` of simulated time, the cost per step with the blocks idle
   (``every`` = 1e9: the same particles, conditions evaluated, nobody acts), at the scene's
   own ``every`` = 10 and at ``every`` = 1, one compiled frame for all three, timed in
   turn: the ratio is what refinement adds at the same particle count (the issue's
   target: at most 1.5; 1.03 and 1.15, before the patch 1.23 and 2.09).
3. The merge step of cases/frozen_taylor_green_merging.yaml (every particle a candidate,
   partners searched within 0.5, ~1,600 neighbours per particle): merges per second.

    python benchmarks/apr_cost.py [--n 50] [--repeats 5] [--out FILE]

Prints a table and saves benchmarks/results/apr_cost.json (or ``--out``).
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median_time, save

from nauticle_jax.case import case_from_text
from nauticle_jax.frames import FrameRunner
from nauticle_jax.scene import Scene

ROOT = Path(__file__).resolve().parents[1]
TGV = ROOT / "cases" / "taylor_green.yaml"
FROZEN = ROOT / "cases" / "frozen_taylor_green_merging.yaml"
REFINED_TGV = ROOT / "cases" / "taylor_green_refined.yaml"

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
EVERY_10 = {key: f"and({value}, eq(mod(nstep, 10), 0))" for key, value in ACTIVE.items()}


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
    if refinement is not None and any("nstep" in v for v in refinement.values()):
        text = text.replace("        - T: 0\n", "        - T: 0\n        - nstep: 0\n")
        text = text.replace(
            "      - clock: T=T+dt\n", "      - clock: T=T+dt\n      - count: nstep=nstep+1\n"
        )
        assert "nstep=nstep+1" in text
    if capacity is not None:
        text = text.replace(
            "          gip_dist: dx|dx\n",
            f"          gip_dist: dx|dx\n        capacity: {capacity}\n",
        )
    return text


def fitted(program, params, state, t0: float, t1: float):
    """``state`` with a neighbour list big enough for the frame t0 -> t1 (as the runner
    does after an overflow: an overflowed frame's lists miss pairs, so its time means
    nothing), and the frame's result."""
    for _ in range(4):
        out = FrameRunner(program).run_frame(params, state, t0, t1)
        if not out.overflow:
            return state, out
        fields = program.all_fields(params, state)
        state = program.interactions.reallocate(state, fields, out.state)
    raise SystemExit("the neighbour list keeps overflowing")


def prepared_frame(scene: Scene, frame: float):
    """``(one, first)``: a function that runs one frame of ``frame`` from the scene's state
    (with a list fitted to it) and blocks, and its compiled first result."""
    runner = FrameRunner(scene.program)
    state = scene.state
    if scene.program.interactions is not None:
        state, _ = fitted(scene.program, scene.params, state, 0.0, frame)

    def one():
        out = runner.run_frame(scene.params, state, 0.0, frame)
        jax.block_until_ready(out.state)
        return out

    first = one()  # compiles
    assert not first.overflow
    return one, first, state


def frame_row(scene: Scene, first, state, times: list[float]) -> dict:
    """The figures of one variant from its frame times."""
    med = statistics.median(times)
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
        "neighbour_columns": None if state.neighbours is None else state.neighbours.capacity,
        "steps_per_frame": steps,
        "frame_seconds_median": med,
        "frame_seconds": times,
        "microseconds_per_particle_step": med / (scene.plan.n * steps) * 1e6,
    }


def interleaved(frames: dict, repeats: int) -> dict[str, list[float]]:
    """Frame times of every variant in turn, repeat after repeat: a slow spell of the
    machine slows all of them, not one."""
    times: dict[str, list[float]] = {label: [] for label in frames}
    for _ in range(repeats):
        for label, one in frames.items():
            times[label].append(median_time(one, 1)[0])
    return times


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


def refined_cost(path: Path, warm: float, frame: float, repeats: int) -> dict:
    """A refined scene (a splitter and a merger gated by ``eq(mod(nstep, every), 0)``, with
    ``every`` a constant, so a parameter) stepped from one state after ``warm`` of simulated
    time: frames of length ``frame`` with ``every`` = a billion (the blocks evaluate their
    conditions but never act: the same particles at the same cost otherwise), the scene's
    own ``every`` and 1 (the original's schedule), one compiled frame for all three."""
    scene = Scene(case_from_text(path.read_text(), file=path))
    program = scene.program
    every_step = {**scene.params, "every": jnp.ones_like(scene.params["every"])}

    _, warmed = fitted(program, scene.params, scene.state, 0.0, warm)
    # room for the busiest variant (every step), so that one compiled frame serves all three
    state, _ = fitted(program, every_step, warmed.state, warm, warm + frame)
    runner = FrameRunner(program)
    own = float(scene.params["every"])
    alive = int(jnp.sum(state.alive)) if state.alive is not None else scene.plan.n
    rows = {}
    variants = {"idle": 1e9, f"every {own:g} steps": own, "every step": 1.0}
    frames, firsts = {}, {}
    for label, every in variants.items():
        params = {**scene.params, "every": jnp.asarray(every, scene.params["every"].dtype)}

        def one(params=params):
            out = runner.run_frame(params, state, warm, warm + frame)
            jax.block_until_ready(out.state)
            return out

        frames[label] = one
        firsts[label] = one()  # compiles once, for the first variant
    times_of = interleaved(frames, repeats)
    for label, every in variants.items():
        first, times = firsts[label], times_of[label]
        med = statistics.median(times)
        counters = {k: int(v) for k, v in first.state.counters.items()}
        before = {k: int(v) for k, v in state.counters.items()}
        merges = counters.get("merged", 0) - before.get("merged", 0)
        rows[label] = {
            "every": every,
            "steps_per_frame": first.steps,
            "merges": merges,
            "particles_after": int(jnp.sum(first.state.alive)),
            "overflow": bool(first.overflow),
            "frame_seconds_median": med,
            "frame_seconds": times,
            "milliseconds_per_step": med / first.steps * 1e3,
        }
    base = rows["idle"]["milliseconds_per_step"]
    for row in rows.values():
        row["ratio_to_idle"] = row["milliseconds_per_step"] / base
    return {
        "scene": str(path.relative_to(ROOT)),
        "warm_time": warm,
        "frame_time": frame,
        "particles": alive,
        "slots": scene.program.n,
        "variants": rows,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--frame-time", type=float, default=0.01)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--refined-warm", type=float, default=0.1, help="simulated time first")
    ap.add_argument("--refined-frame", type=float, default=0.01)
    ap.add_argument("--out", type=Path, default=None, help="result file (default: results/)")
    args = ap.parse_args()
    particles = args.n * args.n
    variants = {
        "plain": tgv_text(args.n, None, None),
        "idle blocks, slots = particles": tgv_text(args.n, IDLE, particles),
        "idle blocks, default slots": tgv_text(args.n, IDLE, None),
        "active blocks, every step": tgv_text(args.n, ACTIVE, None),
        "active blocks, every 10th step": tgv_text(args.n, EVERY_10, None),
    }
    prepared = {}
    for name, text in variants.items():
        scene = Scene(case_from_text(text, file=TGV))
        prepared[name] = (scene, *prepared_frame(scene, args.frame_time))
    times = interleaved({name: p[1] for name, p in prepared.items()}, args.repeats)
    rows = {
        name: frame_row(scene, first, state, times[name])
        for name, (scene, _, first, state) in prepared.items()
    }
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
    refined = refined_cost(REFINED_TGV, args.refined_warm, args.refined_frame, args.repeats)
    print(
        f"{refined['scene']}: {refined['particles']} particles after t = {args.refined_warm:g}, "
        f"frames of {args.refined_frame:g}"
    )
    print(f"{'variant':32s} {'ms/step':>8s} {'ratio':>6s} {'merges':>7s} {'particles':>9s}")
    for name, row in refined["variants"].items():
        print(
            f"{name:32s} {row['milliseconds_per_step']:8.1f} {row['ratio_to_idle']:6.2f} "
            f"{row['merges']:7d} {row['particles_after']:9d}"
        )
    merges = merge_rate(args.repeats)
    print(
        f"merge step of the frozen vortex: {merges['merges_in_step']} merges of "
        f"{merges['particles']} particles in {merges['step_seconds_median'] * 1e3:.1f} ms "
        f"({merges['merges_per_second']:,.0f} merges/s)"
    )
    payload = {"n": args.n, "tgv": rows, "refined": refined, "merge": merges}
    path = save("apr_cost", payload, args.out)
    print(f"saved {path}")


if __name__ == "__main__":
    main()
