"""Throughput of a 100,000-particle ODE scene (damped oscillators, midpoint predictor-corrector).

Prints and saves (benchmarks/results/ode_throughput.json), for float32 and float64:
compile time of one frame, and particle-steps per second (median over repeated frames).
No files are written during the timed frames; this measures the compiled loop itself.

    python benchmarks/ode_throughput.py [--particles 100000] [--steps 200] [--repeats 5]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median_time, save

from nauticle_jax.case import case_from_text
from nauticle_jax.frames import FrameRunner
from nauticle_jax.scene import Scene, apply_overrides

CASE = Path(__file__).resolve().parents[1] / "cases" / "damped_oscillators.yaml"


def build_scene(precision: str, particles: int, dt: float, steps: int):
    """The damped-oscillator case with side x side particles on its unit square."""
    side = int(round(particles**0.5))
    text = CASE.read_text().replace("gip_dist: 0.1|0.1", f"gip_dist: 1/{side}|1/{side}")
    case = apply_overrides(
        case_from_text(text, file=CASE),
        {"dt": dt, "print_interval": steps * dt, "simulated_time": 1e6},
    )
    return Scene(case, precision)


def measure(precision: str, particles: int, steps: int, repeats: int) -> dict:
    dt = 0.001
    scene = build_scene(precision, particles, dt, steps)
    n = scene.plan.n
    runner = FrameRunner(scene.program, steps)
    state = scene.state

    def frame():
        out = runner.run_frame(scene.params, state, 0.0, steps * dt)
        jax.block_until_ready(out.state)

    t = time.perf_counter()
    frame()
    first = time.perf_counter() - t
    med, all_times = median_time(frame, repeats)
    return {
        "precision": precision,
        "particles": n,
        "steps_per_frame": steps,
        "compile_seconds": first - med,
        "frame_seconds_median": med,
        "frame_seconds": all_times,
        "particle_steps_per_second": n * steps / med,
        "microseconds_per_particle_step": med / (n * steps) * 1e6,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=100_000)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    rows = [measure(p, args.particles, args.steps, args.repeats) for p in ("single", "double")]
    print(
        f"{'precision':>9} {'particles':>10} {'compile s':>10} {'frame s':>9} "
        f"{'Mparticle-steps/s':>18} {'us/particle-step':>17}"
    )
    for r in rows:
        print(
            f"{r['precision']:>9} {r['particles']:>10} {r['compile_seconds']:>10.3f} "
            f"{r['frame_seconds_median']:>9.4f} {r['particle_steps_per_second'] / 1e6:>18.2f} "
            f"{r['microseconds_per_particle_step']:>17.4f}"
        )
    path = save("ode_throughput", {"scene": str(CASE.name), "results": rows})
    print(f"saved {path}")


if __name__ == "__main__":
    main()
