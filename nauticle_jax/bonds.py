"""Bonded pairs on the host: read and check the files of ``particle_system.springs``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class BondData:
    """The bonds of a scene: ``first``/``second`` ``(B,)`` int32 particle ids (0-based, in
    the order the grids create the particles), and per-bond ``initial_length`` (length
    units), ``strength`` (force per length) and ``damping`` (force per velocity), ``(B,)``
    float64; ``source`` names the connectivity file."""

    first: np.ndarray
    second: np.ndarray
    initial_length: np.ndarray
    strength: np.ndarray
    damping: np.ndarray
    source: str


def _read(path: Path, at, what: str) -> np.ndarray:
    try:
        return np.loadtxt(path, ndmin=2, dtype=np.float64)
    except (OSError, ValueError) as err:
        raise at.error(
            f"cannot read the {what} file '{path.name}': {err}",
            hint="a plain text file of numbers, one row per bond ('#' starts a comment)",
        ) from None


def _per_bond(value, count: int, at, what: str) -> np.ndarray | None:
    """One number for every bond, or a one-column file with ``count`` rows."""
    if value is None:
        return None
    if isinstance(value, float):
        return np.full(count, value)
    data = _read(value, at, what)
    if data.shape[1] != 1 or data.shape[0] != count:
        raise at.error(
            f"the {what} file '{value.name}' has {data.shape[0]} rows of {data.shape[1]} "
            f"columns; the connectivity has {count} bonds",
            hint="one value per row, one row per bond, in the order of the connectivity file",
        )
    return data[:, 0]


def load_bonds(decl, positions: np.ndarray | None, plan) -> BondData:
    """Read and check the bonds of a :class:`~nauticle_jax.case.SpringsDecl`.

    ``positions`` ``(N, d)`` are the initial particles (default lengths); ids must be in
    ``[0, N)`` and the two ends of a bond different. Errors name the file and row.
    """
    at = decl.at
    pairs = _read(decl.connectivity, at, "connectivity")
    name = decl.connectivity.name
    if pairs.size == 0:
        raise at.error(f"the connectivity file '{name}' lists no bonds")
    if pairs.shape[1] != 2:
        raise at.error(
            f"the connectivity file '{name}' has {pairs.shape[1]} columns; it needs 2 "
            "(the ids of the two particles of each bond)"
        )
    n = plan.n
    bad = np.flatnonzero(
        (pairs != np.round(pairs)).any(axis=1)
        | (pairs < 0).any(axis=1)
        | (pairs >= n).any(axis=1)
        | (pairs[:, 0] == pairs[:, 1])
    )
    if bad.size:
        row = int(bad[0])
        raise at.error(
            f"bond {row} of '{name}' joins {pairs[row, 0]:g} and {pairs[row, 1]:g}: ids must be "
            f"different integers in [0, {n}) ({bad.size} such rows)",
            hint="ids are 0-based, in the order the grids create the particles",
        )
    first, second = pairs[:, 0].astype(np.int32), pairs[:, 1].astype(np.int32)
    count = len(first)
    length = _per_bond(decl.initial_length, count, at, "initial_length")
    if length is None:
        r = np.asarray(positions, np.float64).reshape(n, -1)
        diff = np.asarray(plan.domain.displacement(r[second], r[first]))
        length = np.linalg.norm(diff, axis=-1)
    strength = _per_bond(decl.strength, count, at, "strength")
    damping = _per_bond(decl.damping, count, at, "damping")
    assert strength is not None and damping is not None  # required keys (case.py)
    return BondData(first, second, length, strength, damping, str(decl.connectivity))
