"""A hand-written JAX step of cases/taylor_green.yaml: the speed floor of tgv_throughput.py.

The same physics as the engine, equation by equation and in the scene's order (each sees the
fields the previous ones wrote), with the engine's operator conventions (operators/sph.py,
operators/kernels.py): ``r_ji = x_j - x_i`` with the minimum image, ``F = W'(d)/d``, pairs
with ``1e-6 < d < 2h``, ``V_j = m_j/rho_j``. Kernels take the support ``R = 2h`` and the
scale length ``R/2 = h``: Wendland C2 ``Wp52220`` (7/(4 pi h^2) (1 - q/2)^4 (2q + 1)) for
the fluid, the M4 cubic spline ``Wp32220`` (10/(7 pi h^2)) for the shifting. Neighbours: a
jax-md ``Dense`` list with cutoff ``2h`` and the engine's skin ``0.1 * 2h``, updated every
step (jax-md rebuilds when a particle moved more than half the skin). A frame ends as the
engine's (nauticle_jax/frames.py): its last step is shortened to land on the frame end.

    python benchmarks/tgv_floor.py [--n 100] [--precision double] [--frame-time 0.01]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax_md import partition, space

from nauticle_jax.interactions import DEFAULT_SKIN_FRACTION as SKIN_FRACTION
from nauticle_jax.xla import compiler_options  # the engine's CPU options, like for like
from operators.pairs import SELF_DISTANCE

L, RHO0, C, NU = 1.0, 1000.0, 20.0, 0.005


class State(NamedTuple):
    """r ``(N, 2)`` positions in [-L/2, L/2), v ``(N, 2)``, rho ``(N,)``; scalars dt, T (the
    scene's clock variable), time (the frame clock, lands exactly on frame ends), step (int32
    steps so far); nbrs the jax-md list of r + L/2."""

    r: jax.Array
    v: jax.Array
    rho: jax.Array
    dt: jax.Array
    T: jax.Array
    time: jax.Array
    step: jax.Array
    nbrs: partition.NeighborList


def constants(n: int) -> dict:
    """The scene's constants for L/dx = n (float64 host numbers, as the engine evaluates them)."""
    dx = L / n
    csize = L / 2 / math.floor(L / 2 / (dx * 3.1))
    h = csize / 2
    return {"dx": dx, "h": h, "mass": dx**2 * RHO0, "E0": RHO0 * L**2 / 4}


def _neighbor_fn(n: int):
    h = constants(n)["h"]
    displacement, _ = space.periodic(L)
    return partition.neighbor_list(
        displacement,
        L,
        r_cutoff=2 * h,
        dr_threshold=SKIN_FRACTION * 2 * h,
        format=partition.NeighborListFormat.Dense,
    )


def _shift(r):
    """Positions [-L/2, L/2) -> jax-md's box [0, L)."""
    s = r + L / 2
    return jnp.where(s >= L, s - L, s)


def initial_state(n: int, dtype=jnp.float64):
    """The scene's initial state on an n x n grid, and the jax-md neighbour function.

    Cell-centred grid (nauticle_jax/generation.py): x_i = -L/2 + (i + 1/2) dx, first axis
    outermost (the engine's particle order); v = (sin 2pi x cos 2pi y, -cos 2pi x sin 2pi y)
    (length/time), rho = rho0 (mass/length^2), dt = 1e-4, T = 0. Returns (State, neighbor_fn);
    call ``neighbor_fn.allocate`` again if ``state.nbrs.did_buffer_overflow``.
    """
    nodes = -L / 2 + (np.arange(n) + 0.5) * (L / n)
    x, y = (a.reshape(-1) for a in np.meshgrid(nodes, nodes, indexing="ij"))
    r = np.stack([x, y], axis=1)
    v = np.stack(
        [
            np.sin(2 * np.pi * x) * np.cos(2 * np.pi * y),
            -np.cos(2 * np.pi * x) * np.sin(2 * np.pi * y),
        ],
        axis=1,
    )
    neighbor_fn = _neighbor_fn(n)
    r = jnp.asarray(r, dtype)
    zero = jnp.zeros((), dtype)
    state = State(
        r=r,
        v=jnp.asarray(v, dtype),
        rho=jnp.full((n * n,), RHO0, dtype),
        dt=jnp.asarray(1e-4, dtype),
        T=zero,
        time=zero,
        step=jnp.zeros((), jnp.int32),
        nbrs=neighbor_fn.allocate(_shift(r)),
    )
    return state, neighbor_fn


def _wendland(d, h):
    """Wp52220 with support 2h: (W, F = W'/d), d ``(N, K)`` (0 outside the support)."""
    q = d / h
    w = 7 / (4 * math.pi) * (1 - 0.5 * q) ** 4 * (2 * q + 1) / h**2
    dw = 7 / (4 * math.pi) * (-5 * q * (1 - 0.5 * q) ** 3) / h**3
    return w, dw / d


def _cubic(d, h):
    """Wp32220 (M4 spline) with support 2h: (W, F = W'/d)."""
    q = d / h
    w = jnp.where(q < 1, 1 - 1.5 * q**2 + 0.75 * q**3, 0.25 * (2 - q) ** 3)
    dw = jnp.where(q < 1, 0.75 * (3 * q**2 - 4 * q), -0.75 * (2 - q) ** 2)
    norm = 10 / (7 * math.pi)
    return norm * w / h**2, norm * dw / h**3 / d


def _wrap(r):
    """The engine's periodic wrap into [-L/2, L/2) (nauticle_jax/domain.py Domain.wrap)."""
    lower, upper = -L / 2, L / 2
    r = r - jnp.floor((r - lower) / L) * L
    r = jnp.where(r >= upper, r - L, r)
    return jnp.clip(r, lower, jnp.nextafter(jnp.asarray(upper, r.dtype), lower))


def make_step(n: int):
    """``step(state, dt) -> state``: the scene's 12 equations once with step length dt."""
    k = constants(n)
    h, mass = k["h"], k["mass"]
    cubic_h = 10 / (7 * math.pi) * 0.25 / h**2  # W3(h, 2h): sph_T's reference (B = h, q = 1)

    def step(s: State, dt_use):
        dt_cur = s.dt
        nbrs = s.nbrs.update(_shift(s.r))
        idx = nbrs.idx  # (N, K), sentinel N
        n_part = s.r.shape[0]
        r_ji = s.r[idx] - s.r[:, None, :]  # x_j - x_i, minimum image
        r_ji = r_ji - L * jnp.round(r_ji / L)
        d = jnp.sqrt(jnp.sum(r_ji**2, axis=-1))
        inside = (idx < n_part) & (d > SELF_DISTANCE) & (d < 2 * h)
        d = jnp.where(inside, d, h)  # finite kernel terms in masked slots
        W5, F5 = (jnp.where(inside, t, 0.0) for t in _wendland(d, h))
        W3, F3 = (jnp.where(inside, t, 0.0) for t in _cubic(d, h))

        def psum(x):  # (N, K, 2) or (N, K) -> per particle
            return jnp.sum(x, axis=1)

        # cont: rho_dot = -rho sph_D00(v): sum_j (v_j - v_i).r_ji (-V_j F)
        rho_j = s.rho[idx]
        dv = s.v[idx] - s.v[:, None, :]
        rho_dot = -s.rho * psum(jnp.sum(dv * r_ji, axis=-1) * (-(mass / rho_j) * F5))
        rho = s.rho + rho_dot * dt_use  # irho0
        p = C**2 * (rho - RHO0) + 1000  # EOS0
        rho_j = rho[idx]
        p_j = p[idx]
        # acc0: a = -1/rho sph_G11(p): sum_j (p_i/rho_i^2 + p_j/rho_j^2)(-m rho_i F) r_ji
        x = p[:, None] / rho[:, None] ** 2 + p_j / rho_j**2
        a = -1 / rho[:, None] * psum((x * (-(mass * rho[:, None]) * F5))[..., None] * r_ji)
        # acc1: a += nu sph_L0(v): sum_j (v_i - v_j) 2 V_j F
        a = a + NU * psum(-dv * (2 * (mass / rho_j) * F5)[..., None])
        # dC0: sph_G(1, mass, 2 rho, Wp32220): sum_j (-m/(2 rho_j) F) r_ji
        dC = psum((-(mass / (2 * rho_j)) * F3)[..., None] * r_ji)
        # dC1: sph_T(h, -0.5, mass/rho, 1): R = 0.2 (0.5 + 0.5), -(m/rho_j) F (W/W(h))^4 r_ji
        coef = -(mass / rho_j) * F3 * (W3 / cubic_h) ** 4
        dC = dC + psum(0.2 * r_ji * coef[..., None])
        delta_r = -0.1 / C * 2 * h**2 * dC
        v = s.v + a * dt_use  # vel0
        r = _wrap(s.r + v * dt_use + delta_r)  # pos0
        T = s.T + dt_use  # clock
        amax = jnp.sqrt(jnp.sum(a * a, axis=-1))
        dt_new = 0.2 * jnp.minimum(jnp.sqrt(jnp.min(h / (amax + 0.001))), h / C)  # new_dt
        dt_new = jnp.where(dt_new == dt_use, dt_cur, dt_new)  # as Program.step
        return State(r, v, rho, dt_new, T, s.time + dt_use, s.step + 1, nbrs)

    return step


def make_frame(n: int, dtype, frame_time: float):
    """A jitted ``frame(state) -> state`` advancing from state.time to state.time + frame_time.

    Steps of the variable dt in a ``lax.while_loop``; the last is shortened to land exactly on
    the frame end, by the engine's rule ``dt >= to_next - dt/1e4``. Steps taken:
    ``new.step - old.step``; check ``new.nbrs.did_buffer_overflow`` (fixed capacity).
    Compiled with the engine's CPU compiler options, so that the two compare like for like.
    """
    step = make_step(n)

    def frame(s: State) -> State:
        t_end = s.time + jnp.asarray(frame_time, dtype)

        def body(carry):
            s, _ = carry
            to_next = t_end - s.time
            printing = s.dt >= to_next - s.dt / 1e4
            dt_use = jnp.where(printing, to_next, s.dt)
            new = step(s, dt_use)
            new = new._replace(time=jnp.where(printing, t_end, new.time))
            return new, printing | ~(dt_use > 0)

        s, _ = jax.lax.while_loop(lambda c: ~c[1], body, (s, jnp.asarray(False)))
        return s

    return jax.jit(frame, compiler_options=compiler_options())


def kinetic_energy_ratio(state: State) -> jax.Array:
    """E/E0 = sum(mass |v|^2)/2/E0 (the scene's energy.txt), with mass = rho0 L^2/N."""
    mass = RHO0 * L**2 / state.r.shape[0]
    return jnp.sum(mass * state.v**2) / 2 / (RHO0 * L**2 / 4)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--precision", choices=["single", "double"], default="double")
    ap.add_argument("--frame-time", type=float, default=0.01)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    jax.config.update("jax_enable_x64", True)  # as the engine: float32 stays explicit
    dtype = jnp.float64 if args.precision == "double" else jnp.float32
    state, _ = initial_state(args.n, dtype)
    frame = make_frame(args.n, dtype, args.frame_time)
    jax.block_until_ready(frame(state))  # warm-up (compile)
    times = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        out = jax.block_until_ready(frame(state))
        times.append(time.perf_counter() - t)
    med, steps, n_part = statistics.median(times), int(out.step - state.step), args.n**2
    assert not bool(out.nbrs.did_buffer_overflow), "neighbour list overflowed"
    print(
        f"L/dx={args.n} {args.precision}: {steps} steps/frame, frame {med * 1e3:.1f} ms, "
        f"{med / (steps * n_part) * 1e6:.3f} us/particle-step, "
        f"E/E0={float(kinetic_energy_ratio(out)):.8f}"
    )


if __name__ == "__main__":
    main()
