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

:class:`FrameRunner` is the one frame machinery of every caller: ``run`` and ``sweep`` run
its frames, ``Rollout`` (and so ``fit``) its :meth:`FrameRunner.prepare` and
:meth:`FrameRunner.stepper` inside a scan of its own shape (records, checkpoints, windows).
What happens when the neighbour list or the particle slots overflow is its ``on_overflow``
policy: ``"grow"`` (the run loop reallocates and redoes the frame) or ``"raise"`` (sweeps and
rollouts, whose shapes are fixed: :func:`check_capacity` raises a
:class:`~nauticle_jax.errors.CapacityError`). No caller can skip the check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from sfl.evaluator import evaluate_expression

from . import population, xla
from .errors import CapacityError
from .program import Program
from .state import State

MAX_STEPS_PER_FRAME = 10_000_000  # variable-dt guard against a time step that collapses
POLICIES = ("grow", "raise")
NEIGHBOURS_MESSAGE = "the neighbour list overflowed in"


def check_capacity(
    who: str, advice: str, neighbours_overflowed, needed, slots: int, neighbour_capacity: int | None
) -> None:
    """Raise a :class:`CapacityError` if a frame ran out of particle slots or neighbour room.

    ``who`` names the caller ("a sweep", "a rollout"); ``needed`` is the most slots a step
    wanted (None without sinks or emitters); ``advice`` says how to give the list more room.
    Host side (also the target of the rollout's ``jax.debug.callback``).
    """
    if needed is not None and int(np.max(np.asarray(needed))) > slots:
        raise CapacityError(population.slots_message(who, slots, int(np.max(needed))))
    if bool(np.any(np.asarray(neighbours_overflowed))):
        room = f" ({neighbour_capacity} neighbours per particle)" if neighbour_capacity else ""
        raise CapacityError(
            f"{NEIGHBOURS_MESSAGE} {who}{room}: particles came closer than the list allows, so "
            f"its results would use an incomplete list and none is returned; {who} cannot "
            f"reallocate (its shapes are fixed): {advice}"
        )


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
    # with record_steps (variable dt): (dt of each step, time after it, what the dt
    # equations chose in it: (steps, J)), host arrays; see nauticle_jax.schedule
    step_log: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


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
        ctx = prog.context(params, state, frozen=frozen, write_case=write_case, pairs=False)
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


@dataclass
class Frame:
    """What every step of a frame shares, computed once before its time loop (traced)."""

    state: State  # the frame's start state, its neighbour list rebuilt
    frozen: dict  # fields no equation writes
    constants: dict  # every constant's value
    presets: object  # pair data valid for the whole frame (fixed particles), or None


class FrameRunner:
    """The frame machinery of a program (see the module docstring) and its host loop.

    ``on_overflow`` is ``"grow"`` (the caller reallocates and redoes the frame: the run
    loop) or ``"raise"`` (:meth:`run_frame` raises; sweeps and rollouts).
    """

    def __init__(
        self,
        program: Program,
        steps_per_frame: int | None = None,
        padded: bool = False,
        on_overflow: str = "grow",
    ):
        if on_overflow not in POLICIES:
            raise ValueError(f"on_overflow is one of {POLICIES}, not {on_overflow!r}")
        self.program = program
        self.plan = program.plan
        self.recorder = Recorder(program)
        self.rows = steps_per_frame or 256
        self.padded = padded
        self.on_overflow = on_overflow
        self._fixed = xla.jit(self._frame_fixed)
        self._variable = xla.jit(self._frame_variable)
        self._variable_logged = xla.jit(self._frame_variable_logged)
        self.log_rows = 0  # steps the logged variable frame has room for (grows as needed)

    # --- traced frame functions ------------------------------------------------------------
    def prepare(self, params, state: State) -> Frame:
        """The start of a frame: compute what every step shares.

        The neighbour list is the state's: :func:`~nauticle_jax.neighbours.update` keeps it
        valid step by step (a rebuild at every frame start cost a rebuild per frame; a
        resumed run rebuilds its list from the checkpoint's reference positions and takes
        the checkpoint's columns, so that it continues bit for bit).
        """
        prog = self.program
        frozen = prog.frozen(params)
        consts = prog.constants(params)
        presets = prog.pair_presets(params, state, frozen, consts)
        return Frame(state, frozen, consts, presets)

    def stepper(self, params, frame: Frame, differentiable: bool = False, with_rule=False):
        """``step(state, dt, write_case) -> state``: one step of the frame (traced).

        ``with_rule``: ``step(state, dt, write_case, rule_values=None) -> (state, rule)``
        with what the ``dt`` equations chose (:meth:`Program.step_with_rule`).
        """
        prog = self.program

        def step(state, dt, write_case=None, rule_values=None):
            out = prog.step_with_rule(
                params,
                state,
                dt,
                write_case,
                frozen=frame.frozen,
                constants=frame.constants,
                presets=frame.presets,
                differentiable=differentiable,
                rule_values=rule_values,
            )
            return out if with_rule else out[0]

        return step

    def overflow(self, state: State) -> tuple:
        """(neighbour list overflowed, most particle slots a step needed or None) (traced)."""
        return self._overflow(state), state.counters.get(population.NEEDED)

    def _setup(self, params, state, rows: int):
        frame = self.prepare(params, state)
        bufs = self.recorder.empty(params, frame.state, frame.frozen, rows)
        return frame, bufs

    def _frame_fixed(self, params, state, dts, active, t_end):
        prog = self.program
        frame, bufs = self._setup(params, state, dts.shape[0])
        state, frozen, step = frame.state, frame.frozen, self.stepper(params, frame)
        n_active = jnp.sum(active)

        def body(carry, x):
            state, bufs = carry
            dt, i, on = x
            last = (i == n_active - 1).astype(prog.dtype)

            def advance(operand):
                s, b = operand
                s = step(s, dt, last)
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
        return self._frame_variable_logged(params, state, t_end, rows_hint, None)[:4]

    def _frame_variable_logged(self, params, state, t_end, rows_hint, log_hint):
        """The variable-dt frame; with ``log_hint`` (an array of as many rows as steps to
        log) also every step's length, end time and dt-rule values (the 5th result)."""
        prog = self.program
        frame, bufs = self._setup(params, state, rows_hint.shape[0])
        logging = log_hint is not None
        state, frozen = frame.state, frame.frozen
        step = self.stepper(params, frame, with_rule=True)
        t_end = jnp.asarray(t_end, prog.dtype)
        log: tuple = ()
        if logging:
            n, j = log_hint.shape[0], prog.dt_equations
            log = (
                jnp.zeros((n,), prog.dtype),
                jnp.zeros((n,), prog.dtype),
                jnp.zeros((n, j), prog.dtype),
            )

        def cond(carry):
            _, _, done, count, _ = carry
            return (~done) & (count < MAX_STEPS_PER_FRAME)

        def body(carry):
            state, bufs, _, count, log = carry
            dt_cur = state.variables["dt"]
            to_next = t_end - state.time
            printing = dt_cur >= to_next - dt_cur / 1e4
            dt_use = jnp.where(printing, to_next, dt_cur)
            wc = printing.astype(prog.dtype)
            new, rule = step(state, dt_use, wc)
            new = new.replace(time=jnp.where(printing, t_end, new.time))
            bufs = self.recorder.record(bufs, params, new, frozen, wc)
            if logging:
                at = jnp.minimum(count, log[0].shape[0] - 1)
                log = (
                    log[0].at[at].set(dt_use),
                    log[1].at[at].set(new.time),
                    log[2].at[at].set(rule),
                )
            stuck = ~(dt_use > 0)
            return new, bufs, printing | stuck, count + 1, log

        state, bufs, _, count, log = jax.lax.while_loop(
            cond, body, (state, bufs, jnp.asarray(False), jnp.zeros((), jnp.int32), log)
        )
        landed = jnp.abs(state.time - t_end) <= 0
        ok = all_finite(prog, state) & landed
        state = state.replace(substeps=jnp.zeros((), jnp.int32))
        return state, bufs, ok, self._overflow(state), (log, count)

    def _overflow(self, state: State):
        if self.program.interactions is None:
            return jnp.asarray(False)
        return self.program.interactions.overflowed(state)

    # --- host side --------------------------------------------------------------------------
    def run_frame(
        self, params, state: State, t_start: float, t_end: float, record_steps: bool = False
    ) -> FrameResult:
        """Advance ``state`` from t_start to t_end (host floats) in one jitted call.

        ``record_steps`` (variable dt only) also returns every step's length, end time and
        dt-rule values as ``FrameResult.step_log`` (the same steps: one more carry).
        """
        step_log: tuple | None = None
        if self.plan.dt_mode == "fixed":
            assert self.plan.dt is not None  # a fixed-dt plan always has its step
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
            if record_steps and not self.log_rows:
                dt0 = float(state.variables["dt"])
                guess = (t_end - t_start) / dt0 if dt0 > 0 else 0.0
                self.log_rows = int(min(max(2 * guess + 16, 64), MAX_STEPS_PER_FRAME))
            while True:
                taken = 0
                if record_steps:
                    *first, (log, count) = self._variable_logged(
                        params, state, t_end, jnp.zeros(self.rows), jnp.zeros(self.log_rows)
                    )
                    out, taken = tuple(first), int(count)
                else:
                    out = self._variable(params, state, t_end, jnp.zeros(self.rows))
                counts = [int(c) for _, c in out[1]]
                if all(c <= self.rows for c in counts) and taken <= self.log_rows:
                    break
                if any(c > self.rows for c in counts):  # output buffer too small: redo
                    self.rows = max(counts) * 2
                self.log_rows = max(self.log_rows, 2 * taken)  # so may be the step log
            steps = int(out[0].step - state.step)
            if record_steps:
                step_log = tuple(np.asarray(x)[:steps] for x in log)
        new_state, bufs, finite, overflow = out
        if self.on_overflow == "raise":
            self.check(new_state, "a run")
        records = [np.asarray(buf)[: int(count)] for buf, count in bufs]
        return FrameResult(new_state, bool(finite), bool(overflow), records, steps, step_log)

    def check(self, state: State, who: str, advice: str = "raise domain.skin") -> None:
        """Host side: raise if ``state``'s frame overflowed (see :func:`check_capacity`)."""
        neighbours, needed = self.overflow(state)
        nl = state.neighbours
        check_capacity(
            who, advice, neighbours, needed, self.plan.capacity, None if nl is None else nl.capacity
        )
