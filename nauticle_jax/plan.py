"""The Plan: what a scene needs, decided before anything is traced (DESIGN "What the Plan decides").

:func:`make_plan` reads a :class:`~nauticle_jax.case.Case` and returns

* a :class:`Plan` — static, hashable configuration: which fields and variables exist and
  which are written, which need a one-level history, whether neighbours are needed, whether
  ``r`` moves, fixed or variable ``dt``, the output schedule, which constants are static;
* a :class:`Setup` — host data decided by the static part: particle positions, grid ids,
  field values read from files, static constant values, the initial ``params``.

Constants are split three ways: *static* (they decide shapes, step counts or kernels:
referenced by the domain, grids, parameter space, a fixed ``dt`` or an argument that must
be known before the run), *parameters* (array leaves in ``params``: differentiable and
sweepable) and *derived* (computed inside the step from parameters, so gradients flow
through them).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from operators.requirements import Bonds
from sfl import Expression, parse
from sfl.ast import Name
from sfl.errors import SFLArgumentError, SFLError, UnknownSymbolError, did_you_mean
from sfl.registry import Registry

from . import generation
from .analysis import PairNeed
from .analysis import analyse as analyse_expression
from .auxiliary import BackgroundPlan, TimeSeriesPlan, read_background, read_time_series
from .case import (
    BUILTIN_SYMBOLS,
    Case,
    Definition,
    DomainDecl,
    IterateDecl,
    Located,
    SplitterDecl,
    Text,
)
from .domain import BOUNDARY_KINDS, Domain
from .hostcontext import HostContext, unit_vectors

DEFAULT_DT = "0.001"  # the original adds dt = 0.001 when a scene does not declare it


@dataclass(frozen=True)
class FieldPlan:
    """A field: tensor shape per particle, flags, and how the loop uses it."""

    name: str
    tshape: tuple[int, ...]
    symmetric: bool
    printable: bool
    written: bool
    read: bool
    history: bool
    from_file: bool


@dataclass(frozen=True)
class VariablePlan:
    """A global variable: tensor shape and how the loop uses it."""

    name: str
    tshape: tuple[int, ...]
    written: bool
    history: bool


@dataclass(frozen=True)
class EquationPlan:
    """One equation: what it assigns and what it needs."""

    name: str
    lhs: str
    target: str  # "field" | "variable" | "position"
    rhs: Expression
    condition: Expression | None
    where: str  # location for error messages
    needs_neighbours: bool  # sums over cell-list neighbours (the other pair kinds need no list)


@dataclass(frozen=True)
class IteratePlan:
    """An iterate block: ``body`` repeated (at least once, at most ``max_iterations`` times
    per step) until ``until`` holds; ``writes`` are the symbols the body assigns."""

    name: str
    max_iterations: int
    until: Expression
    body: tuple[EquationPlan, ...]
    writes: tuple[str, ...]
    where: str
    needs_neighbours: bool


@dataclass(frozen=True)
class SinkPlan:
    """A population block: particles where ``condition`` holds are removed (features §3.7)."""

    condition: Expression
    where: str


@dataclass(frozen=True)
class EmitterPlan:
    """A population block: where ``condition`` holds, ``count`` particles appear at the nodes
    of emitter ``index`` (``Setup.emitter_points[index]``), with fields from ``initializer``."""

    index: int
    count: int
    condition: Expression
    initializer: tuple[tuple[str, Expression, str], ...]  # (field, value, where)
    where: str


@dataclass(frozen=True)
class SplitterPlan:
    """A population block (features §5.1-5.2): where ``condition`` holds, a particle splits
    into a ring of daughters. ``daughters`` is known before the run (it bounds the slots a
    split takes); the other values are per-particle expressions."""

    daughters: int
    condition: Expression
    smoothing_ratio: Expression
    separation_parameter: Expression
    parent: Expression
    rotation: Expression
    radius_field: str
    mass_field: str
    passive: str | None
    active: str | None
    where: str

    def expressions(self):
        """(key, expression) of the per-particle values, in evaluation order."""
        return (
            ("condition", self.condition),
            ("smoothing_ratio", self.smoothing_ratio),
            ("separation_parameter", self.separation_parameter),
            ("parent", self.parent),
            ("rotation", self.rotation),
        )


@dataclass(frozen=True)
class MergerPlan:
    """A population block (features §5.3-5.4): where ``condition`` holds, a particle merges
    with its two nearest eligible neighbours into two (``pairwise``: with one, into one)."""

    condition: Expression
    neighbor_condition: Expression
    max_neighbor_distance: Expression
    radius_field: str
    mass_field: str
    velocity_field: str
    pairwise: bool
    where: str
    search_radius: Text | None = None  # a global expression: how far partners are searched

    def expressions(self):
        """(key, expression) of the per-particle values, in evaluation order."""
        return (
            ("condition", self.condition),
            ("neighbor_condition", self.neighbor_condition),
            ("max_neighbor_distance", self.max_neighbor_distance),
        )


@dataclass(frozen=True)
class RatePlan:
    """One rate equation d(target)/dt = rate of an ``integrate`` block."""

    name: str
    target: str  # "field" | "variable" | "position"
    rate: Expression
    where: str
    needs_neighbours: bool


@dataclass(frozen=True)
class IntegratePlan:
    """A Runge-Kutta block: ``tableau`` = (a rows, b weights, c nodes)."""

    scheme: str
    time: str | None
    stage: tuple[EquationPlan, ...]
    rates: tuple[RatePlan, ...]
    tableau: tuple


# Butcher tableaus (a, b, c) of the explicit schemes an ``integrate`` block offers.
TABLEAUS = {
    "euler": (((),), (1.0,), (0.0,)),
    "rk2": (((), (0.5,)), (0.0, 1.0), (0.0, 0.5)),  # explicit midpoint
    "heun": (((), (1.0,)), (0.5, 0.5), (0.0, 1.0)),
    "rk4": (
        ((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
        (1 / 6, 1 / 3, 1 / 3, 1 / 6),
        (0.0, 0.5, 0.5, 1.0),
    ),
}


def _plan_integrate(decl, plan_equation, analyse, check_target, written, var_names):
    """Validate an ``integrate`` block and plan its stage equations and rates."""
    stage = []
    for eq in decl.stage:
        ep = plan_equation(eq)
        if ep.lhs == "dt":
            raise eq.at.error(
                "a stage equation cannot assign dt: the step length is fixed "
                "while the stages of one step are evaluated"
            )
        stage.append(ep)
    if decl.time is not None:
        if decl.time not in var_names:
            raise decl.at.error(
                f"integrate.time names '{decl.time}', which is not a variable"
                f"{did_you_mean(decl.time, var_names)}",
                hint="declare the clock under variables, e.g. '- T: 0'",
            )
        if decl.time in written:
            raise decl.at.error(
                f"'{decl.time}' is the integrator's clock (integrate.time) but an "
                "equation also assigns it; remove that equation"
            )
    rates = []
    for r in decl.rates:
        where = r.at.describe()
        try:
            target = check_target(r.name, r.rate.text, (0, 0), where)
        except SFLArgumentError as err:
            raise r.at.error(f"rate of {err.message}", err.hint) from None
        if r.name == decl.time or r.name == "dt":
            raise r.at.error(f"'{r.name}' cannot have a rate here")
        nbrs = analyse(r.rate.expr, where)
        rates.append(RatePlan(r.name, target, r.rate.expr, where, nbrs))
        written.add(r.name)
    if decl.time is not None:
        written.add(decl.time)
    return IntegratePlan(decl.scheme, decl.time, tuple(stage), tuple(rates), TABLEAUS[decl.scheme])


def _plan_iterate(decl: IterateDecl, plan_equation, analyse, registry: Registry) -> IteratePlan:
    """Validate an iterate block and plan its equations and its stopping condition."""
    body = []
    for eq in decl.equations:
        ep = plan_equation(eq)
        if ep.lhs in ("r", "dt"):
            what = "move the particles (assign r)" if ep.lhs == "r" else "assign dt"
            raise eq.at.error(
                f"an equation inside an iterate block cannot {what}: the "
                "iteration solves for values within one step",
                hint="move this equation out of the iterate block",
            )
        for expr in (ep.rhs, ep.condition):
            if expr is not None and analyse_expression(expr, registry).random:
                raise eq.at.error(
                    "an iterate block cannot draw random numbers (each pass "
                    "would draw the same ones)",
                    hint="draw them in an equation before the block",
                )
        body.append(ep)
    nbrs = analyse(decl.until.expr, decl.until.at.describe())
    writes = tuple(dict.fromkeys(e.lhs for e in body))
    return IteratePlan(
        decl.name,
        decl.max_iterations,
        decl.until.expr,
        tuple(body),
        writes,
        decl.until.at.describe(),
        nbrs or any(e.needs_neighbours for e in body),
    )


@dataclass(frozen=True)
class OutputPlan:
    """One ``output:`` text series."""

    data: Expression
    time: Expression
    condition: Expression
    file: str
    where: str


@dataclass(frozen=True)
class InvariantPlan:
    """One ``invariant:`` block: a condition checked after every frame (see runner)."""

    name: str
    condition: Expression
    where: str


@dataclass(frozen=True)
class Plan:
    """Static configuration of a compiled scene (hashable; nothing here is traced)."""

    dim: int | None
    n: int
    dtype: str
    domain: Domain | None
    cell_size: tuple[float, ...] | None
    constants: tuple[str, ...]
    static_constants: tuple[str, ...]
    param_names: tuple[str, ...]
    derived_constants: tuple[str, ...]
    fields: tuple[FieldPlan, ...]
    variables: tuple[VariablePlan, ...]
    equations: tuple[EquationPlan, ...]
    dt_mode: str  # "fixed" | "variable"
    dt: float | None  # the fixed step (None when equations assign dt)
    history: tuple[str, ...]
    random: bool
    needs_neighbours: bool
    r_assigned: bool
    kernels: tuple[str, ...]
    simulated_time: float
    print_interval: float
    file_start: int
    file_name_digits: int
    output_format: str  # "ascii" | "binary"
    seed: int
    run_condition: Expression | None
    outputs: tuple[OutputPlan, ...]
    integrate: IntegratePlan | None = None
    # The step as blocks, in order: population blocks (sinks, then emitters, as the
    # original), the integrate block (if any), then one EquationPlan per equation (an assign
    # block) or an IteratePlan per iterate group.
    schedule: tuple = ()
    capacity: int = 0  # particle slots (>= n); more than n when particles come and go
    periodic_jump: bool = False  # some expression reads the wrap counter periodic_jump
    notes: tuple[str, ...] = ()
    pair_needs: tuple[PairNeed, ...] = ()  # every pair-summing call of the loop's expressions
    invariants: tuple[InvariantPlan, ...] = ()

    @property
    def population(self) -> bool:
        """True when particles come and go (sinks, emitters): an alive mask and carried ids."""
        return any(
            isinstance(b, (SinkPlan, EmitterPlan, SplitterPlan, MergerPlan)) for b in self.schedule
        )

    @property
    def pair_kinds(self) -> frozenset[type]:
        """The requirement classes (``operators.requirements``) the scene's pair calls use."""
        return frozenset(type(p.requirement) for p in self.pair_needs)

    @property
    def iterations(self) -> tuple[IteratePlan, ...]:
        """The iterate blocks of the schedule."""
        return tuple(b for b in self.schedule if isinstance(b, IteratePlan))

    def field(self, name: str) -> FieldPlan | None:
        """The field called ``name`` (or None)."""
        return next((f for f in self.fields if f.name == name), None)

    def variable(self, name: str) -> VariablePlan | None:
        """The variable called ``name`` (or None)."""
        return next((v for v in self.variables if v.name == name), None)

    def expressions(self):
        """Every (name, expression, where) the loop evaluates: equations, stage equations, rates."""
        eqs = list(self.equations) + (list(self.integrate.stage) if self.integrate else [])
        for e in eqs:
            yield e.name, e.rhs, e.where
            if e.condition is not None:
                yield e.name, e.condition, e.where
        for block in self.iterations:
            yield block.name, block.until, block.where
        for b in self.schedule:
            if isinstance(b, SinkPlan):
                yield "sink", b.condition, b.where
            elif isinstance(b, EmitterPlan):
                yield "emitter", b.condition, b.where
                for name, expr, where in b.initializer:
                    yield f"emitter initializer {name}", expr, where
            elif isinstance(b, (SplitterPlan, MergerPlan, BackgroundPlan)):
                kind = {SplitterPlan: "splitter", MergerPlan: "merger"}.get(type(b), "background")
                for key, expr in b.expressions():
                    yield f"{kind} {key}", expr, f"{b.where}.{key}"
            elif isinstance(b, TimeSeriesPlan):
                yield "time_series", b.condition, b.where
        if self.integrate:
            for r in self.integrate.rates:
                yield f"d{r.name}/dt", r.rate, r.where

    def neighbour_users(self) -> list[str]:
        """Names of the equations and rates that sum over neighbours."""
        out = [e.name for e in self.equations if e.needs_neighbours]
        out += [b.name for b in self.iterations if b.needs_neighbours]
        if self.integrate:
            out = (
                [e.name for e in self.integrate.stage if e.needs_neighbours]
                + [f"d{r.name}/dt" for r in self.integrate.rates if r.needs_neighbours]
                + out
            )
        return out

    @property
    def carried_fields(self) -> tuple[str, ...]:
        """Fields that change during the run (written by an equation)."""
        return tuple(f.name for f in self.fields if f.written)


@dataclass
class Setup:
    """Host data that goes with a Plan: positions, ids, file data, constant values."""

    positions: np.ndarray | None  # (N, d) float64
    gid: np.ndarray | None  # (N,)
    field_files: dict[str, Path]  # name -> text file with one row per particle
    constant_values: dict[str, np.ndarray]
    params: dict[str, np.ndarray]  # initial parameter leaves
    constant_exprs: dict[str, Text]
    variable_exprs: dict[str, Text]
    field_exprs: dict[str, Text]
    static_values: dict[str, np.ndarray] = field(default_factory=dict)
    skin: float | None = None  # domain.skin (None: a fraction of the radius)
    springs: Any = None  # particle_system.springs (a case.SpringsDecl), read by the provider
    emitter_points: list[np.ndarray] = field(default_factory=list)  # (M_i, d) per emitter
    emitter_gids: list[np.ndarray] = field(default_factory=list)  # (M_i,) per emitter
    # per time_series block: (table (R, 1 + k), file, where interpolate_to is) (auxiliary)
    time_series: list[tuple[np.ndarray, Path, Located]] = field(default_factory=list)
    # per background block: (grid, file, where interpolate_to is) (auxiliary)
    backgrounds: list[tuple[Any, Path, Located]] = field(default_factory=list)


def _names(expr: Expression) -> set[str]:
    return expr.names()


def _scalar(value: np.ndarray, at: Located, what: str) -> float:
    if np.shape(value) != ():
        raise at.error(f"{what} must be a scalar, got shape {np.shape(value)}")
    return float(value)


def _components(value: np.ndarray, dim: int, at: Located, what: str) -> np.ndarray:
    v = np.asarray(value, dtype=np.float64).reshape(-1)
    if v.size != dim:
        raise at.error(
            f"{what} needs {dim} component{'s' if dim > 1 else ''} (one per axis, "
            f"like cell_size), got {v.size}",
            hint="separate components with '|', e.g. 0|0 in 2-D",
        )
    return v


def _integer(value: float, at: Located, what: str, minimum: int = 0) -> int:
    if value != int(value) or value < minimum:
        raise at.error(f"{what} must be an integer >= {minimum}, got {value:g}")
    return int(value)


def _plan_splitter(decl, host, dim: int) -> SplitterPlan:
    """The splitter's plan: ``daughters`` evaluated before the run, the rest kept as SFL."""
    v = decl.values
    where = decl.at.describe()
    if dim not in (2, 3):
        raise decl.at.error(
            f"splitting places its daughters on a ring (2-D) or a zig-zag ring (3-D); this "
            f"scene is {dim}-D"
        )
    host.purpose = "the number of daughters"
    text = v["daughters"]
    try:
        value = _scalar(host.evaluate(text), text.at, "daughters")
    except SFLError as err:
        raise text.at.error(
            f"daughters must be known before the run (it sets how many slots a split takes): "
            f"{err.message}"
        ) from None
    daughters = _integer(value, text.at, "daughters", 2 if dim == 2 else 1)
    return SplitterPlan(
        daughters=daughters,
        condition=v["condition"].expr,
        smoothing_ratio=v["smoothing_ratio"].expr,
        separation_parameter=v["separation_parameter"].expr,
        parent=v["parent"].expr,
        rotation=v["rotation"].expr,
        radius_field=decl.radius_field,
        mass_field=decl.mass_field,
        passive=decl.passive,
        active=decl.active,
        where=where,
    )


def _check_order(variables: list[Definition], fields) -> None:
    """Initial values are computed in list order, variables before fields: no forward use."""
    var_index = {v.name: i for i, v in enumerate(variables)}
    field_index = {f.name: i for i, f in enumerate(fields)}
    for kind, items, index in (
        ("variables", variables, var_index),
        ("fields", fields, field_index),
    ):
        for i, item in enumerate(items):
            for node in item.value.expr.root.walk():
                if not isinstance(node, Name):
                    continue
                name = node.id
                if name in index and index[name] >= i:
                    what = "itself" if index[name] == i else f"'{name}', declared after it"
                    msg = (
                        f"the initial value of '{item.name}' uses {what}; {kind} get their "
                        "initial values in list order, so it may use only earlier ones"
                    )
                    hint = None if index[name] == i else f"move '{name}' above '{item.name}'"
                elif kind == "variables" and name in field_index:
                    msg = (
                        f"'{name}' is a field, but '{item.name}' is a variable (one global "
                        "value), set before the fields: its initial value may use only "
                        "constants and earlier variables"
                    )
                    hint = "declare it under fields, or assign it in an equation"
                else:
                    continue
                raise UnknownSymbolError(
                    msg,
                    item.value.text,
                    node.span[0],
                    node.span[1],
                    hint,
                    where=item.value.at.describe(),
                )


def _domain(decl: DomainDecl, host: HostContext) -> tuple[Domain, tuple[float, ...]]:
    cell = np.asarray(host.evaluate(decl.cell_size), dtype=np.float64).reshape(-1)
    dim = cell.size
    if dim not in (1, 2, 3):
        raise decl.cell_size.at.error(f"cell_size must have 1, 2 or 3 components, got {dim}")
    if np.any(cell <= 0):
        raise decl.cell_size.at.error(f"cell_size must be positive, got {cell.tolist()}")
    lo = _components(host.evaluate(decl.minimum), dim, decl.minimum.at, "domain.minimum")
    hi = _components(host.evaluate(decl.maximum), dim, decl.maximum.at, "domain.maximum")
    codes = _components(host.evaluate(decl.boundary), dim, decl.boundary.at, "domain.boundary")
    if np.any(hi <= lo):
        raise decl.maximum.at.error(
            f"domain.maximum {hi.tolist()} must exceed domain.minimum {lo.tolist()} on every axis"
        )
    kinds = []
    for c in codes:
        if c not in (0, 1, 2):
            raise decl.boundary.at.error(
                f"boundary codes are periodic (0), symmetric (1) or cutoff (2), got {c:g}",
                hint="e.g. boundary: periodic|symmetric",
            )
        kinds.append(BOUNDARY_KINDS[int(c)])
    # The original gives the bounds in cell units: physical bound = index * cell_size.
    domain = Domain(
        lower=tuple(float(x) for x in lo * cell),
        upper=tuple(float(x) for x in hi * cell),
        boundary=tuple(kinds),
    )
    return domain, tuple(float(c) for c in cell)


def _grids(grids, host: HostContext, dim: int, domain: Domain) -> tuple[np.ndarray, np.ndarray]:
    blocks, gids = [], []
    lo, hi = np.array(domain.lower), np.array(domain.upper)
    first = 0
    for g in grids:
        gid = _scalar(host.evaluate(g.gid), g.gid.at, "gid")
        if g.file is not None:
            try:
                pts = generation.read_points(g.file, dim)
            except ValueError as err:
                raise g.at.error(str(err)) from None
        else:
            vals = {
                k: _components(host.evaluate(getattr(g, k)), dim, getattr(g, k).at, k)
                for k in ("gpos", "gsize", "gip_dist")
            }
            off = (
                np.zeros(dim)
                if g.goffset is None
                else _components(host.evaluate(g.goffset), dim, g.goffset.at, "goffset")
            )
            try:
                pts = generation.lattice(vals["gpos"], vals["gsize"], vals["gip_dist"], off)
            except ValueError as err:
                raise g.at.error(str(err)) from None
        outside = np.any((pts < lo - 1e-9) | (pts > hi + 1e-9), axis=1)
        if np.any(outside):
            i = int(np.argmax(outside))
            raise g.at.error(
                f"{int(outside.sum())} of the {len(pts)} particles of this grid lie outside the "
                f"domain [{lo.tolist()}, {hi.tolist()}] (first: particle {first + i} at "
                f"{pts[i].tolist()})",
                hint="domain minimum/maximum are in cell units: physical bound = value * cell_size",
            )
        first += len(pts)
        blocks.append(pts)
        gids.append(np.full(len(pts), gid))
    if not blocks:
        return np.zeros((0, dim)), np.zeros(0)
    return np.concatenate(blocks), np.concatenate(gids)


def make_plan(
    case: Case, registry: Registry, dtype: str = "float64", capacity: int | None = None
) -> tuple[Plan, Setup]:
    """Analyse a validated case: the static :class:`Plan` and the host :class:`Setup`.

    ``capacity`` overrides ``particle_system.capacity`` (a run that outgrew its slots).
    """
    np_dtype = np.dtype(dtype)
    constants = list(case.constants)
    variables = list(case.variables)
    notes = []
    if not any(v.name == "dt" for v in variables):
        variables.insert(
            0,
            Definition(
                "dt",
                Text(
                    parse(DEFAULT_DT),
                    Located(
                        str(case.file) if case.file else None,
                        None,
                        "simulation.case.workspace.variables",
                    ),
                ),
                Located(None, None, "(default dt)"),
            ),
        )
        notes.append(f"dt is not declared: using dt = {DEFAULT_DT} as the original does")
    const_names = [c.name for c in constants]
    var_names = [v.name for v in variables]
    field_names = [f.name for f in case.fields]
    kinds = {
        **{c: "a constant" for c in const_names},
        **{v: "a variable" for v in var_names},
        **{f: "a field" for f in field_names},
    }

    _check_order(variables, case.fields)

    # --- equations: targets, needs ----------------------------------------------------
    written: set[str] = set()
    read: set[str] = set()
    history: set[str] = set()
    kernels: set[str] = set()
    flags = {"random": False, "neighbours": False}
    assignable = set(var_names) | set(field_names) | ({"r"} if case.domain is not None else set())

    def check_target(lhs, text, span, where):
        if lhs in assignable:
            return "position" if lhs == "r" else ("variable" if lhs in var_names else "field")
        if lhs == "r":
            msg = "'r' is the particle positions, but this scene has no particles"
            hint = "add a particle_system with a domain and a grid"
        elif lhs in const_names:
            msg = f"'{lhs}' is a constant and cannot be assigned"
            hint = "declare it under variables (global) or fields (per particle)"
        elif lhs in BUILTIN_SYMBOLS:
            msg, hint = f"'{lhs}' is a built-in symbol and cannot be assigned", None
        else:
            msg = f"'{lhs}' is assigned but never declared{did_you_mean(lhs, assignable)}"
            hint = "declare it under variables or fields in the workspace"
        raise SFLArgumentError(msg, text, span[0], span[1], hint, where=where)

    pair_needs: list[PairNeed] = []

    def analyse(expr, where) -> bool:
        """Record what an expression reads and needs; True if it sums over pairs."""
        info = analyse_expression(expr, registry)
        read.update(info.reads)
        flags["random"] |= info.random
        kernels.update(info.kernels)
        for func, arg in info.history_nodes:
            if arg.id in const_names:
                raise SFLArgumentError(
                    f"{func} reads the value of '{arg.id}' before its last "
                    "assignment, but constants are never assigned",
                    expr.text,
                    arg.span[0],
                    arg.span[1],
                    where=where,
                )
            history.add(arg.id)
        written.update(info.writes)  # fields an operator assigns (collision_handler's radii)
        pair_needs.extend(info.pairs)
        cell_list = any(p.cell_list for p in info.pairs)
        flags["neighbours"] |= cell_list
        return cell_list

    def plan_equation(eq) -> EquationPlan:
        lhs, where = eq.equation.lhs, eq.at.describe()
        target = check_target(lhs, eq.equation.text, eq.equation.lhs_span, where)
        written.add(lhs)
        nbrs = analyse(eq.equation.rhs, where)
        if eq.condition is not None:
            nbrs |= analyse(eq.condition.expr, where)
        return EquationPlan(
            name=eq.name,
            lhs=lhs,
            target=target,
            rhs=eq.equation.rhs,
            condition=eq.condition.expr if eq.condition else None,
            where=where,
            needs_neighbours=nbrs,
        )

    schedule: list = []
    eq_plans: list[EquationPlan] = []
    for decl in case.equations:
        if isinstance(decl, IterateDecl):
            block = _plan_iterate(decl, plan_equation, analyse, registry)
            eq_plans += list(block.body)
            schedule.append(block)
        else:
            schedule.append(plan_equation(decl))
            eq_plans.append(schedule[-1])
    integrate = None
    if case.integrate is not None:
        integrate = _plan_integrate(
            case.integrate, plan_equation, analyse, check_target, written, var_names
        )
        schedule.insert(0, integrate)
    population: list = []
    for sink in case.sinks:
        analyse(sink.condition.expr, sink.condition.at.describe())
        population.append(SinkPlan(sink.condition.expr, sink.condition.at.describe()))
    for k, em in enumerate(case.emitters):
        analyse(em.condition.expr, em.condition.at.describe())
        init = []
        for name, text in em.initializer:
            analyse(text.expr, text.at.describe())
            init.append((name, text.expr, text.at.describe()))
        population.append(
            EmitterPlan(k, 0, em.condition.expr, tuple(init), em.condition.at.describe())
        )
    for sp in case.splitters:
        for text in sp.values.values():
            analyse(text.expr, text.at.describe())
        population.append(sp)  # a SplitterPlan once its daughters are known (below)
    for mg in case.mergers:
        for text in mg.values.values():
            analyse(text.expr, text.at.describe())
        v = mg.values
        population.append(
            MergerPlan(
                condition=v["condition"].expr,
                neighbor_condition=v["neighbor_condition"].expr,
                max_neighbor_distance=v["max_neighbor_distance"].expr,
                radius_field=mg.radius_field,
                mass_field=mg.mass_field,
                velocity_field=mg.velocity_field,
                pairwise=mg.pairwise,
                where=mg.at.describe(),
                search_radius=mg.search_radius,
            )
        )
        flags["neighbours"] = True  # partners are searched in the neighbour list
    auxiliary: list = []  # background and solid, then time series, as the original
    for k, bg in enumerate(case.backgrounds):
        for text in (bg.condition, bg.position, bg.particle_condition):
            analyse(text.expr, text.at.describe())
        written.add(bg.field)
        auxiliary.append(
            BackgroundPlan(
                k,
                bg.field,
                bg.position.expr,
                bg.condition.expr,
                bg.particle_condition.expr,
                bg.at.describe(),
            )
        )
    for k, ts in enumerate(case.time_series):
        analyse(ts.condition.expr, ts.condition.at.describe())
        written.add(ts.variable)
        auxiliary.append(TimeSeriesPlan(k, ts.variable, ts.condition.expr, ts.at.describe()))
    schedule = population + auxiliary + schedule
    if population:  # new particles need every value carried, and they move into free slots
        written |= set(field_names) | {"r"}
    # initial values may sum over pairs too: their providers must exist before the first step
    for initial in [f.value for f in case.fields] + [v.value for v in variables]:
        info = analyse_expression(initial.expr, registry)
        pair_needs.extend(info.pairs)
        kernels.update(info.kernels)
        flags["neighbours"] |= any(p.cell_list for p in info.pairs)
    random, needs_nbrs = flags["random"], flags["neighbours"]
    for o in case.outputs:
        for t in (o.data, o.time, o.condition):
            info = analyse_expression(t.expr, registry)
            read |= info.reads
            random |= info.random
            # probes and other stateless pairs work in outputs; the cell list does not
            pair_needs.extend(p for p in info.pairs if not p.cell_list)
    for inv in case.invariants:
        info = analyse_expression(inv.condition.expr, registry)
        read |= info.reads
        pair_needs.extend(p for p in info.pairs if not p.cell_list)
    run_text = case.parameters["run_simulation"]
    read |= _names(run_text.expr)

    dt_mode = "variable" if "dt" in written else "fixed"

    # --- which constants are static ---------------------------------------------------
    roots: set[str] = set()
    if case.domain is not None:
        d = case.domain
        for part in (d.cell_size, d.minimum, d.maximum, d.boundary, d.skin):
            if part is not None:
                roots |= _names(part.expr)
        for g in case.grids + tuple(g for e in case.emitters for g in e.grids):
            for part in (g.gid, g.gpos, g.gsize, g.goffset, g.gip_dist):
                if part is not None:
                    roots |= _names(part.expr)
        if case.capacity is not None:
            roots |= _names(case.capacity.expr)
    for sp in case.splitters:  # the number of daughters sets the slots a split takes
        roots |= _names(sp.values["daughters"].expr)
    if case.springs is not None:  # springs values are read on the host, before the run
        for key in ("initial_length", "strength", "damping"):
            part = getattr(case.springs, key)
            if isinstance(part, Text):
                roots |= _names(part.expr)
    for key, t in case.parameters.items():
        if key != "run_simulation":
            roots |= _names(t.expr)
    dt_def = next(v for v in variables if v.name == "dt")
    if dt_mode == "fixed":
        roots |= _names(dt_def.value.expr)
    all_exprs = [e.equation.rhs for e in case.all_equations()]
    all_exprs += [e.condition.expr for e in case.all_equations() if e.condition]
    all_exprs += [b.until.expr for b in case.equations if isinstance(b, IterateDecl)]
    all_exprs += [f.value.expr for f in case.fields] + [v.value.expr for v in variables]
    all_exprs += [c.value.expr for c in constants]
    all_exprs += [t.expr for o in case.outputs for t in (o.data, o.time, o.condition)]
    all_exprs += [inv.condition.expr for inv in case.invariants]
    all_exprs += [sk.condition.expr for sk in case.sinks]
    all_exprs += [em.condition.expr for em in case.emitters]
    all_exprs += [t.expr for em in case.emitters for _, t in em.initializer]
    all_exprs += [t.expr for sp in case.splitters for t in sp.values.values()]
    all_exprs += [t.expr for mg in case.mergers for t in mg.values.values()]
    all_exprs += [ts.condition.expr for ts in case.time_series]
    all_exprs += [
        t.expr
        for bg in case.backgrounds
        for t in (bg.condition, bg.position, bg.particle_condition)
    ]
    if case.integrate is not None:
        all_exprs += [r.rate.expr for r in case.integrate.rates]
        all_exprs += [e.equation.rhs for e in case.integrate.stage]
        all_exprs += [e.condition.expr for e in case.integrate.stage if e.condition]
    for expr in all_exprs:
        roots |= analyse_expression(expr, registry).static_names
    const_expr = {c.name: c.value for c in constants}
    static: set[str] = set()
    stack = [n for n in roots if n in const_expr]
    while stack:
        name = stack.pop()
        if name in static:
            continue
        static.add(name)
        stack += [n for n in _names(const_expr[name].expr) if n in const_expr]

    # --- evaluate all constants on the host, in order ----------------------------------
    values: dict[str, np.ndarray] = {}
    unavailable = {n: kinds[n] for n in kinds}
    unavailable.update({b: "a built-in particle symbol" for b in BUILTIN_SYMBOLS})
    # Host values are always float64, whatever the scene's precision: they decide particle
    # counts and step counts, which must not depend on float32 round-off.
    host = HostContext(registry, np.float64, values, unavailable, "a constant")
    for c in constants:
        unavailable.pop(c.name, None)
        values[c.name] = host.evaluate(c.value)
        if np.any(np.isnan(values[c.name])):
            raise c.value.at.error(
                f"constant '{c.name}' is NaN (not a number): check "
                f"'{c.value.text}' (e.g. sqrt or log of a negative number)"
            )

    domain = cell_size = skin = None
    positions = gid = None
    emitter_points: list[np.ndarray] = []
    emitter_gids: list[np.ndarray] = []
    dim = None
    n = 0
    if case.domain is not None:
        host.purpose = "the domain"
        domain, cell_size = _domain(case.domain, host)
        dim = domain.dim
        values_with_units = dict(values)
        values_with_units.update(unit_vectors(dim, np.float64))
        host.values = values_with_units
        if case.domain.skin is not None:
            host.purpose = "the skin"
            skin = _scalar(host.evaluate(case.domain.skin), case.domain.skin.at, "skin")
            if not skin >= 0:
                raise case.domain.skin.at.error(f"skin must not be negative, got {skin:g}")
        host.purpose = "a grid"
        positions, gid = _grids(case.grids, host, dim, domain)
        n = len(positions)
        if n == 0 and case.initial_condition is None and not case.emitters:
            raise case.domain.at.error(
                "the grids generate no particles", hint="check gsize against gip_dist"
            )
        host.purpose = "an emitter grid"
        for em in case.emitters:
            pts, gids = _grids(em.grids, host, dim, domain)
            if len(pts) == 0:
                raise em.at.error(
                    "the emitter's grids generate no particles", hint="check gsize against gip_dist"
                )
            emitter_points.append(pts)
            emitter_gids.append(gids)
        schedule = [
            replace(b, count=len(emitter_points[b.index])) if isinstance(b, EmitterPlan) else b
            for b in schedule
        ]
        host.values = values
    schedule = [
        _plan_splitter(b, host, dim or 0) if isinstance(b, SplitterDecl) else b for b in schedule
    ]
    if case.mergers and dim not in (2, 3):
        raise case.mergers[0].at.error(
            f"merging fits 2-D or 3-D Gaussian kernels to its particles; this scene is {dim}-D"
        )

    # --- particle slots ---------------------------------------------------------------------
    capacity_override, capacity = capacity, n
    if case.emitters:  # room for four emissions of every emitter before the first growth
        capacity = n + 4 * sum(len(p) for p in emitter_points)
    if case.splitters:  # room for a quarter more; runs grow beyond that (every slot costs)
        capacity += -(-n // 4)
    if case.capacity is not None:
        host.purpose = "the capacity"
        at = case.capacity.at
        value = _scalar(host.evaluate(case.capacity), at, "capacity")
        capacity = _integer(value, at, "capacity", 1)
        if capacity < n:
            raise at.error(
                f"capacity {capacity} is smaller than the {n} particles the grids generate",
                hint=f"capacity is the number of particle slots: >= {n}",
            )
    if capacity_override is not None and population:
        capacity = max(capacity_override, n)
    if capacity > n and not population:
        if case.capacity is not None:
            notes.append(
                f"capacity {capacity} is not used: no sink, emitter or splitter changes the "
                f"particles, so the scene keeps its {n} slots"
            )
        capacity = n

    # --- parameter space ------------------------------------------------------------------
    host.purpose = "the parameter space"
    pvals = {}
    for key in (
        "simulated_time",
        "print_interval",
        "file_start",
        "file_name_digits",
        "output_format",
        "seed",
    ):
        t = case.parameters[key]
        try:
            pvals[key] = _scalar(host.evaluate(t), t.at, key)
        except UnknownSymbolError:
            if key != "output_format":
                raise
            raise t.at.error(f"output_format is ASCII or BINARY, got '{t.text}'") from None
    p_at = {k: case.parameters[k].at for k in case.parameters}
    if pvals["simulated_time"] < 0:
        raise p_at["simulated_time"].error(
            f"simulated_time must not be negative, got {pvals['simulated_time']:g}"
        )
    if pvals["print_interval"] <= 0:
        raise p_at["print_interval"].error(
            f"print_interval must be positive, got {pvals['print_interval']:g}",
            hint="it is the simulated time between two output frames, e.g. print_interval: 0.1",
        )
    if pvals["output_format"] not in (0, 1):
        raise p_at["output_format"].error(
            f"output_format is ASCII or BINARY, got {pvals['output_format']:g}"
        )
    run_condition = None
    run_names = _names(run_text.expr)
    if run_names - set(values) - set(registry.constants):
        run_condition = run_text.expr
    elif not _scalar(host.evaluate(run_text), run_text.at, "run_simulation"):
        notes.append("run_simulation is false: nothing will be simulated")
        pvals["simulated_time"] = 0.0
    dt_fixed = None
    if dt_mode == "fixed":
        host.purpose = "a fixed dt"
        dt_fixed = _scalar(host.evaluate(dt_def.value), dt_def.value.at, "dt")
        if not dt_fixed > 0:
            raise dt_def.value.at.error(f"dt must be positive, got {dt_fixed:g}")

    # --- fields ---------------------------------------------------------------------------
    field_files = {}
    for f in case.fields:
        if f.file is not None:
            field_files[f.name] = f.file
    params = {
        c: values[c]
        for c in const_names
        if c not in static and not (_names(const_expr[c].expr) & (set(const_names) - static))
    }
    derived = tuple(c for c in const_names if c not in static and c not in params)

    field_plans = tuple(
        FieldPlan(
            name=f.name,
            tshape=(),
            symmetric=f.symmetric,
            printable=f.printable,
            written=f.name in written,
            read=f.name in read,
            history=f.name in history,
            from_file=f.file is not None,
        )
        for f in case.fields
    )
    var_plans = tuple(
        VariablePlan(name=v.name, tshape=(), written=v.name in written, history=v.name in history)
        for v in variables
    )
    outputs = tuple(
        OutputPlan(o.data.expr, o.time.expr, o.condition.expr, o.file, o.at.describe())
        for o in case.outputs
    )
    if case.springs is not None and not any(isinstance(p.requirement, Bonds) for p in pair_needs):
        notes.append("particle_system.springs is not read: no operator acts on bonded pairs")
    plan = Plan(
        dim=dim,
        n=n,
        dtype=np_dtype.name,
        domain=domain,
        cell_size=cell_size,
        constants=tuple(const_names),
        static_constants=tuple(c for c in const_names if c in static),
        param_names=tuple(params),
        derived_constants=derived,
        fields=field_plans,
        variables=var_plans,
        equations=tuple(eq_plans),
        dt_mode=dt_mode,
        dt=dt_fixed,
        history=tuple(sorted(history)),
        random=random,
        needs_neighbours=needs_nbrs,
        r_assigned="r" in written,
        kernels=tuple(sorted(kernels)),
        simulated_time=pvals["simulated_time"],
        print_interval=pvals["print_interval"],
        file_start=_integer(pvals["file_start"], p_at["file_start"], "file_start"),
        file_name_digits=_integer(
            pvals["file_name_digits"], p_at["file_name_digits"], "file_name_digits", 1
        ),
        output_format="binary" if pvals["output_format"] == 1 else "ascii",
        seed=_integer(pvals["seed"], p_at["seed"], "seed"),
        run_condition=run_condition,
        outputs=outputs,
        integrate=integrate,
        schedule=tuple(schedule),
        capacity=capacity,
        periodic_jump="periodic_jump" in read,
        notes=tuple(notes),
        pair_needs=tuple(pair_needs),
        invariants=tuple(
            InvariantPlan(inv.name, inv.condition.expr, inv.condition.at.describe())
            for inv in case.invariants
        ),
    )
    series = [
        (read_time_series(ts.file, ts.at), ts.file, ts.variable_at) for ts in case.time_series
    ]
    grids = [
        (read_background(bg.file, dim or 1, bg.at), bg.file, bg.field_at) for bg in case.backgrounds
    ]
    setup = Setup(
        positions=positions,
        gid=gid,
        field_files=field_files,
        constant_values=values,
        params=params,
        constant_exprs=const_expr,
        variable_exprs={v.name: v.value for v in variables},
        field_exprs={f.name: f.value for f in case.fields},
        static_values={c: values[c] for c in static},
        skin=skin,
        emitter_points=emitter_points,
        emitter_gids=emitter_gids,
        springs=_springs_values(case.springs, host),
        time_series=series,
        backgrounds=grids,
    )
    return plan, setup


def _springs_values(decl, host):
    """``particle_system.springs`` with expression values evaluated to numbers."""
    if decl is None:
        return None
    host.purpose = "a springs value"
    values = {}
    for key in ("initial_length", "strength", "damping"):
        text = getattr(decl, key)
        if isinstance(text, Text):
            values[key] = _scalar(host.evaluate(text), text.at, key)
    return replace(decl, **values)


def with_shapes(plan: Plan, field_shapes: dict[str, tuple], var_shapes: dict[str, tuple]) -> Plan:
    """The plan with tensor shapes filled in (found by tracing the initial state)."""
    from dataclasses import replace

    return replace(
        plan,
        fields=tuple(replace(f, tshape=tuple(field_shapes[f.name])) for f in plan.fields),
        variables=tuple(replace(v, tshape=tuple(var_shapes[v.name])) for v in plan.variables),
    )


def resolve_path(case: Case, text: str) -> Path:
    """A path from the scene, relative to the scene file's folder."""
    p = Path(text)
    return p if p.is_absolute() else case.folder / p
