"""The auxiliary sections of features §3.7: ``time_series``, ``background`` and ``script``.

* ``time_series`` sets a variable every step to the piecewise-linear interpolation of a
  table ``t v1 [v2 ...]`` at the step's start time (``jnp.interp``, inside the step). The
  table is read when the scene is loaded. Before the first time it holds the first row,
  after the last time the last row; a row holds as many values as the variable has
  components (the original held at most two and gave the last row before the table).
* ``background`` sets a field every step to the point data of a legacy VTK grid,
  interpolated at each particle's position (inside the step). A grid whose points form a
  full lattice (``STRUCTURED_POINTS``, ``RECTILINEAR_GRID``, or an unstructured grid of
  lattice quads or hexahedra) is interpolated multilinearly; any other unstructured grid
  linearly on its simplices (triangles, tetrahedra; quads and pixels are split into two
  triangles, hexahedra into six tetrahedra around a diagonal), so a linear field is
  reproduced exactly either way. A particle outside the grid gets 0, as ``vtkProbeFilter``
  gives. ``condition`` (one value) says whether the interpolation runs this step,
  ``particle_condition`` (per particle) which particles receive it.
* ``script`` runs ``bash FILE`` on the host after a frame is written, where its condition
  holds, and once at the end of the run; only when the run allows scripts
  (``nauticle run --allow-scripts``).

The plan blocks (:class:`TimeSeriesPlan`, :class:`BackgroundPlan`) hold expressions and an
index into the host data of :class:`~nauticle_jax.plan.Setup` (``time_series``,
``backgrounds``); :func:`prepare` fits that data to the traced shapes once, before any
step is traced.
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from sfl import Expression, SFLShapeError
from sfl.evaluator import describe_shape, evaluate_expression

from .case import Located, ScriptDecl
from .errors import NauticleError
from .population import global_condition

# --- plan blocks -------------------------------------------------------------------------------


@dataclass(frozen=True)
class TimeSeriesPlan:
    """A step block: variable ``variable`` = table ``index`` interpolated at the step's time,
    where ``condition`` (one value) holds."""

    index: int
    variable: str
    condition: Expression
    where: str


@dataclass(frozen=True)
class BackgroundPlan:
    """A step block: field ``field`` = grid ``index`` interpolated at ``position`` (per
    particle), where ``condition`` (one value) and ``particle_condition`` hold."""

    index: int
    field: str
    position: Expression
    condition: Expression
    particle_condition: Expression
    where: str

    def expressions(self):
        """(key, expression) of the block, in evaluation order."""
        return (
            ("condition", self.condition),
            ("position_field", self.position),
            ("particle_condition", self.particle_condition),
        )


# --- time series: the table --------------------------------------------------------------------


def read_time_series(path: Path, at: Located) -> np.ndarray:
    """The table of a ``time_series`` file: ``(rows, 1 + k)`` float64, times in column 0.

    Whitespace- (or comma-) separated numbers, one row per line; blank lines and lines
    starting with ``#`` are skipped. Every row has the same number of columns (at least
    two) and the times increase strictly. Errors name the file and the row (1-based line).
    """
    name = path.name
    try:
        text = path.read_text()
    except OSError as err:
        raise at.error(f"cannot read time series '{name}': {err.strerror}") from None
    rows: list[list[float]] = []
    lines: list[int] = []
    for no, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].replace(",", " ").split()
        if not body:
            continue
        try:
            row = [float(x) for x in body]
        except ValueError:
            bad = next(x for x in body if not _is_number(x))
            raise at.error(f"time series '{name}' line {no}: '{bad}' is not a number") from None
        if not all(np.isfinite(row)):
            raise at.error(f"time series '{name}' line {no}: the row holds NaN or inf")
        if len(row) < 2:
            raise at.error(
                f"time series '{name}' line {no}: a row is 't v1 [v2 ...]', a time and at "
                f"least one value; got {len(row)} number",
            )
        if rows and len(row) != len(rows[0]):
            raise at.error(
                f"time series '{name}' line {no}: {len(row)} numbers, but line {lines[0]} "
                f"has {len(rows[0])}; every row holds a time and the same number of values"
            )
        if rows and not row[0] > rows[-1][0]:
            raise at.error(
                f"time series '{name}' line {no}: time {row[0]:g} does not come after the "
                f"previous row's {rows[-1][0]:g}; times must increase"
            )
        rows.append(row)
        lines.append(no)
    if not rows:
        raise at.error(f"time series '{name}' holds no rows ('t v1 [v2 ...]' per line)")
    return np.asarray(rows, dtype=np.float64)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def interpolate_series(times: jax.Array, values: jax.Array, t: jax.Array) -> jax.Array:
    """Piecewise-linear interpolation of a table at time ``t``.

    ``times`` ``(R,)`` increasing, ``values`` ``(R, k)``, ``t`` a scalar (same units as
    ``times``); returns ``(k,)``. Before ``times[0]`` it is ``values[0]``, after
    ``times[-1]`` ``values[-1]`` (``jnp.interp`` clamps).
    """
    return jax.vmap(lambda column: jnp.interp(t, times, column), in_axes=1)(values)


# --- background: reading the grid --------------------------------------------------------------


@dataclass(frozen=True)
class LatticeGrid:
    """A background on a full lattice: ``axes[i]`` the increasing node coordinates of axis
    ``i`` (``(n_i,)``), ``arrays`` name -> point data ``(n_1, ..., n_d, *component shape)``."""

    axes: tuple[np.ndarray, ...]
    arrays: dict[str, np.ndarray]


@dataclass(frozen=True)
class SimplexGrid:
    """A background on simplices (``d + 1`` vertices each) with a bucket table to find them.

    ``simplices`` ``(S, d+1)`` vertex ids; ``origin`` ``(S, d)`` the first vertex;
    ``inverse`` ``(S, d, d)`` the inverse of the edge matrix (barycentric coordinates
    1..d of ``x`` are ``inverse @ (x - origin)``); ``lower``, ``width`` ``(d,)`` and
    ``counts`` (buckets per axis) define a uniform bucket grid over the mesh's bounding box
    whose flat bucket ``b`` lists the simplices that may contain its points,
    ``members[start[b] : start[b] + size[b]]`` (``start``, ``size`` ``(B,)``);
    ``arrays`` name -> point data ``(P, *component shape)``.
    """

    simplices: np.ndarray
    origin: np.ndarray
    inverse: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    width: np.ndarray
    counts: tuple[int, ...]
    start: np.ndarray
    size: np.ndarray
    members: np.ndarray
    arrays: dict[str, np.ndarray]


BackgroundGrid = LatticeGrid | SimplexGrid

_CELL_DIM = {
    "line": 1,
    "triangle": 2,
    "quad": 2,
    "pixel": 2,
    "tetra": 3,
    "hexahedron": 3,
}
# each cell type as simplices (vertex positions within the cell, VTK order)
_SPLIT = {
    "line": ((0, 1),),
    "triangle": ((0, 1, 2),),
    "quad": ((0, 1, 2), (0, 2, 3)),
    "pixel": ((0, 1, 3), (0, 3, 2)),  # pixel nodes are in lexicographic order
    "tetra": ((0, 1, 2, 3),),
    # six tetrahedra around the diagonal 0-6 (the belt 1, 2, 3, 7, 4, 5 in order)
    "hexahedron": (
        (0, 1, 2, 6),
        (0, 2, 3, 6),
        (0, 3, 7, 6),
        (0, 7, 4, 6),
        (0, 4, 5, 6),
        (0, 5, 1, 6),
    ),
}
_LATTICE_CELLS = {1: {"line"}, 2: {"quad", "pixel"}, 3: {"hexahedron"}}
AXES = "xyz"


def read_background(path: Path, dim: int, at: Located) -> BackgroundGrid:
    """Read a legacy VTK grid (``meshio``) for a ``dim``-D scene: a :class:`LatticeGrid`
    when its points form a full lattice covered by lattice cells, else a
    :class:`SimplexGrid` of its ``dim``-dimensional cells. Lower-dimensional cells (a 3-D
    grid's boundary triangles) are ignored. The coordinates beyond ``dim`` must be constant.
    """
    from meshio import vtk as meshio_vtk  # meshio.read would sys.exit on a bad file

    name = path.name
    try:
        mesh = meshio_vtk.read(str(path))
    except Exception as err:  # meshio raises its own ReadError, ValueError, KeyError...
        raise at.error(
            f"cannot read background '{name}' as a legacy VTK grid: {err}",
            hint="a legacy .vtk file: UNSTRUCTURED_GRID, STRUCTURED_POINTS or RECTILINEAR_GRID",
        ) from None
    points = np.asarray(mesh.points, dtype=np.float64)
    if points.ndim != 2 or len(points) == 0:
        raise at.error(f"background '{name}' has no points")
    for axis in range(dim, points.shape[1]):
        span = np.ptp(points[:, axis])
        if span > 1e-12 * max(1.0, float(np.abs(points).max())):
            raise at.error(
                f"background '{name}' extends along {AXES[axis]} (by {span:g}), but the "
                f"scene is {dim}-D: a {dim}-D scene reads a grid in the first {dim} "
                "coordinate(s) only"
            )
    x = points[:, :dim]
    arrays = _point_arrays(mesh, len(points), name, at)
    blocks = [(c.type, np.asarray(c.data)) for c in mesh.cells if _CELL_DIM.get(c.type) == dim]
    others = sorted({c.type for c in mesh.cells if c.type not in _CELL_DIM and c.type != "vertex"})
    lattice = _lattice(x, blocks, dim, arrays)
    if lattice is not None:
        return lattice
    if not blocks:
        found = ", ".join(sorted({c.type for c in mesh.cells})) or "none"
        want = {1: "lines", 2: "triangles or quads", 3: "tetrahedra or hexahedra"}[dim]
        raise at.error(
            f"background '{name}' has no {dim}-D cells to interpolate in (cells: {found}); "
            f"a {dim}-D scene needs {want}"
        )
    if others:
        print(
            f"note: background '{name}': cells of type {', '.join(others)} are not used "
            "(only lines, triangles, quads, pixels, tetrahedra and hexahedra)",
            file=sys.stderr,
        )
    return _simplex_grid(x, blocks, dim, arrays, name, at)


def _point_arrays(mesh, count: int, name: str, at: Located) -> dict[str, np.ndarray]:
    out = {}
    for key, value in mesh.point_data.items():
        arr = np.asarray(value, dtype=np.float64)
        if arr.ndim == 2 and arr.shape[1] == 1:
            arr = arr[:, 0]
        if len(arr) != count:
            raise at.error(
                f"background '{name}': point array '{key}' has {len(arr)} values for {count} points"
            )
        out[key] = arr
    if not out:
        raise at.error(
            f"background '{name}' has no point data (POINT_DATA with SCALARS or VECTORS) "
            "to interpolate"
        )
    return out


def _lattice(x, blocks, dim, arrays) -> LatticeGrid | None:
    """The grid as a lattice, or None if its points (or cells) do not form a full one."""
    axes = [np.unique(x[:, i]) for i in range(dim)]
    sizes = tuple(len(a) for a in axes)
    if min(sizes) < 2 or int(np.prod(sizes)) != len(x):
        return None
    index = [np.searchsorted(axes[i], x[:, i]) for i in range(dim)]
    flat = np.ravel_multi_index(index, sizes)
    if len(np.unique(flat)) != len(x):
        return None
    cells = sum(len(data) for _, data in blocks)
    if blocks and (
        {kind for kind, _ in blocks} - _LATTICE_CELLS[dim]
        or cells != int(np.prod([n - 1 for n in sizes]))
    ):
        return None
    order = np.argsort(flat)
    return LatticeGrid(
        tuple(axes),
        {k: v[order].reshape(sizes + v.shape[1:]) for k, v in arrays.items()},
    )


def _simplex_grid(x, blocks, dim, arrays, name, at) -> SimplexGrid:
    simplices = np.concatenate(
        [data[:, list(split)] for kind, data in blocks for split in _SPLIT[kind]]
    ).astype(np.int64)
    if simplices.max() >= len(x) or simplices.min() < 0:
        raise at.error(f"background '{name}': a cell refers to a point that does not exist")
    vertices = x[simplices]  # (S, d+1, d)
    origin = vertices[:, 0]
    edges = np.swapaxes(vertices[:, 1:] - origin[:, None], 1, 2)  # columns = edge vectors
    det = np.linalg.det(edges)
    scale = np.ptp(x, axis=0).max() ** dim
    keep = np.abs(det) > 1e-12 * scale
    if not keep.any():
        raise at.error(f"background '{name}': every cell is degenerate (zero size)")
    simplices, vertices, origin, edges = (
        simplices[keep],
        vertices[keep],
        origin[keep],
        edges[keep],
    )
    inverse = np.linalg.inv(edges)
    lower, upper = x.min(axis=0), x.max(axis=0)
    extent = np.maximum(upper - lower, 1e-300)
    # about one simplex per bucket, at most 256 buckets per axis
    h = (np.prod(extent) / len(simplices)) ** (1 / dim)
    counts = np.clip(np.ceil(extent / h), 1, 256).astype(int)
    width = extent / counts
    pad = 1e-6 * extent  # float32 positions may land a little across a bucket edge
    lo_b = np.floor((vertices.min(axis=1) - pad - lower) / width).astype(int)
    hi_b = np.floor((vertices.max(axis=1) + pad - lower) / width).astype(int)
    lo_b, hi_b = np.clip(lo_b, 0, counts - 1), np.clip(hi_b, 0, counts - 1)
    # every (simplex, bucket) pair of the simplices' bounding boxes, vectorised over the
    # simplices for each offset within the widest box
    span = hi_b - lo_b + 1
    pairs_s, pairs_b = [], []
    for offset in np.ndindex(*span.max(axis=0)):
        ok = np.all(np.asarray(offset) < span, axis=1)
        cell = lo_b[ok] + np.asarray(offset)
        pairs_s.append(np.nonzero(ok)[0])
        pairs_b.append(np.ravel_multi_index(tuple(cell.T), tuple(counts)))
    sid, bid = np.concatenate(pairs_s), np.concatenate(pairs_b)
    order = np.lexsort((sid, bid))  # by bucket, then simplex
    sid, bid = sid[order], bid[order]
    per_bucket = np.bincount(bid, minlength=int(np.prod(counts)))
    return SimplexGrid(
        simplices=simplices.astype(np.int32),
        origin=origin,
        inverse=inverse,
        lower=lower,
        upper=upper,
        width=width,
        counts=tuple(int(c) for c in counts),
        start=(np.cumsum(per_bucket) - per_bucket).astype(np.int32),
        size=per_bucket.astype(np.int32),
        members=sid.astype(np.int32),
        arrays=arrays,
    )


def fit_array(
    grid: BackgroundGrid, tshape: tuple[int, ...], dim: int, name: str, field: str, at: Located
) -> tuple[str, np.ndarray]:
    """The point-data array that fills a field of per-particle shape ``tshape``, as values
    ``(points..., numel(tshape))``: the first array (in file order) with exactly that many
    components; else, for a vector or a tensor field, the first 3-vector (its first ``dim``
    components) or 3 x 3 tensor (its leading ``dim x dim`` block), as VTK stores them."""
    numel = int(np.prod(tshape))
    lead = len(grid.axes) if isinstance(grid, LatticeGrid) else 1

    def comps(arr):
        return arr.shape[lead:]

    for key, arr in grid.arrays.items():
        if int(np.prod(comps(arr))) == numel and (comps(arr) == tshape or len(tshape) <= 1):
            return key, arr.reshape(arr.shape[:lead] + (numel,))
    for key, arr in grid.arrays.items():
        if tshape == (dim,) and comps(arr) == (3,):
            return key, arr[..., :dim]
        if tshape == (dim, dim) and comps(arr) == (3, 3):
            return key, arr[..., :dim, :dim].reshape(arr.shape[:lead] + (numel,))
    have = ", ".join(f"'{k}' ({describe_shape(comps(v))})" for k, v in grid.arrays.items())
    raise at.error(
        f"background '{name}' has no point array that fits field '{field}' "
        f"({describe_shape(tshape)}); it has {have}"
    )


# --- background: interpolation in JAX ------------------------------------------------------------


def _tolerance(dtype) -> float:
    """Relative slack of the inside tests: 1e-9 in float64, about 100 ulp in float32."""
    return max(1e-9, 100 * float(jnp.finfo(dtype).eps))


def lattice_interpolate(axes, values, x, outside: float = 0.0) -> jax.Array:
    """Multilinear interpolation on a lattice.

    ``axes``: ``d`` increasing coordinate arrays ``(n_i,)``; ``values``
    ``(n_1, ..., n_d, C)``; ``x`` ``(N, d)`` positions (the grid's length unit). Returns
    ``(N, C)``; a point outside the lattice's box (beyond a relative 1e-9 in float64) gets
    ``outside``.
    """
    n, d = x.shape
    weights, lows = [], []
    inside = jnp.ones((n,), bool)
    for i in range(d):
        u = axes[i]
        tol = _tolerance(x.dtype) * (u[-1] - u[0])
        xi = x[:, i]
        inside &= (xi >= u[0] - tol) & (xi <= u[-1] + tol)
        k = jnp.clip(jnp.searchsorted(u, xi, side="right") - 1, 0, len(u) - 2)
        w = jnp.clip((xi - u[k]) / (u[k + 1] - u[k]), 0.0, 1.0)
        weights.append(w)
        lows.append(k)
    out = jnp.zeros((n, values.shape[-1]), values.dtype)
    for corner in range(2**d):
        idx, wt = [], jnp.ones((n,), values.dtype)
        for i in range(d):
            up = (corner >> i) & 1
            idx.append(lows[i] + up)
            wt = wt * (weights[i] if up else 1 - weights[i])
        out = out + wt[:, None] * values[tuple(idx)]
    return jnp.where(inside[:, None], out, outside)


def simplex_interpolate(grid: dict[str, Any], values, x, outside: float = 0.0) -> jax.Array:
    """Linear interpolation in the simplex that contains each point.

    ``grid`` holds the arrays of a :class:`SimplexGrid` (as JAX arrays), ``values``
    ``(P, C)`` point data, ``x`` ``(N, d)`` positions. Each point looks at the simplices
    of its bucket and takes the first whose barycentric coordinates are all >= -1e-9
    (float64; about -1e-5 in float32);
    the result is ``(N, C)``, ``outside`` where no simplex contains the point.
    """
    counts = grid["counts"]
    d = x.shape[1]
    rel = (x - grid["lower"]) / grid["width"]
    cell = jnp.clip(jnp.floor(rel).astype(jnp.int32), 0, jnp.asarray(counts) - 1)
    flat = jnp.zeros(x.shape[0], jnp.int32)
    for i in range(d):
        flat = flat * counts[i] + cell[:, i]
    width_k = grid["most"]  # the longest bucket list
    slot = jnp.arange(width_k)
    members = grid["members"]
    pick = jnp.minimum(grid["start"][flat][:, None] + slot, members.shape[0] - 1)
    cand = jnp.where(slot < grid["size"][flat][:, None], members[pick], -1)  # (N, K)
    safe = jnp.maximum(cand, 0)
    lam = jnp.einsum("nkij,nkj->nki", grid["inverse"][safe], x[:, None, :] - grid["origin"][safe])
    lam = jnp.concatenate([1 - lam.sum(-1, keepdims=True), lam], axis=-1)  # (N, K, d+1)
    tol = _tolerance(x.dtype)
    slack = tol * (grid["upper"] - grid["lower"])
    in_box = jnp.all((x >= grid["lower"] - slack) & (x <= grid["upper"] + slack), axis=1)
    hit = (cand >= 0) & (lam.min(-1) >= -tol) & in_box[:, None]
    first = jnp.argmax(hit, axis=1)
    rows = jnp.arange(x.shape[0])
    weights = lam[rows, first]  # (N, d+1)
    vertices = grid["simplices"][safe[rows, first]]  # (N, d+1)
    out = jnp.einsum("nv,nvc->nc", weights, values[vertices])
    return jnp.where(hit.any(axis=1)[:, None], out, outside)


# --- preparing and applying the blocks ------------------------------------------------------------


@dataclass
class Prepared:
    """Host data of the auxiliary blocks, fitted to the traced shapes (see :func:`prepare`)."""

    series: dict[int, tuple[np.ndarray, np.ndarray, tuple[int, ...]]]  # times, values, tshape
    backgrounds: dict[int, tuple[BackgroundGrid, np.ndarray, tuple[int, ...]]]


def prepare(plan, setup) -> Prepared:
    """Fit the tables and grids of ``setup`` to the plan's shapes (after ``with_shapes``).

    A time series must hold one value per component of its variable; a background must
    have a point array that fits its field. Errors name the YAML path of ``interpolate_to``.
    """
    series, backgrounds = {}, {}
    for block in plan.schedule:
        if isinstance(block, TimeSeriesPlan):
            table, path, at = setup.time_series[block.index]
            spec = plan.variable(block.variable)
            numel = int(np.prod(spec.tshape))
            k = table.shape[1] - 1
            if k != numel:
                raise at.error(
                    f"time series '{path.name}' holds {k} value{'s' if k != 1 else ''} per "
                    f"row, but variable '{block.variable}' is {describe_shape(spec.tshape)} "
                    f"({numel} value{'s' if numel != 1 else ''}): a row is 't' and then "
                    f"{numel} value{'s' if numel != 1 else ''}"
                )
            series[block.index] = (table[:, 0], table[:, 1:], spec.tshape)
        elif isinstance(block, BackgroundPlan):
            grid, path, at = setup.backgrounds[block.index]
            spec = plan.field(block.field)
            _, values = fit_array(grid, spec.tshape, plan.dim, path.name, block.field, at)
            backgrounds[block.index] = (grid, values, spec.tshape)
    return Prepared(series, backgrounds)


def apply_time_series(program, ctx, block: TimeSeriesPlan) -> None:
    """Set the block's variable to its table at the step's start time (where the condition
    holds)."""
    times, values, tshape = program.auxiliary.series[block.index]
    dtype = program.dtype
    t = jnp.asarray(ctx.state.time, dtype)
    new = interpolate_series(jnp.asarray(times, dtype), jnp.asarray(values, dtype), t)
    active = global_condition(ctx, block.condition, block.where + ".condition")
    program._assign(ctx, block.variable, "variable", new.reshape(tshape), active)


def apply_background(program, ctx, block: BackgroundPlan) -> None:
    """Set the block's field at every particle to the grid's data at its position (where
    ``condition`` and ``particle_condition`` hold; 0 outside the grid)."""
    grid, values, tshape = program.auxiliary.backgrounds[block.index]
    dtype, dim = program.dtype, program.plan.dim
    active = global_condition(ctx, block.condition, block.where + ".condition")
    ctx.per_particle = True
    where = block.where + ".position_field"
    pos = evaluate_expression(block.position, ctx, where=where)
    want = () if dim == 1 else (dim,)
    if pos.tshape != want:
        raise SFLShapeError.covering(
            block.position,
            f"a position has {describe_shape(want)}, but this gives {describe_shape(pos.tshape)}",
            where,
        )
    x = jnp.asarray(ctx.per_particle_data(pos), dtype).reshape(-1, dim)
    where = block.where + ".particle_condition"
    ctx.per_particle = True
    pc = evaluate_expression(block.particle_condition, ctx, where=where)
    if pc.tshape != ():
        raise SFLShapeError.covering(
            block.particle_condition,
            f"a condition must be a scalar, but this gives {describe_shape(pc.tshape)}",
            where,
        )
    mask = (jnp.asarray(ctx.per_particle_data(pc)).reshape(x.shape[0]) != 0) & active
    vals = jnp.asarray(values, dtype)
    if isinstance(grid, LatticeGrid):
        axes = [jnp.asarray(a, dtype) for a in grid.axes]
        new = lattice_interpolate(axes, vals, x)
    else:
        arrays = {
            "counts": grid.counts,
            "lower": jnp.asarray(grid.lower, dtype),
            "upper": jnp.asarray(grid.upper, dtype),
            "width": jnp.asarray(grid.width, dtype),
            "start": jnp.asarray(grid.start),
            "size": jnp.asarray(grid.size),
            "members": jnp.asarray(grid.members),
            "most": max(1, int(grid.size.max())),
            "inverse": jnp.asarray(grid.inverse, dtype),
            "origin": jnp.asarray(grid.origin, dtype),
            "simplices": jnp.asarray(grid.simplices),
        }
        new = simplex_interpolate(arrays, vals, x)
    program._assign(ctx, block.field, "field", new.reshape((x.shape[0],) + tshape), mask)


def describe_blocks(scene) -> list[str]:
    """Lines for ``nauticle plan``: the scene's time series, backgrounds and scripts."""
    lines = []
    setup = scene.setup
    for b in scene.plan.schedule:
        if isinstance(b, TimeSeriesPlan):
            table, path, _ = setup.time_series[b.index]
            lines.append(
                f"  time_series (every step, before the equations): {b.variable} = '{path.name}' "
                f"({len(table)} rows, t {table[0, 0]:g} .. {table[-1, 0]:g}) at the step's start "
                f"time, where {b.condition}"
            )
        elif isinstance(b, BackgroundPlan):
            grid, path, _ = setup.backgrounds[b.index]
            how = (
                "lattice, multilinear"
                if isinstance(grid, LatticeGrid)
                else f"{len(grid.simplices)} simplices, linear"
            )
            lines.append(
                f"  background (every step, before the equations): {b.field} = '{path.name}' "
                f"({how}) at {b.position}, when {b.condition}, where {b.particle_condition}"
            )
    for decl in scene.case.scripts:
        lines.append(
            f"  script: bash {decl.file.name} after each frame where {decl.condition.text}, and "
            "at the end (host; only with --allow-scripts)"
        )
    return lines


# --- scripts ---------------------------------------------------------------------------------------


class ScriptError(NauticleError):
    """A ``script`` of the scene failed, or scripts were not allowed."""


def refuse_scripts(case) -> None:
    """Raise the error a run gives when the scene has ``script`` blocks but scripts are not
    allowed."""
    decl = case.scripts[0]
    raise decl.at.error(
        f"this scene runs shell scripts (simulation.script: bash {decl.file.name}); scripts "
        "run only when allowed",
        hint="run with `nauticle run --allow-scripts` (Python: scene.run(..., "
        "allow_scripts=True)) if you trust this scene",
    )


class ScriptRunner:
    """Runs the scene's ``script`` blocks on the host: after each written frame where the
    condition holds (``write_case`` is 1 there: a frame ends on an output step), and once
    at the end of the run (``write_case`` 0), as the original does after its last step.

    ``bash FILE`` runs in ``cwd`` (the output folder, or the scene's folder) with
    ``NAUTICLE_TIME``, ``NAUTICLE_FRAME`` and ``NAUTICLE_OUTPUT`` set. A script that exits
    non-zero stops the run with a :class:`ScriptError` (frames written so far are kept).
    """

    def __init__(self, scene, params, out_dir: Path | None):
        self.scene = scene
        self.params = params
        self.out_dir = out_dir
        self.cwd = (out_dir if out_dir is not None else scene.case.folder).resolve()

    def condition(self, decl: ScriptDecl, state, write_case: float) -> bool:
        """The block's condition on ``state`` (one value; a per-particle value is read at
        the first living particle, as the original reads particle 0)."""
        return bool(_script_condition(self.scene, self.params, decl, state, write_case))

    def after_frame(self, state, index: int | None, write_case: float = 1.0) -> None:
        """Run every script whose condition holds on ``state``."""
        for decl in self.scene.case.scripts:
            if self.condition(decl, state, write_case):
                self.run(decl, float(state.time), index)

    def run(self, decl: ScriptDecl, time: float, index: int | None) -> None:
        """Run one script now."""
        env = dict(os.environ)
        env.update(
            NAUTICLE_TIME=repr(time),
            NAUTICLE_FRAME="" if index is None else str(index),
            NAUTICLE_OUTPUT="" if self.out_dir is None else str(self.out_dir.resolve()),
        )
        sys.stdout.flush()
        proc = subprocess.run(
            ["bash", str(decl.file.resolve())], cwd=self.cwd, env=env, check=False
        )
        if proc.returncode != 0:
            raise ScriptError(
                f"{decl.at.describe()}: script '{decl.file.name}' exited with status "
                f"{proc.returncode} at t = {time:g}; the run stops here (frames written so far "
                "are kept; continue with --resume)"
            )


def _script_condition(scene, params, decl: ScriptDecl, state, write_case: float):
    prog = scene.program
    wc = jnp.asarray(write_case, prog.dtype)
    ctx = prog.context(params, state, write_case=wc, pairs=False)
    return global_condition(ctx, decl.condition.expr, decl.condition.at.describe())


def check_scripts(scene) -> None:
    """Trace every script condition abstractly: unknown symbols and shapes surface at load."""
    for decl in scene.case.scripts:
        jax.eval_shape(
            lambda s, decl=decl: _script_condition(scene, scene.params, decl, s, 1.0),
            scene.probe_state,
        )
