"""Fitting scene constants to a measured time series by gradient descent (optax).

>>> target = read_target("energy.csv")                  # columns: time, value
>>> result = fit(scene, {"nu": 0.01}, target, "fsum(mass*transpose(v)*v)/2/E0", dt=3e-4)
>>> result.values["nu"], result.save("out/fit")

The loss is the relative mean squared error between the observable, recorded at every step
of a differentiable rollout (:mod:`nauticle_jax.rollout`) and interpolated to the target's
times, and the target: ``mean((model - data)^2) / mean(data^2)``. Parameters with a
positive starting value are optimised through their logarithm (scale-free steps, and they
stay positive). Optimisers: ``adam`` (optax.adam) and ``lbfgs`` (optax.lbfgs with its zoom
line search). The fit stops after ``steps`` iterations, or when the relative change of the
loss stays below ``tol`` for three iterations, or the gradient norm falls below ``gtol``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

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
                    "iterations": len(self.history),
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
    checkpoint: str | None = "step",
    window: int | None = None,
    progress: Callable[[dict], None] | None = None,
) -> FitResult:
    """Fit scene parameters so that ``observable`` follows ``target`` (see module docstring).

    ``initial`` maps parameter names to starting values (None: the scene's value).
    ``dt`` fixes the time step (required for scenes whose equations assign ``dt``).
    """
    import optax

    started = time.perf_counter()
    names = list(initial)
    scene = _scene_with_leaves(scene, names)
    params0 = dict(scene.params)
    dtype = scene.program.dtype
    start = {n: float(np.asarray(params0[n]) if (v := initial[n]) is None else v) for n in names}
    log_scale = {n: start[n] > 0 for n in names}
    if dt is None and scene.plan.dt_mode == "variable":
        Rollout(scene, steps=1, observables=[observable])  # raises the variable-dt advice
    if dt is not None and dt != scene.plan.dt:
        scene = fixed_dt_form(scene, dt)  # built once, before any tracing
    step_dt = scene.plan.dt
    data_all = jnp.asarray(target.values, dtype)
    scale = jnp.maximum(jnp.mean(data_all**2), jnp.finfo(dtype).tiny)
    rollouts: dict[int, tuple] = {}
    n_points = len(target.times)

    def rollout_for(points: int):
        """A rollout just long enough for the first ``points`` target values (cached)."""
        if points not in rollouts:
            t_max = float(target.times[points - 1])
            n_steps = max(1, int(math.ceil(t_max / step_dt - 1e-9)))
            roll = Rollout(
                scene,
                steps=n_steps,
                observables={"y": observable},
                checkpoint=checkpoint,
                window=window,
            )
            rollouts[points] = (roll, np.concatenate([[0.0], roll.times]))
        return rollouts[points]

    def series(p, points=n_points):
        roll, _ = rollout_for(points)
        y0 = jnp.asarray(roll.observe(p, roll.initial_state(p))["y"], dtype)
        ys = roll(p)["y"].reshape(-1)
        return jnp.concatenate([y0.reshape(1), ys])

    def to_params(theta):
        p = dict(params0)
        for n in names:
            p[n] = jnp.exp(theta[n]) if log_scale[n] else theta[n]
        return p

    def loss_upto(theta, points=n_points):
        """Relative squared error over the first ``points`` target values."""
        _, times = rollout_for(points)
        model = interpolate(times, series(to_params(theta), points), target.times[:points])
        return jnp.sum((model - data_all[:points]) ** 2) / (len(target.times) * scale)

    loss = xla.jit(lambda th: loss_upto(th))
    theta = {n: jnp.asarray(math.log(start[n]) if log_scale[n] else start[n], dtype) for n in names}
    series_jit = xla.jit(series)
    model_initial = np.asarray(series_jit(to_params(theta)))
    if optimizer == "adam":
        opt = optax.adam(lr)
        value_and_grad = xla.jit(jax.value_and_grad(loss))
        adam_update = xla.jit(opt.update)
    elif optimizer == "lbfgs":
        opt = optax.lbfgs()
        value_and_grad = xla.jit(optax.value_and_grad_from_state(loss))
        lbfgs_update = xla.jit(
            lambda g, s, th, v: opt.update(g, s, th, value=v, grad=g, value_fn=loss)
        )
    else:
        raise CaseError(f"unknown optimizer '{optimizer}': use adam or lbfgs")
    opt_state = opt.init(theta)
    result = FitResult(names, start, dict(start), target=target)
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
                    f"{int(math.ceil(target.times[k] / step_dt))}); the rollout is probably "
                    "chaotic or unstable there: try a windowed loss (--window STEPS), a "
                    "shorter target, or a smaller learning rate"
                )
            raise GradientError(
                f"the loss is not finite at {current}: the rollout diverges "
                "for these values; start closer or lower the learning rate"
            )
        row = {"iteration": it, "loss": value, "grad_norm": grad_norm, "params": current}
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
            result.message = f"stopped after {steps} iterations"
            break
        if optimizer == "lbfgs":
            updates, opt_state = lbfgs_update(grads, opt_state, theta, value)
        else:
            updates, opt_state = adam_update(grads, opt_state, theta)
        theta = optax.apply_updates(theta, updates)
    final = to_params(theta)
    result.values = {n: float(np.asarray(final[n])) for n in names}
    result.model_times = rollout_for(len(target.times))[1]
    result.model_initial = model_initial
    result.model_final = np.asarray(series_jit(final))
    result.seconds = time.perf_counter() - started
    return result
