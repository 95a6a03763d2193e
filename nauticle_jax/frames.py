"""Frames: the steps between two outputs, as one jitted loop (features §3.5 output schedule).

Output times land exactly on multiples of ``print_interval`` (and on ``simulated_time``):
the last step of a frame is shortened to reach the output time, as in the original
(``printing = dt >= to_next - dt/1e4``).

* Fixed ``dt`` (no equation assigns it): the host computes each frame's step sizes, and the
  frame is a ``lax.scan`` of a known length — differentiable. Frames that need fewer steps
  (a final partial frame) are padded with inactive steps so every frame reuses one
  compiled program.
* Variable ``dt``: a ``lax.while_loop`` per frame that stops on the step landing on the
  output time (forward only).

No host sync happens inside a frame. Each frame also returns whether every carried value
stayed finite and whether a fixed-capacity buffer overflowed; the host checks these once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from sfl.evaluator import evaluate_expression

from . import xla
from .context import SceneContext
from .program import Program
from .state import State

MAX_STEPS_PER_FRAME = 10_000_000  # variable-dt guard against a time step that collapses


def output_times(simulated_time: float, print_interval: float, start: float = 0.0) -> list[float]:
    """Frame end times after ``start``: multiples of print_interval, and simulated_time last."""
    times = []
    k = int(math.floor(start / print_interval + 1e-9)) + 1
    while True:
        t = float(f"{k * print_interval:.15g}")  # 3*0.3 -> 0.9, not 0.8999999999999999
        if t >= simulated_time - 1e-12 * max(1.0, simulated_time):
            break
        times.append(t)
        k += 1
    if simulated_time > start + 1e-12 * max(1.0, simulated_time):
        times.append(simulated_time)
    return times


def fixed_steps(t_start: float, t_end: float, dt: float) -> np.ndarray:
    """Step sizes from t_start to t_end: full steps of dt, the last one shortened.

    The original's rule: a step prints (and is shortened to land on the output time) when
    ``dt >= to_next - dt/1e4``; so there are ``j = ceil(T/dt - 1 - 1e-4)`` full steps before it.
    """
    span = t_end - t_start
    full = max(0, math.ceil(span / dt - 1.0 - 1e-4))
    steps = np.full(full + 1, dt, dtype=np.float64)
    steps[-1] = span - full * dt
    return steps


@dataclass
class FrameResult:
    """What the host learns from one frame."""

    state: State
    finite: bool
    overflow: bool
    records: list[np.ndarray]  # per output: rows (time, data...) written during the frame
    steps: int


class Recorder:
    """Rows of ``output:`` series recorded during a frame into a fixed-size buffer."""

    def __init__(self, program: Program):
        self.program = program
        self.outputs = program.plan.outputs

    def empty(self, params, state, frozen, rows: int):
        """Zeroed buffers (rows, 1 + width) and counters, one per output."""
        if not self.outputs:
            return ()
        bufs = []
        for _, width in zip(self.outputs, self.widths(params, state, frozen)):
            bufs.append(
                (jnp.zeros((rows, 1 + width), self.program.dtype), jnp.zeros((), jnp.int32))
            )
        return tuple(bufs)

    def widths(self, params, state, frozen):
        shapes = jax.eval_shape(lambda p, s: self._values(p, s, frozen, None), params, state)
        return [int(np.prod(d.shape)) for (_, _, d) in shapes]

    def _values(self, params, state, frozen, write_case):
        prog = self.program
        ctx = SceneContext(
            prog.registry,
            prog.dtype,
            prog.n or None,
            fields={**frozen, **state.fields},
            variables=dict(state.variables),
            history=dict(state.history),
            constants=prog.constants(params),
            builtins=prog._builtins(state, write_case),
            alive=state.alive,
        )
        out = []
        for o in self.outputs:
            ctx.per_particle = False
            t = evaluate_expression(o.time, ctx, where=o.where + " time")
            c = evaluate_expression(o.condition, ctx, where=o.where + " condition")
            d = evaluate_expression(o.data, ctx, where=o.where + " data")
            cond = jnp.asarray(c.data).reshape(-1)[0] != 0
            out.append(
                (
                    jnp.asarray(t.data, prog.dtype).reshape(-1)[0],
                    cond,
                    jnp.asarray(d.data, prog.dtype).reshape(-1),
                )
            )
        return out

    def record(self, bufs, params, state, frozen, write_case):
        """Append this step's row to every output whose condition holds."""
        if not self.outputs:
            return bufs
        new = []
        for (buf, count), (t, cond, data) in zip(
            bufs, self._values(params, state, frozen, write_case)
        ):
            row = jnp.concatenate([t[None], data])
            idx = jnp.minimum(count, buf.shape[0] - 1)
            updated = jax.lax.dynamic_update_slice(
                buf, row[None, :], (idx, jnp.zeros((), idx.dtype))
            )
            buf = jnp.where(cond & (count < buf.shape[0]), updated, buf)
            new.append((buf, count + cond.astype(jnp.int32)))
        return tuple(new)


def all_finite(program: Program, state: State) -> jax.Array:
    """True if every carried floating value of live particles is finite."""
    ok = jnp.asarray(True)
    alive = state.alive
    for name, v in state.float_leaves().items():
        fin = jnp.isfinite(v)
        if (
            alive is not None
            and name in state.fields
            and v.ndim >= 1
            and v.shape[0] == alive.shape[0]
        ):
            fin = fin | ~alive.reshape(alive.shape + (1,) * (v.ndim - 1))
        ok = ok & jnp.all(fin)
    return ok


class FrameRunner:
    """Builds the jitted frame function of a program and runs frames on the host."""

    def __init__(self, program: Program, steps_per_frame: int | None = None, padded: bool = False):
        self.program = program
        self.plan = program.plan
        self.recorder = Recorder(program)
        self.rows = steps_per_frame or 256
        self.padded = padded
        self._fixed = xla.jit(self._frame_fixed)
        self._variable = xla.jit(self._frame_variable)

    # --- traced frame functions ------------------------------------------------------------
    def _setup(self, params, state, rows: int):
        """What every step of a frame shares, computed once before its time loop."""
        prog = self.program
        frozen = prog.frozen(params)
        consts = prog.constants(params)
        state = self._frame_start(state, frozen)
        presets = prog.pair_presets(params, state, frozen, consts)
        return state, frozen, consts, presets, self.recorder.empty(params, state, frozen, rows)

    def _frame_fixed(self, params, state, dts, active, t_end):
        prog = self.program
        state, frozen, consts, presets, bufs = self._setup(params, state, dts.shape[0])
        n_active = jnp.sum(active)

        def body(carry, x):
            state, bufs = carry
            dt, i, on = x
            last = (i == n_active - 1).astype(prog.dtype)

            def advance(operand):
                s, b = operand
                s = prog.step(params, s, dt, last, frozen=frozen, constants=consts, presets=presets)
                b = self.recorder.record(b, params, s, frozen, last)
                return s, b

            if self.padded:
                out = jax.lax.cond(on, advance, lambda o: o, (state, bufs))
            else:
                out = advance((state, bufs))
            return out, None

        idx = jnp.arange(dts.shape[0])
        (state, bufs), _ = jax.lax.scan(body, (state, bufs), (dts, idx, active))
        state = state.replace(
            time=jnp.asarray(t_end, prog.dtype), substeps=jnp.zeros((), jnp.int32)
        )
        return state, bufs, all_finite(prog, state), self._overflow(state)

    def _frame_variable(self, params, state, t_end, rows_hint):
        prog = self.program
        state, frozen, consts, presets, bufs = self._setup(params, state, rows_hint.shape[0])
        t_end = jnp.asarray(t_end, prog.dtype)

        def cond(carry):
            _, _, done, count = carry
            return (~done) & (count < MAX_STEPS_PER_FRAME)

        def body(carry):
            state, bufs, _, count = carry
            dt_cur = state.variables["dt"]
            to_next = t_end - state.time
            printing = dt_cur >= to_next - dt_cur / 1e4
            dt_use = jnp.where(printing, to_next, dt_cur)
            wc = printing.astype(prog.dtype)
            new = prog.step(
                params, state, dt_use, wc, frozen=frozen, constants=consts, presets=presets
            )
            new = new.replace(time=jnp.where(printing, t_end, new.time))
            bufs = self.recorder.record(bufs, params, new, frozen, wc)
            stuck = ~(dt_use > 0)
            return new, bufs, printing | stuck, count + 1

        state, bufs, _, count = jax.lax.while_loop(
            cond, body, (state, bufs, jnp.asarray(False), jnp.zeros((), jnp.int32))
        )
        landed = jnp.abs(state.time - t_end) <= 0
        ok = all_finite(prog, state) & landed
        state = state.replace(substeps=jnp.zeros((), jnp.int32))
        return state, bufs, ok, self._overflow(state)

    def _frame_start(self, state: State, frozen) -> State:
        if self.program.interactions is None:
            return state
        return self.program.interactions.frame_start(state, {**frozen, **state.fields})

    def _overflow(self, state: State):
        if self.program.interactions is None:
            return jnp.asarray(False)
        return self.program.interactions.overflowed(state)

    # --- host side --------------------------------------------------------------------------
    def run_frame(self, params, state: State, t_start: float, t_end: float) -> FrameResult:
        """Advance ``state`` from t_start to t_end (host floats) in one jitted call."""
        if self.plan.dt_mode == "fixed":
            dts = fixed_steps(t_start, t_end, self.plan.dt)
            n = len(dts)
            size = max(self.rows, n) if self.padded else n
            pad = np.zeros(size - n)
            active = np.concatenate([np.ones(n, bool), np.zeros(size - n, bool)])
            out = self._fixed(
                params,
                state,
                jnp.asarray(np.concatenate([dts, pad]), self.program.dtype),
                jnp.asarray(active),
                t_end,
            )
            steps = n
        else:
            out = None
            while True:
                out = self._variable(params, state, t_end, jnp.zeros(self.rows))
                counts = [int(c) for _, c in out[1]]
                if all(c <= self.rows for c in counts):
                    break
                self.rows = max(counts) * 2  # output buffer too small: redo with more rows
            steps = int(out[0].step - state.step)
        new_state, bufs, finite, overflow = out
        records = [np.asarray(buf)[: int(count)] for buf, count in bufs]
        return FrameResult(new_state, bool(finite), bool(overflow), records, steps)
