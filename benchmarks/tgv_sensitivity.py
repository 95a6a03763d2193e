"""How far gradients of a Taylor-Green rollout can be trusted: particle-level chaos.

The Taylor-Green scene (cases/taylor_green_coarse.yaml, L/dx = 50, fixed-dt form with
dt = 5e-4, float64). Two measurements:

1. Growth of a tiny perturbation: the rollout with nu and with nu * (1 + eps) for
   eps = 1e-14 ... 1e-8, |E/E0 difference| every 10 steps. While the response is linear the
   difference scales with eps; where the particle arrangement amplifies round-off it stops
   scaling (the same size for every eps).
2. dE/dnu of the final E/E0 after 200, 500 and 1000 steps three ways: reverse-mode AD
   (``jax.grad``), central finite differences with relative steps 1e-3 and 1e-5, and the
   continuum value -16 pi^2 t E of E/E0 = exp(-16 pi^2 nu t).

Prints both and saves benchmarks/results/tgv_sensitivity.json.

    python benchmarks/tgv_sensitivity.py [--n 50] [--steps 200 500 1000]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import save

import nauticle_jax as nj

ROOT = Path(__file__).resolve().parents[1]
ENERGY = "fsum(mass*transpose(v)*v)/2/E0"
DT = 5e-4


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50, help="L/dx")
    ap.add_argument("--growth-steps", type=int, default=300)
    ap.add_argument("--steps", type=int, nargs="+", default=[200, 500, 1000])
    ap.add_argument("--name", default="tgv_sensitivity")
    args = ap.parse_args()
    scene = nj.load(ROOT / "cases" / "taylor_green_coarse.yaml", overrides={"dx": f"L/{args.n}"})
    p = scene.params
    nu = float(p["nu"])
    with_nu = lambda x: {**p, "nu": jnp.asarray(x, p["nu"].dtype)}  # noqa: E731
    print(f"L/dx = {args.n}, {scene.plan.n} particles, dt = {DT:g}, nu = {nu:g}")

    roll = nj.Rollout(scene, steps=args.growth_steps, observables={"E": ENERGY}, every=10, dt=DT)
    base = np.asarray(roll(p)["E"])
    growth = {}
    print("\n|E/E0(nu (1 + eps)) - E/E0(nu)| every 50 steps")
    print("eps      " + " ".join(f"{int(t / DT):>9d}" for t in roll.times[4::5]))
    for eps in (1e-14, 1e-12, 1e-10, 1e-8):
        d = np.abs(np.asarray(roll(with_nu(nu * (1 + eps)))["E"]) - base)
        growth[f"{eps:.0e}"] = d.tolist()
        print(f"{eps:.0e}    " + " ".join(f"{x:9.2e}" for x in d[4::5]))

    rows = []
    print("\ndE/dnu of the final E/E0")
    print(f"{'steps':>6} {'t':>6} {'AD':>12} {'FD 1e-3':>12} {'FD 1e-5':>12} {'continuum':>12}")
    for steps in args.steps:
        roll = nj.Rollout(scene, steps=steps, observables={"E": ENERGY}, every=steps, dt=DT)
        energy = lambda x: float(roll(with_nu(x))["E"][-1])  # noqa: E731,B023
        e = energy(nu)
        fd = {h: (energy(nu * (1 + h)) - energy(nu * (1 - h))) / (2 * nu * h) for h in (1e-3, 1e-5)}
        ad = float(nj.jit(jax.grad(lambda q: roll(q)["E"][-1]))(p)["nu"])  # noqa: B023
        t = steps * DT
        cont = -16 * np.pi**2 * t * e
        rows.append(
            {
                "steps": steps,
                "t": t,
                "E": e,
                "ad": ad,
                "fd_1e-3": fd[1e-3],
                "fd_1e-5": fd[1e-5],
                "continuum": cont,
            }
        )
        print(
            f"{steps:6d} {t:6.3f} {ad:12.4f} {fd[1e-3]:12.4f} {fd[1e-5]:12.4f} {cont:12.4f}",
            flush=True,
        )
    path = save(
        args.name,
        {
            "L/dx": args.n,
            "particles": scene.plan.n,
            "dt": DT,
            "growth_times": (np.arange(1, len(base) + 1) * 10 * DT).tolist(),
            "growth": growth,
            "derivatives": rows,
        },
    )
    print(f"saved {path}")


if __name__ == "__main__":
    main()
