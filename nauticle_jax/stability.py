"""Stable time-step estimates of a loaded scene (``nauticle plan``, and a warning at run start).

Each limit is reported only where the scene has the structure it needs; all are read from the
scene's own equations at its initial state, so they hold for any equation of state, any
viscosity and any units:

* **acoustic** ``dt <= 0.25 h / c`` (Monaghan's CFL condition) for every SPH gradient
  ``sph_G..(p, m, rho, W, R)`` whose operand ``p`` is a field assigned by an equation:
  ``c^2 = max_i dp_i/drho_i``, the forward-mode derivative of that equation's right-hand side
  with respect to the field ``rho`` (the operator's density) at the initial state; ``h = R/2``;
* **diffusion** (viscosity, density diffusion, heat) ``dt <= 0.125 h^2 / nu`` for every
  Laplacian ``X*sph_L0(A, m, rho, W, R)`` (``nu = max |X|``, 1 without a factor) and
  ``X*sph_L1(B, A, ...)`` (``nu = max |X B|``);
* **force** ``dt <= 0.25 sqrt(h / max|a|)`` (needs one step: ``with_step=True``), where
  ``a`` is the rate of the field that is the rate of ``r`` (``euler(v, a, dt)`` with
  ``euler(r, v, dt)``, or the Verlet pair) and h the smallest SPH support radius / 2;
* **growth** (:func:`growth`, every scene): how much a small perturbation of the initial
  state grows per step (power iteration on the step's forward-mode derivative along the
  run's first steps). A factor well above 1 means the time step is beyond the stable limit
  of the scheme, whatever the equations are; physical instabilities (chaos) grow by
  ``1 + lambda dt``, close to 1.

The constants 0.25 and 0.125 are the usual safety factors of explicit SPH; a scene beyond a
limit may still run, but one several times beyond it will not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from sfl.ast import BinOp, Call, Name, Node
from sfl.evaluator import evaluate, evaluate_expression

ACOUSTIC, VISCOUS, FORCE = 0.25, 0.125, 0.25
GROWTH_UNSTABLE = 1.1  # a perturbation growing faster than this per step: unstable


@dataclass(frozen=True)
class Limit:
    """One estimate: the largest stable ``dt`` and how it was found (with the numbers)."""

    kind: str  # "acoustic" | "diffusion" | "force" | "growth"
    dt_max: float  # inf when the estimate bounds nothing
    detail: str
    where: str


def _alive(state, value):
    """``value`` (per particle, leading axis) restricted to living particles, flattened."""
    v = np.asarray(value)
    if state.alive is not None and v.ndim >= 1:
        v = v[np.asarray(state.alive)]
    return v.reshape(-1)


def _max_abs(state, value) -> float:
    v = _alive(state, value)
    return float(np.max(np.abs(v))) if v.size else 0.0


def _equations(scene):
    """Every equation of the step (iterate bodies included), last assignment per target."""
    return {eq.lhs: eq for eq in scene.plan.equations}


def _calls(node: Node):
    return (n for n in node.walk() if isinstance(n, Call))


def _sums_pairs(scene, node: Node) -> bool:
    """Does the expression call an operator that sums over pairs of particles?"""
    for call in _calls(node):
        spec = scene.registry.function(call.func)
        if spec is not None and spec.requires:
            return True
    return False


def _radius(scene, ctx, state, node: Node) -> float:
    """The largest value of an operator's radius argument at the initial state."""
    return _max_abs(state, evaluate(node, ctx).data)


def acoustic(scene) -> list[Limit]:
    """The acoustic limit of every SPH pressure gradient (see module docstring)."""
    prog, params, state = scene.program, scene.params, scene.probe_state
    eqs = _equations(scene)
    ctx = prog.context(params, state, pairs=False)
    sources: dict[str, list] = {}
    for e in scene.plan.equations:
        sources.setdefault(e.lhs, []).append(e)
    seen: dict[tuple[str, str, float], Limit] = {}
    for eq in scene.plan.equations:
        for call in _calls(eq.rhs.root):
            if not (call.func.startswith("sph_G") and len(call.args) == 5):
                continue
            p_node, rho_node = call.args[0], call.args[2]
            if not (isinstance(p_node, Name) and isinstance(rho_node, Name)):
                continue
            p, rho = p_node.id, rho_node.id
            if p == rho or p not in eqs or rho not in state.fields:
                continue
            radius = _radius(scene, ctx, state, call.args[4])
            key = (p, rho, radius)
            if key in seen or radius <= 0:
                continue
            best, best_source = 0.0, None
            # every equation that assigns p, the stiffest counts; those that sum over pairs
            # (e.g. a wall pressure extrapolated from the fluid) only if no pointwise one does
            pointwise = [e for e in sources[p] if not _sums_pairs(scene, e.rhs.root)]
            for source in pointwise or sources[p]:

                def pressure(x, rho=rho, source=source, pairs=not pointwise):
                    fields = dict(state.fields)
                    fields[rho] = x
                    c = prog.context(params, state.replace(fields=fields), pairs=pairs)
                    return evaluate_expression(source.rhs, c, where=source.where).data

                x0 = state.fields[rho]
                _, dp = jax.jvp(pressure, (x0,), (jnp.ones_like(x0),))
                c2 = float(np.max(_alive(state, dp))) if np.ndim(dp) else float(dp)
                if c2 > best:
                    best, best_source = c2, source
            if best_source is None:
                continue
            c, h = math.sqrt(best), radius / 2
            seen[key] = Limit(
                "acoustic",
                ACOUSTIC * h / c,
                f"{ACOUSTIC:g} h/c with c = {c:.4g} (c^2 = max d{p}/d{rho} of equation "
                f"'{best_source.name}') and h = R/2 = {h:.4g}",
                f"{call.func}({p}, ...) in '{eq.name}'",
            )
    return list(seen.values())


def diffusion(scene) -> list[Limit]:
    """The diffusion limit of every SPH Laplacian with its coefficient (see module docstring)."""
    prog, params, state = scene.program, scene.params, scene.probe_state
    ctx = prog.context(params, state, pairs=False)
    out: dict[tuple[float, float], Limit] = {}
    for eq in scene.plan.equations:
        factors: dict[int, Node | None] = {}
        for node in eq.rhs.root.walk():
            if isinstance(node, BinOp) and node.op == "*":
                for this, other in ((node.left, node.right), (node.right, node.left)):
                    if isinstance(this, Call) and this.func in ("sph_L0", "sph_L1"):
                        factors[id(this)] = other
        for call in _calls(eq.rhs.root):
            if call.func not in ("sph_L0", "sph_L1"):
                continue
            lead = 1 if call.func == "sph_L1" else 0
            factor = factors.get(id(call))
            coef = np.asarray(1.0) if factor is None else np.asarray(evaluate(factor, ctx).data)
            if lead:
                coef = coef * np.asarray(evaluate(call.args[0], ctx).data)
            nu = _max_abs(state, coef)
            radius = _radius(scene, ctx, state, call.args[lead + 4])
            if not (nu > 0 and radius > 0) or (nu, radius) in out:
                continue
            h = radius / 2
            operand = call.args[lead]
            what = operand.id if isinstance(operand, Name) else "..."
            out[(nu, radius)] = Limit(
                "diffusion",
                VISCOUS * h * h / nu,
                f"{VISCOUS:g} h^2/nu with the coefficient nu = {nu:.4g} and h = R/2 = {h:.4g}",
                f"{call.func}({what}, ...) in '{eq.name}'",
            )
    return list(out.values())


def _rates(scene) -> tuple[str, str] | None:
    """(velocity, acceleration) field names: ``a`` is the rate of ``v``, ``v`` that of ``r``."""
    rate_of: dict[str, str] = {}
    for eq in scene.plan.equations:
        for call in _calls(eq.rhs.root):
            if call.func in ("euler", "predictor", "corrector", "verlet_r", "verlet_v"):
                x, xdot = call.args[0], call.args[1]
                if isinstance(x, Name) and isinstance(xdot, Name):
                    rate_of.setdefault(x.id, xdot.id)
    v = rate_of.get("r")
    if v is None or v not in rate_of:
        return None
    return v, rate_of[v]


def force(scene) -> list[Limit]:
    """The force limit after one step from the initial state (compiles the step)."""
    names = _rates(scene)
    if names is None:
        return []
    prog, params, state = scene.program, scene.params, scene.state
    ctx = prog.context(params, state, pairs=False)
    support = [
        _radius(scene, ctx, state, call.args[-1])
        for eq in scene.plan.equations
        for call in _calls(eq.rhs.root)
        if call.func.startswith("sph_") and len(call.args) >= 5
    ]
    support = [s for s in support if s > 0]
    if not support:
        return []
    h = min(support) / 2
    v, a = names
    after = jax.jit(scene.step)(params, state)
    fields = scene.fields(after)
    if a not in fields:
        return []
    values = np.asarray(fields[a])
    mags = np.linalg.norm(values.reshape(values.shape[0], -1), axis=1)
    amax = float(np.max(_alive(after, mags))) if mags.size else 0.0
    if not amax > 0 or not math.isfinite(amax):
        return []
    return [
        Limit(
            "force",
            FORCE * math.sqrt(h / amax),
            f"{FORCE:g} sqrt(h/|{a}|) with max|{a}| = {amax:.4g} after the first step and "
            f"h = {h:.4g}",
            f"'{a}', the rate of '{v}'",
        )
    ]


def estimate(scene, with_step: bool = False) -> list[Limit]:
    """Every limit of the scene that needs no compilation (and the force limit, which runs
    one step, with ``with_step``)."""
    limits = acoustic(scene) + diffusion(scene)
    if with_step:
        limits += force(scene)
    return limits


def growth(scene, steps: int = 20, seed: int = 0) -> Limit:
    """The growth per step of a small perturbation of every field along the first ``steps``
    steps (geometric mean of the last half), as a :class:`Limit` whose ``dt_max`` is the
    scene's own dt if it grows faster than :data:`GROWTH_UNSTABLE` and inf otherwise.

    Fields are perturbed relative to their own size (each field's tangent is scaled by its RMS
    value), so fields of different units weigh alike.
    """
    prog, params, state = scene.program, scene.params, scene.state
    names = [k for k, v in state.fields.items() if jnp.issubdtype(v.dtype, jnp.floating)]
    if not names:
        return Limit("growth", math.inf, "no fields to perturb", "")

    def advance(fields, s):
        return prog.step(params, s.replace(fields={**s.fields, **fields}))

    @jax.jit
    def tangent_step(s, t):
        fields = {k: s.fields[k] for k in names}
        new, jv = jax.jvp(lambda f: advance(f, s), (fields,), (t,))
        return new, {k: jv.fields[k] for k in names}

    rng = np.random.default_rng(seed)
    scale = {k: float(np.sqrt(np.mean(np.asarray(state.fields[k]) ** 2))) or 1.0 for k in names}
    t = {
        k: jnp.asarray(rng.standard_normal(state.fields[k].shape), state.fields[k].dtype) * scale[k]
        for k in names
    }

    def norm(t):
        return math.sqrt(sum(float(jnp.sum((t[k] / scale[k]) ** 2)) for k in names))

    factors = []
    s = state
    for _ in range(steps):
        n0 = norm(t)
        s, t = tangent_step(s, t)
        n1 = norm(t)
        if not (math.isfinite(n1) and n0 > 0):
            factors.append(math.inf)
            break
        factors.append(n1 / n0)
        t = {k: t[k] * (n0 / n1) for k in names}  # back to the starting size
    tail = factors[len(factors) // 2 :]
    finite = all(math.isfinite(f) and f > 0 for f in tail)
    g = math.exp(sum(math.log(f) for f in tail) / len(tail)) if finite else math.inf
    dt = float(np.asarray(state.variables["dt"])) if "dt" in state.variables else math.nan
    unstable = not g < GROWTH_UNSTABLE
    return Limit(
        "growth",
        dt if unstable else math.inf,
        f"a perturbation of the initial state grows by x{g:.4g} per step over the first "
        f"{len(factors)} steps (unstable above x{GROWTH_UNSTABLE:g})",
        "the whole step",
    )


def advice(scene, limits: list[Limit]) -> list[str]:
    """Warnings for a fixed or initial ``dt`` beyond the limits, with the numbers."""
    dt = scene.plan.dt
    if dt is None:
        dt = float(np.asarray(scene.probe_state.variables["dt"]))
    out = []
    for lim in limits:
        if lim.kind == "growth":
            if lim.dt_max <= dt:
                out.append(f"the step is unstable: {lim.detail}")
            continue
        if dt > lim.dt_max:
            out.append(
                f"dt = {dt:.4g} is {dt / lim.dt_max:.3g} times the {lim.kind} limit "
                f"{lim.dt_max:.4g} ({lim.detail}; from {lim.where})"
            )
    return out
