"""Parameter sweeps: every combination of values run as one vmapped, jitted program.

>>> result = sweep(scene, {"K": np.linspace(0, 24, 25), "ic": [1, 2]}, outputs=["Rbar"])
>>> result.save("out/sweep")                       # sweep.h5, sweep.csv, sweep.png

The swept names must be *parameters* of the scene (constants that decide no shape); a
derived constant is turned into a parameter of its own when swept. Runs are batched with
``jax.vmap`` over the frame function, in chunks that fit in memory; with several devices the
batch axis is sharded over them with ``jax.sharding`` (each device runs its share of the
chunk). Across hosts, call ``jax.distributed.initialize()`` in every process first: the same
code then shards over the global device list (see the README).
"""

from __future__ import annotations

import itertools
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from sfl import parse
from sfl.errors import did_you_mean

from . import population, xla
from .errors import CaseError, StaticParameterError
from .frames import FrameRunner, check_capacity, output_times
from .state import State

MEMORY_FRACTION = 0.25  # of the machine's available memory, for one chunk of runs
STATE_OVERHEAD = 6  # working memory of a frame, in units of the state's size


def parse_values(name: str, text: str) -> np.ndarray:
    """``START:STOP:COUNT`` (inclusive, evenly spaced), ``a,b,c`` or a single number."""
    text = text.strip()
    try:
        if ":" in text:
            parts = text.split(":")
            if len(parts) != 3:
                raise ValueError
            start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
            if count < 1:
                raise ValueError
            return np.linspace(start, stop, count)
        return np.array([float(v) for v in text.split(",") if v.strip()])
    except ValueError:
        raise CaseError(
            f"--param {name}={text}: expected START:STOP:COUNT (e.g. 0:20:41), a "
            "comma-separated list (e.g. 1,2) or one number"
        ) from None


@dataclass
class SweepResult:
    """Swept values against outputs: row k of ``values`` gave ``outputs[name][k]``."""

    names: list[str]
    values: np.ndarray  # (runs, len(names))
    outputs: dict[str, np.ndarray]  # name -> (runs, *shape) at the end
    history: dict[str, np.ndarray]  # name -> (frames, runs, *shape) at every frame
    times: np.ndarray  # (frames,) frame end times
    diverged: np.ndarray  # (runs,) bool
    seconds: float
    chunks: int
    devices: int
    meta: dict[str, Any] = field(default_factory=dict)

    def column(self, name: str) -> np.ndarray:
        """One swept parameter's values, per run."""
        return self.values[:, self.names.index(name)]

    def table(self) -> tuple[list[str], np.ndarray]:
        """Column names and rows: swept values, then every scalar output (vectors flattened)."""
        cols, data = list(self.names), [self.values]
        for name, v in self.outputs.items():
            flat = v.reshape(len(v), -1)
            cols += [name] if flat.shape[1] == 1 else [f"{name}[{i}]" for i in range(flat.shape[1])]
            data.append(flat)
        return cols, np.concatenate(data, axis=1)

    def save(self, folder: str | Path, plot: bool = True) -> dict[str, Path]:
        """Write ``sweep.h5``, ``sweep.csv`` and (if asked) ``sweep.png`` into ``folder``."""
        import h5py

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        paths = {"h5": folder / "sweep.h5", "csv": folder / "sweep.csv"}
        cols, rows = self.table()
        with paths["csv"].open("w") as fh:
            fh.write(",".join(cols) + "\n")
            for row in rows:
                fh.write(",".join(repr(float(x)) for x in row) + "\n")
        with h5py.File(paths["h5"], "w") as f:
            f.attrs["names"] = self.names
            f.attrs["seconds"] = self.seconds
            for k, v in self.meta.items():
                f.attrs[k] = v
            f["values"] = self.values
            f["diverged"] = self.diverged
            f["times"] = self.times
            for name, v in self.outputs.items():
                f[f"outputs/{name}"] = v
            for name, v in self.history.items():
                f[f"history/{name}"] = v
        if plot and self.outputs:
            paths["png"] = self.plot(folder / "sweep.png")
        return paths

    def plot(self, path: str | Path, x: str | None = None, y: str | None = None) -> Path:
        """``y`` (default: the first output) against ``x`` (default: the swept name with the
        most values), one curve per combination of the other swept names (e.g. both initial
        conditions overlaid)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        x = x or max(self.names, key=lambda n: len(np.unique(self.column(n))))
        y = y or next(iter(self.outputs))
        others = [n for n in self.names if n != x]
        fig, ax = plt.subplots(figsize=(5.5, 3.8))
        keys = (
            sorted({tuple(row) for row in self.values[:, [self.names.index(o) for o in others]]})
            if others
            else [()]
        )
        for key in keys:
            sel = np.ones(len(self.values), bool)
            for o, v in zip(others, key):
                sel &= self.column(o) == v
            order = np.argsort(self.column(x)[sel])
            label = ", ".join(f"{o} = {v:g}" for o, v in zip(others, key)) or y
            yv = self.outputs[y][sel].reshape(sel.sum(), -1)[:, 0]
            ax.plot(self.column(x)[sel][order], yv[order], "o-", ms=3, label=label)
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.legend()
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        return Path(path)


def _scene_with_leaves(scene, names: list[str]):
    """The scene, rebuilt so that every swept derived constant is a parameter of its own."""
    from .scene import Scene, apply_overrides

    plan = scene.plan
    for n in names:
        if n in plan.static_constants:
            raise StaticParameterError(
                f"'{n}' decides a shape or a step count (domain, grid, output schedule, a fixed "
                "dt or a kernel), so it cannot be swept in one vmapped program; run the values "
                "one by one with --set"
            )
        if n not in plan.constants:
            kinds = "a variable" if plan.variable(n) else "a field" if plan.field(n) else None
            if kinds:
                raise CaseError(
                    f"'{n}' is {kinds}; only constants can be swept (declare "
                    f"the value to sweep as a constant and use it in '{n}')"
                )
            raise CaseError(
                f"'{n}' is not a constant of the scene{did_you_mean(n, plan.constants)}"
            )
    derived = [n for n in names if n in plan.derived_constants]
    if not derived:
        return scene
    values = {n: repr(float(np.asarray(scene.setup.constant_values[n]))) for n in derived}
    return Scene(apply_overrides(scene.case, values), scene.precision)


def _chunk_size(state: State, runs: int, devices: int) -> int:
    leaves = [x for x in jax.tree_util.tree_leaves(state) if hasattr(x, "nbytes")]
    per_run = max(1, sum(int(x.nbytes) for x in leaves)) * STATE_OVERHEAD
    try:
        available = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        available = 4 << 30
    size = max(1, int(available * MEMORY_FRACTION // per_run))
    size = min(size, runs)
    return max(devices, size // devices * devices)


def _shard(tree, mesh, spec_axes):
    """Put a batched pytree on the mesh, split along its leading (sweep) axis."""
    from jax.sharding import NamedSharding, PartitionSpec

    def put(x, axis):
        if axis is None:
            return jax.device_put(x, NamedSharding(mesh, PartitionSpec()))
        sharding = NamedSharding(mesh, PartitionSpec("sweep"))
        host = np.asarray(x)
        return jax.make_array_from_callback(host.shape, sharding, lambda idx: host[idx])

    return jax.tree_util.tree_map(put, tree, spec_axes, is_leaf=lambda x: x is None)


def sweep(
    scene,
    grid: dict[str, Any],
    outputs: list[str] | None = None,
    *,
    chunk: int | None = None,
    devices: list | None = None,
    simulated_time: float | None = None,
) -> SweepResult:
    """Run ``scene`` for every combination of the values in ``grid``; see the module docstring.

    ``outputs`` are SFL expressions evaluated at every frame and at the end (default: every
    variable the equations write). ``chunk`` caps the runs per vmapped call (default: what
    fits in a quarter of the available memory); ``devices`` defaults to ``jax.devices()``.
    """
    started = time.perf_counter()
    names = list(grid)
    scene = _scene_with_leaves(scene, names)
    plan = scene.plan
    columns = [np.atleast_1d(np.asarray(grid[n], dtype=float)) for n in names]
    values = np.array(list(itertools.product(*columns)), dtype=float).reshape(-1, len(names))
    runs = len(values)
    if outputs is None:
        outputs = [v.name for v in plan.variables if v.written and v.name != "dt"]
    exprs = {o: parse(o) for o in outputs}
    devices = list(jax.devices() if devices is None else devices)
    n_dev = len(devices)
    size = chunk or _chunk_size(scene.state, runs, n_dev)
    size = max(n_dev, math.ceil(size / n_dev) * n_dev)
    t_end = plan.simulated_time if simulated_time is None else simulated_time
    times = output_times(t_end, plan.print_interval)
    key = ("sweep", tuple(outputs), tuple(times))
    runner = scene.frame_runners.get(key)
    if runner is None:  # compiled once per scene, outputs and schedule
        runner = scene.frame_runners[key] = _BatchRunner(scene, exprs, times)
    mesh = None
    if n_dev > 1:
        from jax.sharding import Mesh

        mesh = Mesh(np.array(devices), ("sweep",))
    finals: dict[str, list[np.ndarray]] = {o: [] for o in outputs}
    hist: dict[str, list[np.ndarray]] = {o: [] for o in outputs}
    diverged = []
    chunks = 0
    for lo in range(0, runs, size):
        batch = values[lo : lo + size]
        pad = (-len(batch)) % n_dev
        padded = np.concatenate([batch, np.repeat(batch[-1:], pad, axis=0)]) if pad else batch
        out_final, out_hist, bad = runner.run(padded, names, mesh)
        keep = len(batch)
        for o in outputs:
            finals[o].append(out_final[o][:keep])
            hist[o].append(out_hist[o][:, :keep])
        diverged.append(bad[:keep])
        chunks += 1
    return SweepResult(
        names=names,
        values=values,
        outputs={o: np.concatenate(finals[o]) for o in outputs},
        history={o: np.concatenate(hist[o], axis=1) for o in outputs},
        times=np.asarray(times),
        diverged=np.concatenate(diverged),
        seconds=time.perf_counter() - started,
        chunks=chunks,
        devices=n_dev,
        meta={
            "scene": str(scene.case.file or ""),
            "scene_text": scene.case.text,
            "outputs": list(outputs),
        },
    )


class _BatchRunner:
    """The vmapped frame loop of one scene."""

    def __init__(self, scene, exprs, times):
        self.scene = scene
        self.prog = scene.program
        self.plan = scene.plan
        self.exprs = exprs
        self.times = times
        self.frames = FrameRunner(self.prog, on_overflow="raise")
        nl_axis = 0 if self.plan.r_assigned else None
        self.state_axes = jax.tree_util.tree_map(lambda _: 0, scene.state.replace(neighbours=None))
        self.state_axes = self.state_axes.replace(neighbours=nl_axis)
        self.nl_axis = nl_axis
        self._evaluate_jit = xla.jit(self._evaluate)
        self._init_jit = xla.jit(self._init)
        self._frame = self._frame_fn()

    def _params(self, batch, names):
        params = {}
        b = len(batch)
        for k, v in self.scene.params.items():
            v = np.asarray(v)
            params[k] = np.broadcast_to(v, (b,) + v.shape).copy()
        for i, n in enumerate(names):
            params[n] = np.broadcast_to(
                batch[:, i].reshape((b,) + (1,) * np.ndim(self.scene.params[n])), params[n].shape
            ).astype(params[n].dtype)
        return params

    def _init(self, params):
        nl = self.scene.state.neighbours

        def one(p):
            state = self.prog.init(p, neighbours=nl)
            return state.replace(neighbours=None)

        states = jax.vmap(one)(params)
        if nl is not None:
            if self.nl_axis == 0:
                nl = jax.tree_util.tree_map(
                    lambda x: jnp.broadcast_to(
                        x, (len(jax.tree_util.tree_leaves(params)[0]),) + x.shape
                    ),
                    nl,
                )
            states = states.replace(neighbours=nl)
        return states

    def _evaluate(self, params, states):
        def one(p, s):
            return {
                o: jnp.asarray(self.scene.evaluate_global(e, s, p)) for o, e in self.exprs.items()
            }

        return jax.vmap(one, in_axes=(0, self.state_axes))(params, states)

    def run(self, batch, names, mesh):
        params = self._params(batch, names)
        if mesh is not None:
            params = _shard(params, mesh, jax.tree_util.tree_map(lambda _: 0, params))
        else:
            params = jax.tree_util.tree_map(jnp.asarray, params)
        states = self._init_jit(params)
        hist = {o: [] for o in self.exprs}
        bad = np.zeros(len(batch), bool)
        evaluate, frame_fn = self._evaluate_jit, self._frame
        t = 0.0
        for t_end in self.times:
            states, finite, overflow = frame_fn(params, states, t, t_end)
            needed = states.counters.get(population.NEEDED)
            nl = self.scene.state.neighbours
            check_capacity(
                "a sweep",
                "raise domain.skin or run the values one by one",
                _gather(overflow),
                None if needed is None else _gather(needed),
                self.plan.capacity,
                None if nl is None else nl.capacity,
            )
            bad |= ~_gather(finite)
            values = evaluate(params, states)
            for o in self.exprs:
                hist[o].append(_gather(values[o]))
            t = t_end
        final = {
            o: hist[o][-1] if hist[o] else _gather(evaluate(params, states)[o]) for o in self.exprs
        }
        return (
            final,
            {o: np.stack(v) if v else np.zeros((0, len(batch))) for o, v in hist.items()},
            bad,
        )

    def _frame_fn(self):
        fr, plan, axes = self.frames, self.plan, self.state_axes
        if plan.dt_mode == "fixed":
            from .frames import fixed_steps

            cache = {}

            def run(params, states, t0, t1):
                dts = fixed_steps(t0, t1, plan.dt)
                n = len(dts)
                if n not in cache:

                    def body(p, s, d, a, te):
                        return _strip(fr._frame_fixed(p, s, d, a, te))

                    cache[n] = xla.jit(
                        jax.vmap(body, in_axes=(0, axes, None, None, None), out_axes=(axes, 0, 0))
                    )
                return cache[n](
                    params, states, jnp.asarray(dts, self.prog.dtype), jnp.ones(n, bool), t1
                )

            return run

        vm = xla.jit(
            jax.vmap(
                lambda p, s, te: _strip(fr._frame_variable(p, s, te, jnp.zeros(1))),
                in_axes=(0, axes, None),
                out_axes=(axes, 0, 0),
            )
        )
        return lambda params, states, t0, t1: vm(params, states, t1)


def _strip(frame_out):
    """(state, buffers, finite, overflow) -> (state, finite, overflow)."""
    state, _, finite, overflow = frame_out
    return state, finite, overflow


def _gather(x) -> np.ndarray:
    """A (possibly sharded, possibly multi-host) array on this host."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return np.asarray(multihost_utils.process_allgather(x, tiled=True))
    return np.asarray(x)
