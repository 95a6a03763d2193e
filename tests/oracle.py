"""Helpers shared by the brute-force oracles of the tests."""

from __future__ import annotations

import numpy as np


def mirror_images(x: np.ndarray, lower: float = 0.0, upper: float = 1.0):
    """Every point of ``x`` ``(N, d)`` and its mirror images across the walls at ``lower`` and
    ``upper`` on every axis (x -> 2 lower - x, x -> 2 upper - x; corner images included):
    ``(positions (3^d N, d), index of the point each one copies (3^d N,))``."""
    pos, src = x, np.arange(len(x))
    for axis in range(x.shape[1]):
        low, high = pos.copy(), pos.copy()
        low[:, axis] = 2 * lower - pos[:, axis]
        high[:, axis] = 2 * upper - pos[:, axis]
        pos = np.concatenate([pos, low, high])
        src = np.concatenate([src] * 3)
    return pos, src
