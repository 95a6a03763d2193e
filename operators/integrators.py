"""Single-step time integrators (features §1.7).

``euler`` and ``predictor`` are pure formulas. ``corrector`` and ``verlet_v`` read the value
their symbol argument had *before its most recent assignment* (history level 1); the engine
keeps that one-level history only for the symbols these calls name.
"""

from __future__ import annotations

from sfl.errors import ArgumentProblem
from sfl.evaluator import describe_shape, lift
from sfl.registry import FunctionSpec, Registry


def _check(x, xdot, dt):
    if x.shape != xdot.shape:
        raise ArgumentProblem(
            f"the value and its rate need the same shape, not "
            f"{describe_shape(x.shape)} and {describe_shape(xdot.shape)}"
        )
    if dt.ndim != 0:
        raise ArgumentProblem(
            f"the time step must be a scalar, not {describe_shape(dt.shape)}", arg=2
        )


def euler(x, xdot, dt):
    """x + xdot*dt."""
    _check(x, xdot, dt)
    return x + xdot * dt


def verlet_r(r, v, a, dt):
    """r + v*dt + a*dt^2/2 (velocity Verlet, position part)."""
    _check(r, v, dt)
    _check(r, a, dt)
    return r + v * dt + 0.5 * a * dt * dt


def corrector(ctx, call, args):
    """x_prev + xdot*dt, where x_prev is x before its last assignment (the predictor's input)."""
    x_prev = ctx.previous(call.args[0].id, call.args[0])
    return lift(euler, [x_prev, args[1], args[2]])


def _verlet_v(v, a, a_prev, dt):
    _check(v, a, dt)
    return v + 0.5 * (a + a_prev) * dt


def verlet_v(ctx, call, args):
    """v + (a + a_prev)*dt/2, where a_prev is a before its last assignment."""
    a_prev = ctx.previous(call.args[1].id, call.args[1])
    return lift(_verlet_v, [args[0], args[1], a_prev, args[2]])


def register(reg: Registry) -> None:
    """Add euler, predictor, corrector, verlet_r and verlet_v to ``reg``."""
    reg.register(
        FunctionSpec(
            "euler",
            (3,),
            euler,
            "explicit Euler step x + xdot*dt",
            "integrator",
            "euler(x, xdot, dt)",
        )
    )
    reg.register(
        FunctionSpec(
            "predictor",
            (3,),
            euler,
            "predictor step x + xdot*dt (pair with corrector)",
            "integrator",
            "predictor(x, xdot, dt)",
        )
    )
    reg.register(
        FunctionSpec(
            "corrector",
            (3,),
            corrector,
            "corrector step x_prev + xdot*dt, x_prev = x before the predictor",
            "integrator",
            "corrector(x, xdot, dt)",
            kind="special",
            history_args=(0,),
        )
    )
    reg.register(
        FunctionSpec(
            "verlet_r",
            (4,),
            verlet_r,
            "velocity-Verlet position step r + v*dt + a*dt^2/2",
            "integrator",
            "verlet_r(r, v, a, dt)",
        )
    )
    reg.register(
        FunctionSpec(
            "verlet_v",
            (3,),
            verlet_v,
            "velocity-Verlet velocity step v + (a + a_prev)*dt/2",
            "integrator",
            "verlet_v(v, a, dt)",
            kind="special",
            history_args=(1,),
        )
    )
