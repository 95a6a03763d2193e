"""The compiled scene: pure functions built from a Plan.

``Program.init(params)`` makes the initial :class:`~nauticle_jax.state.State`;
``Program.step(params, state, dt, write_case)`` advances it by one step. Both are pure and
traceable: the SFL trees are walked once, while JAX traces them.

Fields that no equation writes are *frozen*: they are computed from ``params`` by
:meth:`Program.frozen` (once per frame, outside the time loop) instead of being carried
through the scan.
"""

from __future__ import annotations

import functools
from typing import Any, cast

import jax
import jax.numpy as jnp
import numpy as np

from sfl import SFLShapeError, Val
from sfl.errors import SFLArgumentError
from sfl.evaluator import describe_shape, evaluate_expression
from sfl.registry import Registry

from . import auxiliary, merger, pairmemory, population, splitting
from .context import SceneContext, builtin_symbols
from .errors import CaseError
from .plan import (
    EmitterPlan,
    EquationPlan,
    IntegratePlan,
    IteratePlan,
    MergerPlan,
    Plan,
    Setup,
    SinkPlan,
    SplitterPlan,
    with_shapes,
)
from .providers import providers_for
from .state import State


def position_tshape(dim: int) -> tuple[int, ...]:
    """Shape of one position: a d-vector, or a scalar in 1-D (d x 1 tensors collapse)."""
    return () if dim == 1 else (dim,)


def unconverged_key(block: str) -> str:
    """The counter of steps in which iterate block ``block`` did not converge."""
    return f"unconverged:{block}"


def _first(x):
    """First element of each particle's tensor: (N, *t) -> (N,), or () -> ()."""
    if x.ndim == 0:
        return x
    return x.reshape(x.shape[0], -1)[:, 0]


class Program:
    """Pure init/step functions for one scene (see module docstring)."""

    def __init__(
        self,
        plan: Plan,
        setup: Setup,
        registry: Registry,
        initial_values: dict[str, np.ndarray] | None = None,
        interactions_factory=None,
    ):
        self.registry = registry
        self.setup = setup
        self.plan = plan
        self.dtype = jnp.dtype(plan.dtype)
        self.initial_values = initial_values or {}
        # particle slots: the particles, or the capacity when particles come and go
        self.slot_r, self.slot_gid, self.slot_alive = population.slot_layout(
            plan, setup, self.initial_values
        )
        self.n = len(self.slot_r)
        self.trace_count = 0
        self.interactions = None
        if interactions_factory is not None:
            self.interactions = interactions_factory(plan, setup, registry, self.initial_values)
        # the other pair providers (all pairs, bonds): fixed host data, no state
        self.pair_providers = providers_for(plan, setup, self.slot_r[: plan.n])
        self._file_data = self._read_field_files()
        # the initial neighbour list is allocated (host side, at compile-time evaluation) only
        # where an initial value sums over neighbours, or when a state is first asked for
        shapes = jax.eval_shape(self._init_all, self.default_params(), jax.random.key(0))
        fshapes = {k: v.shape[1:] for k, v in shapes[0].items()}
        vshapes = {k: v.shape for k, v in shapes[1].items()}
        self.plan = with_shapes(plan, fshapes, vshapes)
        self.auxiliary = auxiliary.prepare(self.plan, setup)  # tables and grids, fitted
        written = set(self.plan.carried_fields)
        self.carried = tuple(f.name for f in self.plan.fields if f.name in written)
        if self.n:
            self.carried = (("r",) if self.plan.r_assigned else ()) + self.carried
        if self.plan.population:
            self.carried += population.IDENTITY_FIELDS
        if self.plan.periodic_jump:
            if not self.n:
                raise CaseError("periodic_jump counts wraps of particles, but the scene has none")
            self.carried += ("periodic_jump",)
        self.frozen_names = tuple(k for k in fshapes if k not in self.carried)

    # --- parameters and constants ----------------------------------------------------------
    def default_params(self) -> dict[str, jax.Array]:
        """The scene's parameter leaves at their file values, as arrays of the scene dtype."""
        return {k: jnp.asarray(v, self.dtype) for k, v in self.setup.params.items()}

    def constants(self, params: dict[str, Any]) -> dict[str, Val]:
        """Every constant's value: static (NumPy), parameter leaf, or derived (traced)."""
        plan = self.plan
        missing = set(plan.param_names) - set(params)
        if missing:
            raise CaseError(
                f"params lacks {sorted(missing)}; pass the dict from scene.params "
                "(with values changed, not keys removed)"
            )
        extra = set(params) - set(plan.param_names)
        if extra:
            from .errors import StaticParameterError

            static = sorted(extra & set(plan.static_constants))
            if static:
                raise StaticParameterError(
                    f"constant(s) {static} decide shapes or step counts (domain, grid, output "
                    "schedule, a fixed dt or a kernel), so they are not parameters: they cannot "
                    "be swept or differentiated; change them for a whole run with --set"
                )
            raise CaseError(
                f"params has unknown entries {sorted(extra)}; parameters are "
                f"{list(plan.param_names)}"
            )
        out: dict[str, Val] = {}
        ctx = SceneContext(
            self.registry,
            self.dtype,
            None,
            fields={},
            variables={},
            history={},
            constants=out,
            builtins={},
        )
        for name in plan.constants:
            if name in plan.static_constants:
                out[name] = Val(np.asarray(self.setup.static_values[name], self.dtype))
            elif name in plan.param_names:
                out[name] = Val(jnp.asarray(params[name], self.dtype))
            else:
                text = self.setup.constant_exprs[name]
                out[name] = evaluate_expression(text.expr, ctx, where=text.at.describe())
        return out

    # --- initial state ---------------------------------------------------------------------
    def _read_field_files(self) -> dict[str, np.ndarray]:
        out = {}
        for name, path in self.setup.field_files.items():
            try:
                out[name] = np.loadtxt(path, ndmin=2, dtype=np.float64)
            except ValueError as err:
                raise self.setup.field_exprs[name].at.error(
                    f"field '{name}': '{path.name}' is not a table of numbers: {err}"
                ) from None
        return out

    def _builtins(self, state: State | None = None, write_case=None) -> dict[str, Val]:
        return builtin_symbols(
            self.n,
            self.plan.dim,
            self.dtype,
            self.slot_gid,
            alive=None if state is None else state.alive,
            write_case=jnp.zeros((), self.dtype) if write_case is None else write_case,
            substeps=None if state is None else state.substeps,
            all_steps=None if state is None else state.step,
        )

    @functools.cached_property
    def _initial_values(self):
        """:meth:`_init_all` as one jitted program: one compilation (or one read of the
        persistent cache) instead of an eager dispatch of every operation of every initial
        value, which cost most of a scene's loading."""
        return jax.jit(self._init_all)

    def _init_all(self, params, key):
        """All initial field and variable values: ({field: (N, *t)}, {variable: t})."""
        plan, setup = self.plan, self.setup
        consts = self.constants(params)
        fields: dict[str, jax.Array] = {}
        variables: dict[str, jax.Array] = {}
        if self.n:
            r = self.slot_r
            fields["r"] = jnp.asarray(r[:, 0] if plan.dim == 1 else r, self.dtype)
            if plan.population:  # identities: -1 in free slots
                ids = np.where(self.slot_alive, np.arange(self.n), -1)
                fields["id"] = jnp.asarray(ids, self.dtype)
                fields["gid"] = jnp.asarray(self.slot_gid, self.dtype)
            if plan.periodic_jump:  # wraps across periodic boundaries, per axis
                fields["periodic_jump"] = jnp.zeros_like(fields["r"])
        alive0 = None if self.slot_alive is None else jnp.asarray(self.slot_alive)
        ctx = SceneContext(
            self.registry,
            self.dtype,
            self.n or None,
            fields=fields,
            variables=variables,
            history={},
            constants=consts,
            builtins=self._builtins(),
            key=jax.random.fold_in(key, 1),
            alive=alive0,
            providers=self.pair_providers,
        )
        if self.interactions is not None:  # initial values may sum over neighbours too
            ctx.interactions = self.interactions.initial_context(fields["r"])
        for name, text in setup.variable_exprs.items():
            ctx.per_particle = False
            val = evaluate_expression(text.expr, ctx, where=text.at.describe())
            if val.per_particle:
                raise text.at.error(
                    f"variable '{name}' gets a value per particle; variables are "
                    "global (declare it under fields, or reduce with fmax/fsum)"
                )
            variables[name] = jnp.asarray(self.initial_values.get(name, val.data), self.dtype)
        for name, text in setup.field_exprs.items():
            ctx.per_particle = True
            val = evaluate_expression(text.expr, ctx, where=text.at.describe())
            computed = jnp.asarray(ctx.per_particle_data(val), self.dtype)
            given = None
            if name in self.initial_values:
                given = jnp.asarray(self.initial_values[name], self.dtype)
            elif name in self._file_data:
                table = self._file_data[name]
                numel = int(np.prod(val.tshape))
                if table.shape != (plan.n, numel):
                    raise text.at.error(
                        f"field '{name}': '{setup.field_files[name].name}' holds "
                        f"{table.shape[0]} rows of {table.shape[1]} numbers; expected {plan.n} "
                        f"rows (one per particle) of {numel} (the shape of its value, "
                        f"{describe_shape(val.tshape)})"
                    )
                given = jnp.asarray(table.reshape((plan.n,) + val.tshape), self.dtype)
            if given is not None:  # the particles' values; free slots keep the computed ones
                computed = (
                    given if given.shape[0] == self.n else computed.at[: given.shape[0]].set(given)
                )
            fields[name] = computed
        return fields, variables

    def init(
        self, params: dict[str, Any] | None = None, key: jax.Array | None = None, neighbours=None
    ) -> State:
        """The initial state (carried fields only; see :meth:`frozen` for the others).

        ``neighbours`` gives a ready neighbour list instead of allocating one on the host
        (so that ``init`` can be vmapped over ``params``: positions never depend on them).
        """
        params = self.default_params() if params is None else params
        key = jax.random.key(self.plan.seed) if key is None else key
        fields, variables = self._initial_values(params, key)
        carried = {k: fields[k] for k in self.carried}
        history = {}
        for name in self.plan.history:
            history[name] = fields[name] if name in fields else variables[name]
            if name in fields and name not in carried:
                raise CaseError(
                    f"'{name}' is read before its last assignment, but no equation assigns it"
                )
        alive = None
        if self.slot_alive is not None:
            alive = jnp.asarray(self.slot_alive)
        elif (
            self.plan.domain is not None
            and "cutoff" in self.plan.domain.boundary
            and self.plan.r_assigned
        ):  # particles can leave only if they move
            alive = jnp.ones((self.n,), bool)
        counters = {unconverged_key(b.name): jnp.zeros((), jnp.int32) for b in self.plan.iterations}
        counters.update(population.initial_counters(self.plan))
        counters.update(merger.initial_counters(self.plan))
        state = State(
            fields=carried,
            variables=variables,
            history=history,
            time=jnp.zeros((), self.dtype),
            step=jnp.zeros((), jnp.int32),
            substeps=jnp.zeros((), jnp.int32),
            key=jax.random.fold_in(key, 2) if self.plan.random else None,
            alive=alive,
            counters=counters,
        )
        if neighbours is not None:
            state = state.replace(neighbours=neighbours)
            return state.replace(pairs=pairmemory.initial(self.plan, state, self.dtype))
        return self.with_neighbours(params, state)

    def with_neighbours(self, params, state: State) -> State:
        """``state`` (without a list) with its neighbour list allocated on the host, where the
        scene has one, and fresh per-pair memories."""
        if self.interactions is not None:
            state = self.interactions.attach(state, self.all_fields(params, state))
        return state.replace(pairs=pairmemory.initial(self.plan, state, self.dtype))

    def adopt(self, state: State, params) -> State:
        """``state`` of the same scene with fewer particle slots, moved into this program's
        slots (the extra slots free; host side, e.g. after a run outgrew its capacity)."""
        if state.alive is None:  # only scenes with particle slots (sinks, emitters) have a mask
            raise CaseError("cannot move particle slots: the state has no alive mask")
        old = state.alive.shape[0]
        extra = self.n - old
        if extra < 0:
            raise CaseError(f"cannot move {old} particle slots into {self.n}")

        def pad(x, fill=0):
            x = jnp.asarray(x)
            return jnp.concatenate([x, jnp.full((extra,) + x.shape[1:], fill, x.dtype)])

        fields = {k: pad(v, -1 if k == "id" else 0) for k, v in state.fields.items()}
        if "r" in fields:  # free slots are parked like the initial ones
            fields["r"] = (
                fields["r"]
                .at[old:]
                .set(
                    jnp.asarray(
                        self.slot_r[old:, 0] if self.plan.dim == 1 else self.slot_r[old:],
                        self.dtype,
                    )
                )
            )
        history = {k: pad(v) if k in state.fields else v for k, v in state.history.items()}
        new = state.replace(
            fields=fields, history=history, alive=pad(state.alive, False), neighbours=None
        )
        if self.interactions is not None:
            new = self.interactions.attach(new, self.all_fields(params, new))
        return new

    def frozen(self, params: dict[str, Any]) -> dict[str, jax.Array]:
        """Fields no equation writes (``r`` too if it never moves), computed from ``params``."""
        if not self.frozen_names:
            return {}
        fields, _ = self._initial_values(params, jax.random.key(self.plan.seed))
        return {k: fields[k] for k in self.frozen_names}

    def all_fields(self, params, state: State, frozen=None) -> dict[str, jax.Array]:
        """Frozen and carried fields together."""
        frozen = self.frozen(params) if frozen is None else frozen
        return {**frozen, **state.fields}

    # --- one step ---------------------------------------------------------------------------
    def target_shape(self, name: str, target: str) -> tuple[int, ...]:
        """The tensor shape of an assigned symbol."""
        if target == "position":
            # dim is None in a scene without particles: 'r' then has the shape (None,), which
            # no value matches (the caller reports the mismatch)
            return position_tshape(cast(int, self.plan.dim))
        spec = self.plan.variable(name) if target == "variable" else self.plan.field(name)
        if spec is None:  # make_plan's check_target gives these targets to declared names only
            raise KeyError(f"'{name}' is not a {target} of this scene")
        return spec.tshape

    def context(
        self,
        params,
        state: State,
        *,
        frozen=None,
        constants=None,
        write_case=None,
        key=None,
        presets=None,
        pairs: bool = True,
    ) -> SceneContext:
        """The evaluation context of ``state``: every field (frozen ones from ``params``),
        variables, history, constants, built-ins, the alive mask, the counters and (with
        ``pairs``, when the scene has neighbours) the step's pair context."""
        consts = self.constants(params) if constants is None else constants
        frozen = self.frozen(params) if frozen is None else frozen
        fields = {**frozen, **state.fields}
        ctx = SceneContext(
            self.registry,
            self.dtype,
            self.n or None,
            fields=fields,
            variables=dict(state.variables),
            history=dict(state.history),
            constants=consts,
            builtins=self._builtins(state, write_case),
            key=key,
            alive=state.alive,
            symmetric={f.name: f.symmetric for f in self.plan.fields},
            providers=self.pair_providers,
        )
        ctx.state, ctx.write_case = state, write_case
        ctx.counters = dict(state.counters)
        if pairs and self.interactions is not None:
            ctx.interactions = self.interactions.begin(state, fields, presets)
            if state.pairs:  # contact laws with a per-pair history (nauticle_jax.pairmemory)
                ctx.pair_memory = pairmemory.Book(state.pairs)
        return ctx

    def pair_presets(self, params, state: State, frozen=None, constants=None):
        """Pair data valid for a whole frame (particles that never move), or None."""
        if self.interactions is None or self.plan.r_assigned:
            return None
        ctx = self.context(params, state, frozen=frozen, constants=constants, pairs=False)
        ctx.per_particle = True
        fields = ctx.fields
        changing = set(self.carried) | {v.name for v in self.plan.variables}
        return self.interactions.frame_presets(
            state, fields, lambda expr: evaluate_expression(expr, ctx), changing
        )

    def equations(
        self,
        params,
        state: State,
        frozen=None,
        write_case=None,
        constants=None,
        presets=None,
        differentiable: bool = False,
    ) -> State:
        """One step's blocks in the Plan's order: the ``integrate`` block (if any), then each
        equation and iterate block of ``equations``.

        Equations are Jacobi within (the right-hand side sees the values before the
        assignment) and Gauss-Seidel across (later equations see earlier results).
        ``differentiable`` runs iterate blocks as a fixed-length masked scan (reverse mode
        goes through it) instead of a while loop.
        """
        return self.equations_with_rule(
            params, state, frozen, write_case, constants, presets, differentiable
        )[0]

    @property
    def dt_equations(self) -> int:
        """How many equations assign ``dt`` (the scene's time-step rule; 0 with a fixed dt)."""
        return sum(isinstance(b, EquationPlan) and b.lhs == "dt" for b in self.plan.schedule)

    def equations_with_rule(
        self,
        params,
        state: State,
        frozen=None,
        write_case=None,
        constants=None,
        presets=None,
        differentiable: bool = False,
        rule_values=None,
    ) -> tuple[State, jax.Array]:
        """:meth:`equations`, and the value ``dt`` had after each of the scene's ``dt``
        equations (a ``(dt_equations,)`` array: what the time-step rule chose this step).

        With ``rule_values`` (such an array, recorded by an earlier run) the ``dt``
        equations are not evaluated: the j-th one sets ``dt`` to ``rule_values[j]``, so a
        replay of recorded steps holds the rule fixed (:mod:`nauticle_jax.schedule`).
        """
        self.trace_count += 1
        plan = self.plan
        key = step_key = None
        if state.key is not None:
            key, step_key = jax.random.split(state.key)
        ctx = self.context(
            params,
            state,
            frozen=frozen,
            constants=constants,
            write_case=write_case,
            key=step_key,
            presets=presets,
        )
        fields = ctx.fields
        rule: list[jax.Array] = []
        for block in plan.schedule:
            if isinstance(block, SinkPlan):
                population.sink(self, ctx, block)
            elif isinstance(block, EmitterPlan):
                population.emitter(self, ctx, block)
            elif isinstance(block, SplitterPlan):
                splitting.split(self, ctx, block)
            elif isinstance(block, MergerPlan):
                merger.merge(self, ctx, block)
            elif isinstance(block, auxiliary.TimeSeriesPlan):
                auxiliary.apply_time_series(self, ctx, block)
            elif isinstance(block, auxiliary.BackgroundPlan):
                auxiliary.apply_background(self, ctx, block)
            elif isinstance(block, IntegratePlan):
                self._integrate(ctx, block)
            elif isinstance(block, IteratePlan):
                self._iterate(ctx, block, differentiable)
            elif isinstance(block, EquationPlan) and block.lhs == "dt" and rule_values is not None:
                value = jnp.asarray(rule_values, self.dtype)[len(rule)]
                self._assign(ctx, "dt", block.target, value)
            else:
                self._solve(ctx, (block,))
            if isinstance(block, EquationPlan) and block.lhs == "dt":
                rule.append(ctx.variables["dt"])
        nbrs = state.neighbours
        if self.interactions is not None:
            nbrs = self.interactions.finish(ctx.interactions)
        new = state.replace(
            fields={k: fields[k] for k in state.fields},
            variables=ctx.variables,
            history=ctx.history,
            key=key if key is not None else state.key,
            alive=ctx.alive(),
            neighbours=nbrs,
            counters=ctx.counters,
            pairs=state.pairs if ctx.pair_memory is None else ctx.pair_memory.result(),
        )
        values = jnp.stack(rule) if rule else jnp.zeros((0,), self.dtype)
        return new, values

    def set_alive(self, ctx, alive) -> None:
        """Population blocks changed the alive mask: update the context and the neighbours."""
        ctx._alive = alive
        ctx.builtins = self._builtins(ctx.state.replace(alive=alive), ctx.write_case)
        if ctx.interactions is not None:  # positions of new particles: they join the list
            assert self.interactions is not None  # ctx.interactions comes from self.interactions
            ctx.interactions = self.interactions.after_assign(
                ctx.interactions, "r", ctx.fields, alive, placing=True
            )

    def value_of(self, ctx, name: str, target: str, expr, where: str):
        """Evaluate ``expr`` as the new value of ``name``: shape-checked, particle-broadcast."""
        per_particle = target != "variable"
        ctx.per_particle = per_particle
        val = evaluate_expression(expr, ctx, where=where)
        want = self.target_shape(name, target)
        if val.tshape != want:
            raise SFLShapeError.covering(
                expr,
                f"this gives {describe_shape(val.tshape)}, but '{name}' is {describe_shape(want)}",
                where,
            )
        if per_particle:
            return jnp.asarray(ctx.per_particle_data(val), self.dtype)
        if val.per_particle:
            raise SFLArgumentError.covering(
                expr,
                f"'{name}' is a variable (one value), but this gives a value per particle; "
                "reduce it with fmin, fmax, fsum or fmean",
                where,
            )
        return jnp.asarray(val.data, self.dtype)

    def _condition(self, ctx, eq):
        """The mask of an equation's condition: (N,) or () bool."""
        cval = evaluate_expression(eq.condition, ctx, where=eq.where + " condition")
        if cval.tshape != ():
            raise SFLShapeError.covering(
                eq.condition,
                f"a condition must be a scalar (true where non-zero), but this gives "
                f"{describe_shape(cval.tshape)}",
                eq.where + " condition",
            )
        if eq.target == "variable" and cval.per_particle:
            raise SFLArgumentError(
                "the condition of a variable equation must be one value, not one per particle",
                eq.condition.text,
                0,
                len(eq.condition.text),
                where=eq.where,
            )
        return _first(jnp.asarray(cval.data)) != 0

    def _assign(self, ctx, name: str, target: str, new, mask=None) -> None:
        """Store a new value (masked), keep history, restrict positions, tell the neighbours."""
        per_particle = target != "variable"
        old = ctx.fields[name] if per_particle else ctx.variables[name]
        alive = ctx.alive()
        if per_particle and alive is not None:
            mask = alive if mask is None else (mask & alive)
        if mask is not None:
            m = mask.reshape(mask.shape + (1,) * (new.ndim - mask.ndim))
            new = jnp.where(m, new, old)
        if name in ctx.history:
            if mask is not None:
                m = mask.reshape(mask.shape + (1,) * (old.ndim - mask.ndim))
                ctx.history[name] = jnp.where(m, old, ctx.history[name])
            else:
                ctx.history[name] = old
        if target == "position":
            new, alive, jumps = self._restrict(new, alive)
            if "periodic_jump" in ctx.fields:
                ctx.fields["periodic_jump"] = ctx.fields["periodic_jump"] + jumps
            ctx._alive = alive
            ctx.builtins = self._builtins(ctx.state.replace(alive=alive), ctx.write_case)
            if "id" in ctx.fields and alive is not None:  # slots freed by a cutoff wall
                ctx.fields["id"] = jnp.where(alive, ctx.fields["id"], -1)
        if per_particle:
            ctx.fields[name] = new
        else:
            ctx.variables[name] = new
        if ctx.interactions is not None:
            assert self.interactions is not None  # ctx.interactions comes from self.interactions
            ctx.interactions = self.interactions.after_assign(
                ctx.interactions, name, ctx.fields, ctx.alive()
            )

    def _solve(self, ctx, equations) -> None:
        """Solve a list of equations in order."""
        for eq in equations:
            ctx.side_writes.clear()
            new = self.value_of(ctx, eq.lhs, eq.target, eq.rhs, eq.where)
            writes = dict(ctx.side_writes)  # the condition's operators write nothing
            mask = self._condition(ctx, eq) if eq.condition is not None else None
            self._assign(ctx, eq.lhs, eq.target, new, mask)
            for name, value in writes.items():  # e.g. collision_handler's radii
                self._assign(ctx, name, "field", jnp.asarray(value, self.dtype))
            ctx.side_writes.clear()

    def _iterate(self, ctx, block: IteratePlan, differentiable: bool) -> None:
        """Repeat ``block.body`` until ``block.until`` holds or ``max_iterations`` passes ran.

        Forward runs use ``lax.while_loop``; ``differentiable`` uses a ``lax.scan`` of
        ``max_iterations`` passes whose updates are masked once the condition held (the
        same values, and reverse mode goes through it). A step whose condition never held
        adds one to the counter ``unconverged:NAME``.
        """
        f_names = [n for n in block.writes if n in ctx.fields]
        v_names = [n for n in block.writes if n in ctx.variables]
        h_names = [n for n in block.writes if n in ctx.history]
        pc = ctx.interactions
        cached = None if pc is None else pc.snapshot()

        def save():
            return (
                {n: ctx.fields[n] for n in f_names},
                {n: ctx.variables[n] for n in v_names},
                {n: ctx.history[n] for n in h_names},
            )

        def load(values):
            f, v, h = values
            ctx.fields.update(f)
            ctx.variables.update(v)
            ctx.history.update(h)
            if pc is not None:
                pc.restore(cached)
                for name in block.writes:  # cached pair terms of the old values are stale
                    pc.assigned(name, ctx.fields, ctx.alive())

        def one_pass(values):
            load(values)
            self._solve(ctx, block.body)
            return save(), self._until(ctx, block)

        start = save()
        false = jnp.zeros((), bool)
        book = ctx.pair_memory
        if book is not None:  # a per-pair history written in a loop body would leak
            book.locked = block.name
        if differentiable:

            def scan_body(carry, _):
                values, count, done = carry
                new, ok = one_pass(values)
                values = jax.tree_util.tree_map(lambda a, b: jnp.where(done, a, b), values, new)
                return (values, count + (~done).astype(jnp.int32), done | ok), None

            (values, count, done), _ = jax.lax.scan(
                scan_body,
                (start, jnp.zeros((), jnp.int32), false),
                None,
                length=block.max_iterations,
            )
        else:

            def cond(carry):
                _, count, done = carry
                return (~done) & (count < block.max_iterations)

            def loop_body(carry):
                values, count, _ = carry
                new, ok = one_pass(values)
                return new, count + 1, ok

            values, count, done = jax.lax.while_loop(
                cond, loop_body, (start, jnp.zeros((), jnp.int32), false)
            )
        if book is not None:
            book.locked = None
        load(values)
        key = unconverged_key(block.name)
        ctx.counters[key] = ctx.counters[key] + (~done).astype(jnp.int32)

    def _until(self, ctx, block: IteratePlan):
        """The stopping condition of an iterate block: one bool for the whole scene."""
        ctx.per_particle = False
        val = evaluate_expression(block.until, ctx, where=block.where)
        expr = block.until
        if val.tshape != () or val.per_particle:
            what = "a value per particle" if val.per_particle else describe_shape(val.tshape)
            raise SFLShapeError.covering(
                expr,
                f"the 'until' condition of an iterate block must be one value (true or false) "
                f"for the whole scene, but this gives {what}",
                block.where,
                hint="reduce it over the particles, e.g. lt(fmax(abs(h - h_prev)), 1e-10)",
            )
        return jnp.asarray(val.data).reshape(-1)[0] != 0

    def _integrate(self, ctx, block) -> None:
        """Advance the ``integrate`` block's targets by one explicit Runge-Kutta step.

        Stage s sets every target to ``y0 + dt * sum_j a[s][j] k_j`` (and the clock to
        ``t0 + c[s] dt``), solves the stage equations, then evaluates every rate (Jacobi:
        all rates from the same stage values). The result is ``y0 + dt * sum_s b[s] k_s``.
        """
        a, b, c = block.tableau
        dt = ctx.variables["dt"]
        y0 = {
            r.name: (ctx.fields[r.name] if r.target != "variable" else ctx.variables[r.name])
            for r in block.rates
        }
        t0 = ctx.variables[block.time] if block.time else None
        jumps0 = ctx.fields.get("periodic_jump")  # stage positions must not count wraps
        ks: list[dict[str, Any]] = []
        for s in range(len(b)):
            if s > 0:
                for r in block.rates:
                    inc = sum(a[s][j] * ks[j][r.name] for j in range(s) if a[s][j] != 0)
                    stage = y0[r.name] + dt * inc if not isinstance(inc, int) else y0[r.name]
                    self._assign(ctx, r.name, r.target, stage)
            if block.time:
                ctx.variables[block.time] = t0 + c[s] * dt
            self._solve(ctx, block.stage)
            ks.append(
                {r.name: self.value_of(ctx, r.name, r.target, r.rate, r.where) for r in block.rates}
            )
        if jumps0 is not None:
            ctx.fields["periodic_jump"] = jumps0
        for r in block.rates:
            total = sum(b[s] * ks[s][r.name] for s in range(len(b)) if b[s] != 0)
            self._assign(ctx, r.name, r.target, y0[r.name] + dt * total)
        if block.time:
            ctx.variables[block.time] = t0 + dt

    def _restrict(self, r, alive):
        """Keep positions inside the domain after ``r`` is assigned (wrap, reflect, cut off)."""
        domain = self.plan.domain
        if domain is None or (alive is None and all(k == "cutoff" for k in domain.boundary)):
            return r, alive, jnp.zeros_like(r)
        r2 = r[:, None] if self.plan.dim == 1 else r
        r2, alive2, jumps = domain.wrap(r2, alive)
        jumps = jumps.astype(r.dtype)
        if self.plan.dim == 1:
            r2, jumps = r2[:, 0], jumps[:, 0]
        return r2, (alive2 if alive is not None else None), jumps

    def step(
        self,
        params,
        state: State,
        dt=None,
        write_case=None,
        frozen=None,
        constants=None,
        presets=None,
        differentiable: bool = False,
    ) -> State:
        """One time step of length ``dt`` (default: the state's ``dt``).

        ``dt`` overrides the step length for this step only (the run loop shortens the last
        step of a frame this way): unless the equations assign ``dt``, the state's ``dt`` is
        restored afterwards, as in the original.
        """
        return self.step_with_rule(
            params, state, dt, write_case, frozen, constants, presets, differentiable
        )[0]

    def step_with_rule(
        self,
        params,
        state: State,
        dt=None,
        write_case=None,
        frozen=None,
        constants=None,
        presets=None,
        differentiable: bool = False,
        rule_values=None,
    ) -> tuple[State, jax.Array]:
        """:meth:`step`, and what the time-step rule chose (see :meth:`equations_with_rule`,
        which also says what ``rule_values`` does)."""
        dt_cur = state.variables["dt"]
        dt_use = dt_cur if dt is None else jnp.asarray(dt, self.dtype)
        wc = jnp.zeros((), self.dtype) if write_case is None else write_case
        state = state.replace(variables={**state.variables, "dt": dt_use})
        new, rule = self.equations_with_rule(
            params,
            state,
            frozen=frozen,
            write_case=wc,
            constants=constants,
            presets=presets,
            differentiable=differentiable,
            rule_values=rule_values,
        )
        dt_after = new.variables["dt"]
        if self.plan.dt_mode == "fixed":
            dt_after = dt_cur
        else:
            dt_after = (
                jnp.where(dt_after == dt_use, dt_cur, dt_after) if dt is not None else dt_after
            )
        new = new.replace(
            variables={**new.variables, "dt": dt_after},
            time=state.time + dt_use,
            step=state.step + 1,
            substeps=state.substeps + 1,
        )
        return new, rule
