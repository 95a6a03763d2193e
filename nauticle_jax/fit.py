"""Fitting scene constants to a measured time series by gradient descent (optax).

>>> target = read_target("energy.txt")                  # columns: time, value
>>> result = fit(scene, {"nu": 0.01}, target, "fsum(mass*transpose(v)*v)/2/E0")
>>> result.values["nu"], result.save("out/fit")

The loss is the relative mean squared error between the observable, recorded at every step
of a differentiable rollout (:mod:`nauticle_jax.rollout`) and interpolated to the target's
times, and the target: ``mean((model - data)^2) / mean(data^2)``. Parameters with a
positive starting value are optimised through their logarithm (scale-free steps, and they
stay positive). Optimisers: ``adam`` (optax.adam) and ``lbfgs`` (optax.lbfgs with its zoom
line search). The fit stops after ``steps`` iterations, or when the relative change of the
loss stays below ``tol`` for three iterations, or the gradient norm falls below ``gtol``.

Time steps: a scene whose equations assign ``dt`` is fitted on its own steps (the default):
a run with the starting values to the first output time at or after the last target time
records them (:mod:`nauticle_jax.schedule`), and the rollout replays them with the rule held
fixed (``dt_rule="hold"``) or differentiated (``"differentiate"``). When the fit has
converged the steps are recorded again with the fitted values; if they differ (the rule
depends on a fitted constant), the fit continues from there on the new steps, for at most
``rounds`` schedules. ``dt=`` fits the scene's fixed-dt form instead (every step that long):
its numerical error is that of dt, so fitted constants absorb the difference from the
scene's own steps (README, "Gradients and fitting").
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import jax
import jax.numpy as jnp
import numpy as np

from . import xla
from .errors import CaseError, GradientError
from .rollout import (
    Rollout,
    first_nonfinite_gradient,
    fixed_dt_form,
    interpolate,
    overflow_as_capacity_error,
)
from .schedule import DT_RULES, HOLD, StepSchedule, record_schedule
from .sweep import _scene_with_leaves


@dataclass
class Target:
    """A measured (or synthetic) scalar time series."""

    times: np.ndarray
    values: np.ndarray
    source: str = ""


def read_target(
    path: str | Path, column: str | int | None = None, dataset: str | None = None
) -> Target:
    """A time series from a CSV/text table (time in the first column) or an HDF5 file.

    Text: comma- or whitespace-separated, an optional header line naming the columns;
    ``column`` picks the value column (name or index; default: the second). HDF5: a
    ``scene.h5`` of a run (``dataset`` like ``frames/variables/E``, times from
    ``frames/time``) or any file with ``dataset`` and a ``time``/``times`` dataset beside it.
    """
    path = Path(path)
    if not path.is_file():
        raise CaseError(f"target file '{path}' does not exist")
    if path.suffix.lower() in (".h5", ".hdf5"):
        import h5py

        with h5py.File(path, "r") as f:
            if dataset is None:
                raise CaseError(
                    f"{path}: name the series with --target-dataset, e.g. frames/variables/E"
                )
            if dataset not in f:
                raise CaseError(f"{path} has no dataset '{dataset}'")
            values = np.asarray(f[dataset][...], dtype=float)
            parent = dataset.rsplit("/", 2)[0]
            for cand in ("frames/time", f"{parent}/time", f"{parent}/times", "time", "times"):
                if cand in f:
                    times = np.asarray(f[cand][...], dtype=float)
                    break
            else:
                raise CaseError(f"{path}: found no time dataset for '{dataset}'")
        values = values.reshape(len(values), -1)[:, 0]
        return _clean(times, values, f"{path}:{dataset}")
    lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    if not lines:
        raise CaseError(f"target file '{path}' is empty")
    sep = "," if "," in lines[0] else None
    header = None
    try:
        [float(x) for x in lines[0].split(sep)]
    except ValueError:
        header = [h.strip() for h in lines[0].split(sep)]
        lines = lines[1:]
    try:
        table = np.array([[float(x) for x in ln.split(sep)] for ln in lines])
    except ValueError as err:
        raise CaseError(f"target file '{path}' is not a table of numbers: {err}") from None
    if table.ndim != 2 or table.shape[1] < 2:
        raise CaseError(f"target file '{path}' needs at least two columns: time and value")
    if column is None:
        index = 1
    elif isinstance(column, int) or str(column).isdigit():
        index = int(column)
    else:
        if header is None or column not in header:
            raise CaseError(
                f"target file '{path}' has no column '{column}'"
                + (f"; columns: {header}" if header else " (it has no header)")
            )
        index = header.index(column)
    return _clean(table[:, 0], table[:, index], str(path))


def _clean(times, values, source) -> Target:
    order = np.argsort(times)
    times, values = times[order], values[order]
    if not np.all(np.isfinite(values)) or not np.all(np.isfinite(times)):
        raise CaseError(f"{source}: the target holds NaN or infinite values")
    return Target(times, values, source)


@dataclass
class FitResult:
    """Fitted values, the loss history and how the fit ended."""

    names: list[str]
    initial: dict[str, float]
    values: dict[str, float]
    history: list[dict] = field(default_factory=list)
    converged: bool = False
    message: str = ""
    seconds: float = 0.0
    model_times: np.ndarray | None = None
    model_initial: np.ndarray | None = None
    model_final: np.ndarray | None = None
    target: Target | None = None
    iterations: int = 0  # optimiser updates (over every schedule round)
    time_steps: str = ""  # which steps the model took: fixed dt, or the scene's own
    schedule: StepSchedule | None = None  # the scene's own steps fitted on last, if so

    def save(self, folder: str | Path, plot: bool = True) -> dict[str, Path]:
        """Write ``fit.json``, ``fit_history.csv`` and (if asked) ``fit.png``."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        paths = {"json": folder / "fit.json", "csv": folder / "fit_history.csv"}
        paths["json"].write_text(
            json.dumps(
                {
                    "parameters": self.names,
                    "initial": self.initial,
                    "fitted": self.values,
                    "converged": self.converged,
                    "message": self.message,
                    "seconds": self.seconds,
                    "iterations": self.iterations,
                    "time_steps": self.time_steps,
                    "final_loss": self.history[-1]["loss"] if self.history else None,
                },
                indent=2,
            )
        )
        with paths["csv"].open("w") as fh:
            fh.write("iteration,loss,grad_norm," + ",".join(self.names) + "\n")
            for h in self.history:
                fh.write(
                    f"{h['iteration']},{h['loss']!r},{h['grad_norm']!r},"
                    + ",".join(repr(h["params"][n]) for n in self.names)
                    + "\n"
                )
        if plot:
            paths["png"] = self.plot(folder / "fit.png")
        return paths

    def plot(self, path: str | Path) -> Path:
        """Loss against iteration, and the observable at the start and end against the data."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6))
        a.semilogy(
            [h["iteration"] for h in self.history], [h["loss"] for h in self.history], "o-", ms=3
        )
        a.set_xlabel("iteration")
        a.set_ylabel("loss")
        if self.target is not None and self.model_times is not None:
            b.plot(self.target.times, self.target.values, "k.", label="target")
            b.plot(self.model_times, self.model_initial, "--", label="initial guess")
            b.plot(self.model_times, self.model_final, "-", label="fitted")
            b.set_xlabel("t")
            b.legend()
        b.set_title(", ".join(f"{n} = {v:.6g}" for n, v in self.values.items()))
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        return Path(path)


SCHEDULE_RTOL = 1e-9  # steps this close (relative) count as the same: no further round


def schedule_end(plan, t_last: float) -> float:
    """Where a recorded schedule for data up to ``t_last`` ends: the first output time of a
    run at or after ``t_last`` (a multiple of ``print_interval``, or ``simulated_time``), so
    that its steps are exactly the run's and the data are interpolated between them."""
    k = max(1, math.ceil(t_last / plan.print_interval - 1e-9))
    t_end = float(f"{k * plan.print_interval:.15g}")
    if plan.simulated_time >= t_last:
        t_end = min(t_end, plan.simulated_time)
    return t_end


def fit(
    scene,
    initial: dict[str, float | None],
    target: Target,
    observable: str,
    *,
    optimizer: str = "adam",
    steps: int = 100,
    lr: float = 0.05,
    tol: float = 1e-6,
    gtol: float = 1e-10,
    dt: float | None = None,
    dt_rule: str = HOLD,
    rounds: int = 3,
    checkpoint: str | None = "step",
    window: int | None = None,
    progress: Callable[[dict], None] | None = None,
) -> FitResult:
    """Fit scene parameters so that ``observable`` follows ``target`` (see module docstring).

    ``initial`` maps parameter names to starting values (None: the scene's value).
    ``dt`` fixes the time step (the fixed-dt form). Without it a scene whose equations
    assign ``dt`` is differentiated on its own steps (:mod:`nauticle_jax.schedule`), with
    the rule held fixed (``dt_rule="hold"``) or differentiated (``"differentiate"``): the
    steps are recorded with the starting values, and after the fit with the fitted values;
    if those differ, the fit goes on from there on the new steps, for at most ``rounds``
    schedules in all.
    """
    import optax

    started = time.perf_counter()
    names = list(initial)
    scene = _scene_with_leaves(scene, names)
    params0 = dict(scene.params)
    dtype = scene.program.dtype
    start = {n: float(np.asarray(params0[n]) if (v := initial[n]) is None else v) for n in names}
    log_scale = {n: start[n] > 0 for n in names}
    if optimizer not in ("adam", "lbfgs"):
        raise CaseError(f"unknown optimizer '{optimizer}': use adam or lbfgs")
    if rounds < 1:
        raise CaseError(f"rounds must be at least 1, not {rounds}")
    if dt_rule not in DT_RULES:
        raise CaseError(f"unknown dt rule mode '{dt_rule}': use {' or '.join(DT_RULES)}")
    replay = dt is None and scene.plan.dt_mode == "variable"
    if dt is not None and dt != scene.plan.dt:
        scene = fixed_dt_form(scene, dt)  # built once, before any tracing
    step_dt = scene.plan.dt
    data_all = jnp.asarray(target.values, dtype)
    scale = jnp.maximum(jnp.mean(data_all**2), jnp.finfo(dtype).tiny)
    n_points = len(target.times)
    t_record = schedule_end(scene.plan, float(target.times[-1])) if replay else 0.0

    def to_params(theta):
        p = dict(params0)
        for n in names:
            p[n] = jnp.exp(theta[n]) if log_scale[n] else theta[n]
        return p

    def record(theta) -> StepSchedule:
        with overflow_as_capacity_error():
            return record_schedule(scene, to_params(theta), t_record, scene.state.neighbours)

    theta = {n: jnp.asarray(math.log(start[n]) if log_scale[n] else start[n], dtype) for n in names}
    schedule = record(theta) if replay else None
    result = FitResult(names, start, dict(start), target=target)
    result.time_steps = (
        f"the scene's own steps ({schedule.describe()}; dt rule: {dt_rule})"
        if schedule is not None
        else f"a fixed dt = {step_dt:g}"
    )
    model_initial = None
    last_series = None
    for round_ in range(1, rounds + 1 if replay else 2):
        rollouts: dict[int, tuple] = {}

        def rollout_for(points: int, rollouts=rollouts, schedule=schedule):
            """A rollout just long enough for the first ``points`` target values (cached)."""
            if points not in rollouts:
                t_max = float(target.times[points - 1])
                if schedule is not None:
                    roll = Rollout(
                        scene,
                        schedule=schedule.upto(t_max),
                        dt_rule=dt_rule,
                        observables={"y": observable},
                        checkpoint=checkpoint,
                        window=window,
                    )
                else:
                    roll = Rollout(
                        scene,
                        steps=max(1, int(math.ceil(t_max / step_dt - 1e-9))),
                        observables={"y": observable},
                        checkpoint=checkpoint,
                        window=window,
                    )
                t0 = schedule.start if schedule is not None else 0.0
                rollouts[points] = (roll, np.concatenate([[t0], roll.times]))
            return rollouts[points]

        def series(p, points=n_points, rollout_for=rollout_for):
            roll, _ = rollout_for(points)
            y0 = jnp.asarray(roll.observe(p, roll.initial_state(p))["y"], dtype)
            ys = roll(p)["y"].reshape(-1)
            return jnp.concatenate([y0.reshape(1), ys])

        def loss_upto(theta, points=n_points, rollout_for=rollout_for, series=series):
            """Relative squared error over the first ``points`` target values."""
            _, times = rollout_for(points)
            model = interpolate(times, series(to_params(theta), points), target.times[:points])
            return jnp.sum((model - data_all[:points]) ** 2) / (len(target.times) * scale)

        series_jit = xla.jit(series)
        last_series = (series_jit, rollout_for(n_points)[1])
        if model_initial is None:
            model_initial = np.asarray(series_jit(to_params(theta)))
        theta = _optimise(
            optax,
            result,
            theta,
            loss_upto,
            to_params,
            optimizer=optimizer,
            steps=steps - result.iterations,
            lr=lr,
            tol=tol,
            gtol=gtol,
            progress=progress,
            step_at=_step_at(schedule, step_dt),
            round_=round_,
        )
        if schedule is None:
            break
        again = record(theta)
        if again.same_steps(schedule, SCHEDULE_RTOL):
            result.message += "; the fitted values take the same steps"
            break
        if round_ == rounds or result.iterations >= steps:
            result.converged = False
            result.message += (
                f"; but the fitted values take other steps than those fitted on "
                f"({schedule.difference(again)}, after {round_} schedule(s)): give more "
                "rounds, or differentiate through the dt rule"
            )
            break
        schedule = again
        result.time_steps = (
            f"the scene's own steps, recorded {round_ + 1} times (last with the fitted "
            f"values: {schedule.describe()}; dt rule: {dt_rule})"
        )
    final = to_params(theta)
    result.values = {n: float(np.asarray(final[n])) for n in names}
    result.schedule = schedule
    assert last_series is not None  # one round at least ran
    result.model_times = last_series[1]
    result.model_initial = model_initial
    result.model_final = np.asarray(last_series[0](final))
    result.seconds = time.perf_counter() - started
    return result


def _step_at(schedule: StepSchedule | None, step_dt: float | None):
    """``step_at(t)``: the number of the step that reaches time ``t`` (error messages)."""
    if schedule is not None:
        return lambda t: int(np.searchsorted(schedule.ends, t - 1e-12)) + 1
    assert step_dt is not None  # a fixed-dt scene has its step
    return lambda t: int(math.ceil(t / step_dt - 1e-9))


def _optimise(
    optax,
    result: FitResult,
    theta,
    loss_upto,
    to_params,
    *,
    optimizer: str,
    steps: int,
    lr: float,
    tol: float,
    gtol: float,
    progress,
    step_at,
    round_: int = 1,
):
    """Run the optimiser from ``theta`` for at most ``steps`` updates; rows, the stopping
    reason and the update count go into ``result``. Returns the last ``theta``."""
    target = cast(Target, result.target)
    names = result.names
    loss = xla.jit(lambda th: loss_upto(th))
    if optimizer == "adam":
        opt = optax.adam(lr)
        value_and_grad = xla.jit(jax.value_and_grad(loss))
        adam_update = xla.jit(opt.update)
    else:
        opt = optax.lbfgs()
        value_and_grad = xla.jit(optax.value_and_grad_from_state(loss))
        lbfgs_update = xla.jit(
            lambda g, s, th, v: opt.update(g, s, th, value=v, grad=g, value_fn=loss)
        )
    # optax's initial L-BFGS state holds weakly typed scalars that its updates make strong:
    # without this the second iteration would compile the gradient and the update again
    opt_state = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=x.dtype), opt.init(theta))
    result.converged, result.message = False, ""
    calm = 0
    previous = None
    for it in range(steps + 1):
        with overflow_as_capacity_error():  # an incomplete neighbour list stops the fit
            if optimizer == "lbfgs":
                value, grads = value_and_grad(theta, state=opt_state)
            else:
                value, grads = value_and_grad(theta)
            value = float(value)
        grad_norm = float(jnp.sqrt(sum(jnp.sum(g * g) for g in grads.values())))
        now = to_params(theta)
        current = {n: float(np.asarray(now[n])) for n in names}
        if not math.isfinite(value) or not math.isfinite(grad_norm):
            where = (
                first_nonfinite_gradient(loss_upto, theta, len(target.times))
                if math.isfinite(value)
                else None
            )
            if where is not None:
                name, k = where
                raise GradientError(
                    f"the gradient with respect to '{name}' is not finite once the loss uses "
                    f"the target point at t = {target.times[k]:.6g} (step "
                    f"{step_at(target.times[k])}); the rollout is probably "
                    "chaotic or unstable there: try a windowed loss (--window STEPS), a "
                    "shorter target, or a smaller learning rate"
                )
            raise GradientError(
                f"the loss is not finite at {current}: the rollout diverges "
                "for these values; start closer or lower the learning rate"
            )
        row = {
            "iteration": result.iterations,
            "loss": value,
            "grad_norm": grad_norm,
            "params": current,
            "round": round_,  # which recorded schedule (1 with a fixed dt)
        }
        result.history.append(row)
        if progress is not None:
            progress(row)
        if grad_norm < gtol:
            result.converged, result.message = True, f"gradient norm {grad_norm:.3g} < {gtol:g}"
            break
        if previous is not None and abs(previous - value) <= tol * max(abs(previous), 1e-300):
            calm += 1
            if calm >= 3:
                result.converged = True
                result.message = f"relative loss change below {tol:g} for 3 iterations"
                break
        else:
            calm = 0
        previous = value
        if it == steps:
            result.message = f"stopped after {result.iterations} iterations"
            break
        if optimizer == "lbfgs":
            updates, opt_state = lbfgs_update(grads, opt_state, theta, value)
        else:
            updates, opt_state = adam_update(grads, opt_state, theta)
        theta = optax.apply_updates(theta, updates)
        result.iterations += 1
    return theta
