"""Particle generation: lattices from ``grid`` blocks and points read from text files (features §3.3).

Two deliberate differences from the original, listed in the README:

* ``goffset``: the original changes the node count and spacing for a non-zero offset but
  forgets to move the nodes. Here a non-zero offset ``o`` on an axis puts the first and last
  node *exactly* ``o`` inside the block: ``n = floor((s - 2o)/d) + 1`` nodes at
  ``gpos + o + k (s - 2o)/(n - 1)``. With ``o = 0`` the lattice is cell-centred as in the
  original: ``n = floor(s/d)`` nodes at ``gpos + (k + 1/2) s/n``.
* The node count uses ``floor(s/d + 1e-6)``, so ``gsize: 0.3, gip_dist: 0.1`` gives 3 nodes;
  the original's truncation of ``0.3/0.1 = 2.9999999999999996`` loses a layer.

Nodes are ordered lexicographically with the first axis outermost, as the original.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

EPS = 1e-6


def axis_nodes(gpos: float, gsize: float, gip_dist: float, goffset: float) -> np.ndarray:
    """Node coordinates along one axis of a grid block (float64, sorted)."""
    if gip_dist <= 0:
        raise ValueError(f"gip_dist must be positive, got {gip_dist:g}")
    if gsize < 0:
        raise ValueError(f"gsize must not be negative, got {gsize:g}")
    if abs(goffset) > gip_dist * EPS:
        span = gsize - 2 * goffset
        if span < 0:
            raise ValueError(f"goffset {goffset:g} is more than half of gsize {gsize:g}")
        n = int(np.floor(span / gip_dist + EPS)) + 1
        if n == 1:
            return np.array([gpos + gsize / 2])
        return gpos + goffset + np.arange(n) * (span / (n - 1))
    n = int(np.floor(gsize / gip_dist + EPS))
    if n == 0:
        return np.zeros(0)
    spacing = gsize / n
    return gpos + (np.arange(n) + 0.5) * spacing


def lattice(gpos, gsize, gip_dist, goffset) -> np.ndarray:
    """All nodes of a grid block, shape (n, d), first axis outermost."""
    axes = [
        axis_nodes(float(p), float(s), float(h), float(o))
        for p, s, h, o in zip(gpos, gsize, gip_dist, goffset)
    ]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.reshape(-1) for m in mesh], axis=-1)


def read_points(path: Path, dim: int) -> np.ndarray:
    """Points from a whitespace-delimited text file with exactly ``dim`` columns, shape (n, dim)."""
    try:
        data = np.loadtxt(path, ndmin=2, dtype=np.float64)
    except ValueError as err:
        raise ValueError(f"'{path.name}' is not a table of numbers: {err}") from None
    if data.size and data.shape[1] != dim:
        raise ValueError(
            f"'{path.name}' has {data.shape[1]} columns; a {dim}-D scene needs "
            f"exactly {dim} (one particle per row)"
        )
    return data.reshape(-1, dim)


def read_table(path: Path, rows: int, cols: int) -> np.ndarray:
    """A field's values from a text file: ``rows`` lines of ``cols`` numbers, shape (rows, cols)."""
    try:
        data = np.loadtxt(path, ndmin=2, dtype=np.float64)
    except ValueError as err:
        raise ValueError(f"'{path.name}' is not a table of numbers: {err}") from None
    if data.shape != (rows, cols):
        raise ValueError(
            f"'{path.name}' holds {data.shape[0]} rows of {data.shape[1]} numbers; "
            f"expected {rows} rows (one per particle) of {cols}"
        )
    return data
