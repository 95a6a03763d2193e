"""Particle-steps per second of the Lennard-Jones scene against jax-md's own LJ simulation.

The engine runs cases/lennard_jones.yaml (2-D, rho = 0.7, rcut = 2.5, energy-shifted,
velocity Verlet, dt = 0.005, skin 0.1 rcut) at nx x ny particles, in two forms: the scene
as written ("case": force, per-particle energy, total energy and momentum every step) and
with only its move/force/kick/clock equations ("force": what an NVE integrator computes).
jax-md runs its own LJ simulation from the same positions and velocities:
``jax_md.energy.lennard_jones_neighbor_list`` (sigma = eps = 1, r_cutoff = 2.5, jax-md's
default smooth switch from r_onset = 2.0, forces by autodiff; its default OrderedSparse
neighbour list, and the Dense (N, K) layout the engine uses) with ``jax_md.simulate.nve``
and ``neighbor.update`` every step (``dr_threshold`` = the engine's skin, so both rebuild
when a particle moved more than half of it), as one jitted ``fori_loop`` per frame with
the engine's compiler options. A frame is ``--steps`` steps from the same state; after one
warm-up frame of each, the implementations alternate frame by frame and each figure is the
median of ``--repeats`` frames (the fastest frame is saved too: on a shared machine it is
the less disturbed figure). Prints a table and saves benchmarks/results/
md_throughput.json, or the file ``--out`` names (the committed figures:
docs/benchmarks/md_throughput.json).

    python benchmarks/md_throughput.py [--particles 2500 10000] [--precision single double]
        [--steps 100] [--repeats 3] [--out docs/benchmarks/md_throughput.json]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import save

from nauticle_jax.case import case_from_text
from nauticle_jax.frames import FrameRunner
from nauticle_jax.scene import Scene, apply_overrides
from nauticle_jax.xla import compiler_options

CASE = Path(__file__).resolve().parents[1] / "cases" / "lennard_jones.yaml"
DT = 0.005
RC = 2.5
FORCE_ONLY = ("- energy:", "- total:", "- momentum:")  # equations the "force" form drops
FORMATS = ("OrderedSparse", "Dense")  # jax-md's default for LJ, and the engine's layout


def lattice_size(particles: int) -> tuple[int, int]:
    """nx x ny ~ particles with ny even (the case's box is periodic in y)."""
    side = math.sqrt(particles)
    ny = 2 * max(1, round(side / 2))
    return max(1, round(particles / ny)), ny


def engine(precision: str, nx: int, ny: int, steps: int, form: str):
    """The scene at nx x ny and a function running one frame of ``steps`` steps from its
    initial state (blocks until done)."""
    text = CASE.read_text()
    if form == "force":
        text = "\n".join(
            line for line in text.splitlines() if not line.strip().startswith(FORCE_ONLY)
        )
    overrides = {"nx": nx, "ny": ny, "dt": DT, "print_interval": steps * DT}
    case = apply_overrides(case_from_text(text, file=CASE), {**overrides, "simulated_time": 1e6})
    scene = Scene(case, precision)
    runner = FrameRunner(scene.program)
    state = scene.state

    def frame():
        out = runner.run_frame(scene.params, state, 0.0, steps * DT)
        jax.block_until_ready(out.state)
        return out

    return scene, frame


def jaxmd(scene, steps: int, skin: float, fmt: str):
    """jax-md's LJ NVE run from the scene's initial positions and velocities, with the
    neighbour-list format ``fmt``: one frame."""
    from jax_md import energy, partition, simulate, space

    dtype = scene.program.dtype
    f = scene.fields(scene.state)
    r = jnp.asarray(f["r"], dtype)
    v = jnp.asarray(f["v"], dtype)
    box = jnp.asarray(scene.plan.domain.upper, dtype)
    displacement, shift = space.periodic(box)
    neighbor_fn, energy_fn = energy.lennard_jones_neighbor_list(
        displacement,
        box,
        sigma=1.0,
        epsilon=1.0,
        r_cutoff=RC,
        dr_threshold=skin,
        format=partition.NeighborListFormat[fmt],
    )
    init, apply = simulate.nve(energy_fn, shift, DT)
    nbrs = neighbor_fn.allocate(r)
    md_state = init(jax.random.key(0), r, 0.0, mass=1.0, momenta=v, neighbor=nbrs)

    def run(md_state, nbrs):
        def body(_, carry):
            s, nb = carry
            s = apply(s, neighbor=nb)
            return s, nb.update(s.position)

        return jax.lax.fori_loop(0, steps, body, (md_state, nbrs))

    run = jax.jit(run, compiler_options=compiler_options())

    def frame():
        return jax.block_until_ready(run(md_state, nbrs))

    return frame


def timed(fn) -> tuple[float, Any]:
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def measure(precision: str, particles: int, steps: int, repeats: int) -> dict:
    nx, ny = lattice_size(particles)
    scene, case_frame = engine(precision, nx, ny, steps, "case")
    _, force_frame = engine(precision, nx, ny, steps, "force")
    inter = scene.program.interactions
    frames = {"case": case_frame, "force": force_frame}
    for fmt in FORMATS:
        frames[f"jaxmd_{fmt}"] = jaxmd(scene, steps, inter.skin, fmt)
    first = {k: timed(fn) for k, fn in frames.items()}  # compile + one frame
    out = first["case"][1]
    if bool(inter.overflowed(out.state)):
        raise RuntimeError("the engine's neighbour list overflowed")
    for fmt in FORMATS:
        md_state, nb = first[f"jaxmd_{fmt}"][1]
        if bool(nb.did_buffer_overflow):
            raise RuntimeError(f"jax-md's {fmt} neighbour list overflowed")
        if not bool(jnp.all(jnp.isfinite(md_state.position))):
            raise RuntimeError(f"jax-md's {fmt} run is not finite")
    times: dict[str, list[float]] = {k: [] for k in frames}
    for _ in range(repeats):  # alternate: the machine's load affects all alike
        for k, fn in frames.items():
            times[k].append(timed(fn)[0])
    n = scene.plan.n
    med = {k: float(np.median(t)) for k, t in times.items()}
    best = {k: float(np.min(t)) for k, t in times.items()}
    row: dict = {
        "precision": precision,
        "particles": n,
        "nx": nx,
        "ny": ny,
        "steps_per_frame": steps,
        "box": list(scene.plan.domain.upper),
        "engine_neighbour_capacity": int(out.state.neighbours.capacity),
        "skin": inter.skin,
    }
    for k in frames:
        row[f"{k}_first_frame_seconds"] = first[k][0]
        row[f"{k}_frame_seconds"] = times[k]
        row[f"{k}_particle_steps_per_second"] = n * steps / med[k]
        row[f"{k}_particle_steps_per_second_best"] = n * steps / best[k]
    for fmt in FORMATS:  # throughput ratios, > 1: the engine is faster
        for form in ("force", "case"):
            row[f"{form}_over_jaxmd_{fmt}"] = med[f"jaxmd_{fmt}"] / med[form]
            row[f"{form}_over_jaxmd_{fmt}_best"] = best[f"jaxmd_{fmt}"] / best[form]
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, nargs="+", default=[2500, 10000])
    ap.add_argument("--precision", nargs="+", default=["single", "double"])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", type=Path, help="the results file (default benchmarks/results/)")
    args = ap.parse_args()
    head = (
        f"{'particles':>9} {'precision':>9} | {'engine case':>11} {'engine force':>12} "
        f"{'jax-md sparse':>13} {'jax-md dense':>12} | {'force/sparse':>12} {'force/dense':>12} "
        f"{'case/sparse':>12}"
    )
    print(
        "particle-steps per second (median of frames); throughput ratios engine/jax-md from "
        "the medians (from the fastest frames)"
    )
    print(head, flush=True)
    rows = []
    for particles in args.particles:
        for p in args.precision:
            r = measure(p, particles, args.steps, args.repeats)
            rows.append(r)
            rate = {k: r[f"{k}_particle_steps_per_second"] for k in ("case", "force")}
            rate.update({f: r[f"jaxmd_{f}_particle_steps_per_second"] for f in FORMATS})
            print(
                f"{r['particles']:>9} {p:>9} | {rate['case']:>11,.0f} {rate['force']:>12,.0f} "
                f"{rate['OrderedSparse']:>13,.0f} {rate['Dense']:>12,.0f} | "
                + " ".join(
                    f"{r[k]:.2f} ({r[k + '_best']:.2f})".rjust(w)
                    for k, w in (
                        ("force_over_jaxmd_OrderedSparse", 12),
                        ("force_over_jaxmd_Dense", 12),
                        ("case_over_jaxmd_OrderedSparse", 12),
                    )
                ),
                flush=True,
            )
    payload = {"scene": CASE.name, "dt": DT, "rcut": RC, "results": rows}
    print(f"saved {save('md_throughput', payload, args.out)}")


if __name__ == "__main__":
    main()
