"""Human-readable summaries: the Plan (``nauticle plan``) and the vocabulary (``nauticle functions``)."""

from __future__ import annotations

from sfl.evaluator import describe_shape
from sfl.registry import CATEGORIES, Registry

from .frames import output_times


def _list(names) -> str:
    names = list(names)
    return ", ".join(names) if names else "none"


def describe_plan(scene) -> str:
    """The plan of a loaded scene, as printed by ``nauticle plan``."""
    plan = scene.plan
    lines = [f"Scene: {scene.case.file or '<text>'}"]
    if plan.n:
        d = plan.domain
        box = " x ".join(f"[{lo:g}, {hi:g})" for lo, hi in zip(d.lower, d.upper))
        lines.append(
            f"  particles: {plan.n} in {plan.dim}-D; domain {box}; boundaries "
            f"{'|'.join(d.boundary)}; cell size {'|'.join(f'{c:g}' for c in plan.cell_size)}"
        )
    else:
        lines.append("  particles: none (variables only)")
    lines.append(f"  precision: {plan.dtype}")
    if plan.population:
        from .plan import EmitterPlan, MergerPlan, SinkPlan, SplitterPlan

        blocks = []
        for b in plan.schedule:
            if isinstance(b, SinkPlan):
                blocks.append(f"sink where {b.condition}")
            elif isinstance(b, EmitterPlan):
                blocks.append(f"emitter of {b.count} particles when {b.condition}")
            elif isinstance(b, SplitterPlan):
                blocks.append(f"splitter into {b.daughters} daughters where {b.condition}")
            elif isinstance(b, MergerPlan):
                kind = "pairs (2 -> 1)" if b.pairwise else "triplets (3 -> 2)"
                blocks.append(f"merger of {kind} where {b.condition}")
        lines.append(
            f"  particles come and go: {plan.capacity} slots (alive mask, carried "
            f"id and gid); at the start of every step: {_list(blocks)}"
        )
    frames = output_times(plan.simulated_time, plan.print_interval)
    if plan.dt_mode == "fixed":
        lines.append(
            f"  time step: fixed dt = {plan.dt:g} (lax.scan of a known step count; differentiable)"
        )
    else:
        who = [e.name for e in plan.equations if e.lhs == "dt"]
        lines.append(
            f"  time step: variable dt, assigned by equation {_list(who)} "
            "(a while-loop per frame; rollouts and fits replay a run's recorded steps)"
        )
    lines.append(
        f"  schedule: simulated_time {plan.simulated_time:g}, output every "
        f"{plan.print_interval:g} -> {len(frames)} frames after the initial one"
    )
    lines.append(f"  constants: static (decide shapes/steps): {_list(plan.static_constants)}")
    lines.append(f"             parameters (array leaves in params): {_list(plan.param_names)}")
    if plan.derived_constants:
        lines.append(f"             derived from parameters: {_list(plan.derived_constants)}")
    carried = [f"{f.name} ({describe_shape(f.tshape)})" for f in plan.fields if f.written]
    frozen = [f.name for f in plan.fields if not f.written]
    lines.append(f"  fields carried through the loop: {_list(carried)}")
    lines.append(f"  fields never written (computed once per frame, not carried): {_list(frozen)}")
    if plan.n:
        lines.append(
            f"  positions r: {'assigned (particles move)' if plan.r_assigned else 'never assigned (fixed)'}"
        )
    vars_ = [f"{v.name}{' (written)' if v.written else ''}" for v in plan.variables]
    lines.append(f"  variables: {_list(vars_)}")
    lines.append(f"  one-level history kept for: {_list(plan.history)}")
    if plan.integrate is not None:
        ip = plan.integrate
        lines.append(
            f"  integrate: {ip.scheme} ({len(ip.tableau[1])} stages per step)"
            + (f", clock {ip.time}" if ip.time else "")
        )
        for e in ip.stage:
            lines.append(f"    stage  {e.name}: {e.lhs} = {e.rhs}")
        for r in ip.rates:
            lines.append(f"    rate   d{r.name}/dt = {r.rate}")
    if plan.needs_neighbours:
        who = plan.neighbour_users()
        nb = scene.program.interactions
        lines.append(f"  neighbours: needed by {_list(who)}")
        if nb is not None:
            lines += ["    " + line for line in nb.describe()]
        from .pairmemory import declared

        for name, channels in declared(plan).items():  # contact laws with a history
            kept = ", ".join(f"{c} {t or 'scalar'}" for c, t in channels)
            lines.append(f"    per-pair memory {name}: {kept} per neighbour slot, carried")
        lines.append(f"  kernels: {_list(_kernel_names(scene))}")
    else:
        lines.append("  neighbours: not needed (no neighbour list is built)")
    for kind, provider in scene.program.pair_providers.items():
        if kind in plan.pair_kinds:
            lines += ["  " + line for line in provider.describe()]
    lines.append(
        f"  random numbers: {'yes (PRNG key carried, seed ' + str(plan.seed) + ')' if plan.random else 'no'}"
    )
    printed = [f.name for f in plan.fields if f.printable]
    lines.append(
        f"  output per frame: VTK ({plan.output_format}) + HDF5; fields written: "
        f"{_list((['r'] if plan.n else []) + printed)}"
    )
    for o in plan.outputs:
        lines.append(f"  series '{o.file}': time {o.time}, data {o.data}, when {o.condition}")
    from .auxiliary import describe_blocks

    lines += describe_blocks(scene)
    lines.append(
        "  equations (every step" + (", after the integration" if plan.integrate else "") + "):"
    )
    from .plan import EquationPlan, IteratePlan

    i = 0
    for block in plan.schedule:
        if not isinstance(block, (EquationPlan, IteratePlan)):
            continue
        body, indent = (
            (block.body, "      ") if isinstance(block, IteratePlan) else ((block,), "    ")
        )
        if isinstance(block, IteratePlan):
            lines.append(
                f"    iterate {block.name}: repeat until {block.until} (at most "
                f"{block.max_iterations} passes; a lax.while_loop, a masked scan "
                "when differentiated)"
            )
        for e in body:
            i += 1
            cond = f"   [if {e.condition}]" if e.condition is not None else ""
            tag = "   [neighbours]" if e.needs_neighbours else ""
            lines.append(f"{indent}{i:2d}. {e.name}: {e.lhs} = {e.rhs}{cond}{tag}")
    for inv in plan.invariants:
        lines.append(f"  invariant '{inv.name}': {inv.condition} (checked after every frame)")
    for note in plan.notes:
        lines.append(f"  note: {note}")
    return "\n".join(lines)


def describe_stability(scene, with_step: bool = False) -> str:
    """The stable time-step estimates of :mod:`nauticle_jax.stability` with warnings."""
    from . import stability

    limits = stability.estimate(scene, with_step=with_step)
    if with_step:
        limits.append(stability.growth(scene))
    plan = scene.plan
    if plan.dt is not None:
        lines = [f"  time step: fixed dt = {plan.dt:.6g}"]
    else:
        dt0 = float(scene.probe_state.variables["dt"])
        lines = [f"  time step: set by the scene's equations (first dt = {dt0:.6g})"]
    if not limits:
        lines.append("  stability: no estimate applies (try --stability for the growth test)")
    for lim in limits:
        bound = f" dt <= {lim.dt_max:.4g}:" if lim.kind != "growth" else ""
        lines.append(f"  stability, {lim.kind}:{bound} {lim.detail} [{lim.where}]")
    for text in stability.advice(scene, limits):
        lines.append(f"  WARNING: {text}")
    return "\n".join(lines)


def _kernel_names(scene) -> list[str]:
    """Kernel arguments, with the kernel a constant stands for (``kern = Wp11120``)."""
    from operators.kernels import KERNELS

    out = []
    for text in scene.plan.kernels:
        value = scene.setup.constant_values.get(text)
        if value is not None and float(value) in range(len(KERNELS)):
            text = f"{text} = {KERNELS[int(value)].name}"
        out.append(text)
    return out


def describe_functions(registry: Registry) -> str:
    """Every SFL function, operator and built-in constant, grouped, one line each."""
    lines = []
    by_cat: dict[str, list] = {c: [] for c in CATEGORIES}
    for spec in list(registry.operators.values()) + list(registry.functions.values()):
        by_cat.setdefault(spec.category, []).append(spec)
    for cat in by_cat:
        specs = by_cat[cat]
        if not specs:
            continue
        lines.append(f"{cat}:")
        for s in specs:
            args = f"[{s.arity_text()} arg{'s' if s.arity != (1,) else ''}]"
            lines.append(f"  {s.signature:<34} {args:<10} {s.doc}")
    lines.append("constants:")
    for c in registry.constants.values():
        lines.append(f"  {c.name:<34} {'':<10} {c.doc}")
    lines.append(
        "symbols of every scene: r (positions), id, gid, numparticles, dt, write_case, "
        "substeps, all_steps, periodic_jump (wraps per axis), e_i/e_j/e_k (basis "
        "vectors)"
    )
    if registry.unsupported:
        lines.append("not available: " + ", ".join(sorted(registry.unsupported)))
    return "\n".join(lines)
