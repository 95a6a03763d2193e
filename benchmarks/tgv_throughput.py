"""Throughput of the validated Taylor-Green scene, against a hand-written floor and on 1 core.

For each L/dx and precision: the engine's compile time (first frame minus a steady frame),
microseconds per particle-step (median over repeated frames from the same state, no output
written), mean neighbours per particle (within the kernel radius) and the neighbour-list
capacity; in the same process the hand-written JAX step of the same scene
(benchmarks/tgv_floor.py: the same equations, jax-md's own list), its frames timed turn
about with the engine's, and the engine/floor ratio (the median of the back-to-back pairs);
and, in a child process pinned to one core, the engine again (the 2-core speed-up is
1-core time / all-cores time). Prints a table and saves benchmarks/results/NAME.json, or the
file ``--out`` names (the committed figures: docs/benchmarks/tgv_throughput.json).

    python benchmarks/tgv_throughput.py [--scene cases/taylor_green.yaml] [--n 50 100 200]
        [--precision single double] [--no-floor] [--no-one-core]
        [--out docs/benchmarks/tgv_throughput.json]

``--scene cases/taylor_green_a2.yaml`` measures the printed appendix A.2 scene (no floor:
the floor is the validated scene's).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PIN = "NAUTICLE_BENCH_PIN_CPU"  # set by one_core(): pin this process before JAX starts threads
if os.environ.get(PIN):
    os.sched_setaffinity(0, {int(os.environ[PIN])})

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median_time, save  # noqa: E402

import nauticle_jax as nj  # noqa: E402
from nauticle_jax import neighbours as nb  # noqa: E402
from nauticle_jax.frames import FrameRunner  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
VALIDATED = ROOT / "cases" / "taylor_green.yaml"


def prepare(scene_file: Path, n: int, precision: str, frame_time: float):
    """The engine's frame for one resolution and precision, compiled: (figures, frame).

    ``frame()`` runs one frame from the initial state and blocks until it is done; the
    figures hold the load and compile times, the steps per frame and the neighbour counts.
    """
    t = time.perf_counter()
    scene = nj.load(
        scene_file, precision=precision, overrides={"dx": f"L/{n}", "print_interval": frame_time}
    )
    load_s = time.perf_counter() - t
    runner = FrameRunner(scene.program)
    state = scene.state

    def frame():
        out = runner.run_frame(scene.params, state, 0.0, frame_time)
        jax.block_until_ready(out.state)
        return out

    t = time.perf_counter()
    first = frame()
    first_s = time.perf_counter() - t
    t = time.perf_counter()
    frame()
    steady_s = time.perf_counter() - t
    steps = first.steps
    inter = scene.program.interactions
    r = np.asarray(scene.fields(state)["r"])
    _, dist, mask = nb.pair_geometry(inter.spec, state.neighbours, r)
    within = np.asarray(mask & (dist < inter.radius) & (dist > 1e-6))
    figures = {
        "L/dx": n,
        "precision": precision,
        "particles": scene.plan.n,
        "steps_per_frame": steps,
        "load_seconds": load_s,
        "compile_seconds": first_s - steady_s,
        "mean_neighbours": float(within.sum(axis=1).mean()),
        "neighbour_capacity": int(state.neighbours.capacity),
        "radius": inter.radius,
        "skin": inter.skin,
    }
    return figures, frame


def engine_figures(figures: dict, times: list[float]) -> dict:
    """Add the frame times' median and the throughput to ``prepare``'s figures."""
    med = statistics.median(times)
    work = figures["particles"] * figures["steps_per_frame"]
    return {
        **figures,
        "frame_seconds_median": med,
        "frame_seconds": times,
        "particle_steps_per_second": work / med,
        "microseconds_per_particle_step": med / work * 1e6,
    }


def measure(scene_file: Path, n: int, precision: str, frame_time: float, repeats: int) -> dict:
    """The engine's figures for one resolution and precision (``repeats`` timed frames)."""
    figures, frame = prepare(scene_file, n, precision, frame_time)
    return engine_figures(figures, median_time(frame, repeats)[1])


def prepare_floor(n: int, precision: str, frame_time: float):
    """The hand-written floor (benchmarks/tgv_floor.py) for the same frame, compiled:
    (figures, frame)."""
    import tgv_floor

    dtype = jnp.float32 if precision == "single" else jnp.float64
    state, _ = tgv_floor.initial_state(n, dtype)
    frame = tgv_floor.make_frame(n, dtype, frame_time)

    def run():
        return jax.block_until_ready(frame(state))

    t = time.perf_counter()
    out = run()
    first_s = time.perf_counter() - t
    t = time.perf_counter()
    run()
    steady_s = time.perf_counter() - t
    if bool(out.nbrs.did_buffer_overflow):
        raise RuntimeError("the floor's neighbour list overflowed")
    steps = int(out.step - state.step)
    return {"floor_steps_per_frame": steps, "floor_compile_seconds": first_s - steady_s}, run


def alternate(engine, floor, repeats: int) -> tuple[list[float], list[float]]:
    """Wall times of ``repeats`` engine frames and floor frames, timed turn about, so that
    a slow spell of a shared machine falls on both."""
    engine_times, floor_times = [], []
    for _ in range(repeats):
        for fn, times in ((engine, engine_times), (floor, floor_times)):
            t = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t)
    return engine_times, floor_times


def one_core(args) -> dict:
    """The engine's figures from a child process pinned to CPU 0, keyed by (L/dx, precision)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "one_core.json"
        cmd = [
            sys.executable,
            __file__,
            "--scene",
            str(args.scene),
            "--n",
            *map(str, args.n),
            "--precision",
            *args.precision,
            "--frame-time",
            str(args.frame_time),
            "--repeats",
            str(args.repeats),
            "--no-floor",
            "--no-one-core",
            "--out",
            str(out),
        ]
        subprocess.run(cmd, check=True, capture_output=True, env={**os.environ, PIN: "0"})
        rows = json.loads(out.read_text())["results"]
    return {(r["L/dx"], r["precision"]): r for r in rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", type=Path, default=VALIDATED)
    ap.add_argument("--n", type=int, nargs="+", default=[50, 100, 200])
    ap.add_argument("--precision", nargs="+", default=["single", "double"])
    ap.add_argument("--frame-time", type=float, default=0.01)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-floor", action="store_true", help="skip the hand-written floor")
    ap.add_argument("--no-one-core", action="store_true", help="skip the 1-core child run")
    ap.add_argument("--name", default="tgv_throughput")
    ap.add_argument("--out", type=Path, help="the results file (default benchmarks/results/)")
    args = ap.parse_args()
    floor = not args.no_floor and args.scene.resolve() == VALIDATED
    rows = []
    for n in args.n:
        for p in args.precision:
            figures, frame = prepare(args.scene, n, p, args.frame_time)
            if floor:
                floor_figures, floor_frame = prepare_floor(n, p, args.frame_time)
                times, floor_times = alternate(frame, floor_frame, args.repeats)
            else:
                times = median_time(frame, args.repeats)[1]
            r = engine_figures(figures, times)
            line = (
                f"L/dx={n:4d} {p:>6}: {r['particles']:7d} particles, {r['steps_per_frame']} "
                f"steps/frame, load {r['load_seconds']:.1f} s, compile "
                f"{r['compile_seconds']:.2f} s, {r['microseconds_per_particle_step']:.3f} "
                f"us/particle-step, {r['mean_neighbours']:.1f} neighbours "
                f"(K={r['neighbour_capacity']})"
            )
            if floor:
                work = n * n * floor_figures["floor_steps_per_frame"]
                r.update(floor_figures)
                r["floor_frame_seconds"] = floor_times
                r["floor_microseconds_per_particle_step"] = (
                    statistics.median(floor_times) / work * 1e6
                )
                # the median of the turn-about ratios (each pair timed back to back)
                r["engine_over_floor"] = statistics.median(
                    (e / r["steps_per_frame"]) / (f / r["floor_steps_per_frame"])
                    for e, f in zip(times, floor_times)
                )
                line += (
                    f"; floor {r['floor_microseconds_per_particle_step']:.3f} "
                    f"(engine/floor {r['engine_over_floor']:.2f})"
                )
            rows.append(r)
            print(line, flush=True)
    if not args.no_one_core and (os.cpu_count() or 1) > 1:
        single = one_core(args)
        for r in rows:
            s = single[(r["L/dx"], r["precision"])]
            r["one_core_microseconds_per_particle_step"] = s["microseconds_per_particle_step"]
            r["speedup_all_cores"] = (
                s["microseconds_per_particle_step"] / r["microseconds_per_particle_step"]
            )
            print(
                f"L/dx={r['L/dx']:4d} {r['precision']:>6}: 1 core "
                f"{s['microseconds_per_particle_step']:.3f} us/particle-step, "
                f"{os.cpu_count()} cores x{r['speedup_all_cores']:.2f}",
                flush=True,
            )
    path = save(args.name, {"scene": args.scene.name, "results": rows}, args.out)
    print(f"saved {path}")


if __name__ == "__main__":
    main()
