"""The simulation domain: an axis-aligned box with one boundary kind per axis.

A :class:`Domain` is static configuration (Python floats and strings, hashable), so it can be
closed over or passed as a static argument to ``jax.jit``. Its two array functions,
:meth:`Domain.displacement` and :meth:`Domain.wrap`, are pure and jittable.

Boundary kinds (the integer codes are those of the original Nauticle, ``pmDomain``):

``"periodic"`` (0)
    The axis wraps around: distances use the minimum image, :meth:`Domain.wrap` maps positions
    back into ``[lower, upper)`` and counts the jumps.
``"symmetric"`` (1)
    A mirror wall at ``lower`` and at ``upper``. Particles near a wall get mirror ghosts (built by
    :mod:`nauticle_jax.neighbours`); distances across the axis are plain differences.
    :meth:`Domain.wrap` *reflects* a particle that crossed a wall back inside
    (``x -> 2*upper - x`` or ``x -> 2*lower - x``). **Difference from the original:**
    ``pmParticle_system::restrict_particles`` wraps periodically on symmetric axes too, which
    teleports a particle that crosses one wall to the opposite wall.
``"cutoff"`` (2)
    Free space. Distances are plain differences; :meth:`Domain.wrap` marks particles outside
    ``[lower, upper)`` as dead (the original deletes them).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["BOUNDARY_KINDS", "PERIODIC", "SYMMETRIC", "CUTOFF", "Domain"]

BOUNDARY_KINDS = ("periodic", "symmetric", "cutoff")  # codes 0, 1, 2 as in the original
PERIODIC, SYMMETRIC, CUTOFF = 0, 1, 2


def _kind_name(kind) -> str:
    """Normalise a boundary kind given as a name or an integer code to its name."""
    if isinstance(kind, (int, np.integer)) and not isinstance(kind, bool):
        if 0 <= int(kind) < len(BOUNDARY_KINDS):
            return BOUNDARY_KINDS[int(kind)]
        raise ValueError(f"unknown boundary code {kind!r}; expected 0, 1 or 2 ({BOUNDARY_KINDS})")
    if isinstance(kind, str) and kind in BOUNDARY_KINDS:
        return kind
    raise ValueError(f"unknown boundary kind {kind!r}; expected one of {BOUNDARY_KINDS}")


@dataclass(frozen=True)
class Domain:
    """An axis-aligned box ``[lower, upper)`` with a boundary kind per axis.

    Attributes:
        lower: lower corner, one float per axis (length units).
        upper: upper corner, one float per axis; ``upper > lower`` on every axis.
        boundary: one of ``BOUNDARY_KINDS`` per axis; integer codes 0/1/2 are accepted and
            normalised to names. Kinds may be mixed freely.

    The dimension is 1, 2 or 3. All fields are normalised to tuples of Python floats / strings,
    so a ``Domain`` is hashable and can be a static ``jit`` argument.
    """

    lower: tuple[float, ...]
    upper: tuple[float, ...]
    boundary: tuple[str, ...]

    def __post_init__(self):
        lower = tuple(float(x) for x in np.atleast_1d(np.asarray(self.lower, dtype=float)))
        upper = tuple(float(x) for x in np.atleast_1d(np.asarray(self.upper, dtype=float)))
        boundary = self.boundary
        if isinstance(boundary, (str, int, np.integer)):
            boundary = (boundary,)
        boundary = tuple(_kind_name(b) for b in boundary)
        if not (len(lower) == len(upper) == len(boundary)):
            raise ValueError(
                f"lower, upper and boundary must have one entry per axis; got "
                f"{len(lower)}, {len(upper)} and {len(boundary)}"
            )
        if not 1 <= len(lower) <= 3:
            raise ValueError(f"the domain must be 1-, 2- or 3-dimensional; got {len(lower)} axes")
        for a, (lo, hi) in enumerate(zip(lower, upper)):
            if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
                raise ValueError(f"axis {a}: need finite lower < upper; got [{lo}, {hi})")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        object.__setattr__(self, "boundary", boundary)

    # ------------------------------------------------------------------ static properties
    @property
    def dim(self) -> int:
        """Number of spatial axes (1, 2 or 3)."""
        return len(self.lower)

    @property
    def length(self) -> tuple[float, ...]:
        """Box side lengths ``upper - lower`` per axis (length units)."""
        return tuple(hi - lo for lo, hi in zip(self.lower, self.upper))

    @property
    def codes(self) -> tuple[int, ...]:
        """Boundary kinds as the original's integer codes (0 periodic, 1 symmetric, 2 cutoff)."""
        return tuple(BOUNDARY_KINDS.index(b) for b in self.boundary)

    @property
    def periodic_axes(self) -> tuple[bool, ...]:
        """Per-axis flag: is the axis periodic?"""
        return tuple(b == "periodic" for b in self.boundary)

    @property
    def symmetric_axes(self) -> tuple[bool, ...]:
        """Per-axis flag: does the axis have mirror walls?"""
        return tuple(b == "symmetric" for b in self.boundary)

    @property
    def cutoff_axes(self) -> tuple[bool, ...]:
        """Per-axis flag: is the axis open (particles leaving are deactivated)?"""
        return tuple(b == "cutoff" for b in self.boundary)

    # ------------------------------------------------------------------ array functions
    def displacement(self, ra, rb):
        """Displacement ``ra - rb`` with the minimum image on periodic axes.

        Args:
            ra, rb: positions, shapes broadcastable to ``(..., d)`` (length units).

        Returns:
            ``(..., d)`` array in the positions' dtype: on periodic axes the component is
            reduced to ``[-L/2, L/2]`` (``L`` = box length); on symmetric and cutoff axes it is the
            plain difference. Jittable and differentiable.
        """
        dr = jnp.asarray(ra) - jnp.asarray(rb)
        per = np.asarray(self.periodic_axes)
        if not per.any():
            return dr
        length = jnp.asarray(self.length, dtype=dr.dtype)
        return jnp.where(per, dr - length * jnp.round(dr / length), dr)

    def wrap(self, r, alive=None):
        """Restrict particles to the box after they moved.

        Per axis kind:

        * periodic: ``x -> x - n*L`` with the integer ``n`` that puts ``x`` in ``[lower, upper)``;
          ``n`` is returned in ``jumps`` so that the unwrapped position is
          ``r_wrapped + jumps_total * L`` (accumulate ``jumps`` into a ``periodic_jump`` field);
        * symmetric: reflect a particle that crossed a wall, ``x -> 2*upper - x`` or
          ``x -> 2*lower - x`` (then clipped into ``[lower, upper)``); ``jumps`` is 0. Only
          positions are reflected: flipping the velocity is the caller's business.
          (The original wraps periodically here; see the module docstring.)
        * cutoff: positions are kept; a particle outside ``[lower, upper)`` becomes dead.

        Args:
            r: ``(N, d)`` positions (length units).
            alive: ``(N,)`` bool, or ``None`` for all alive. Dead particles are left untouched
                (their jumps are 0).

        Returns:
            ``(r_wrapped (N, d) same dtype, alive (N,) bool, jumps (N, d) int32)``. Jittable.
        """
        r = jnp.asarray(r)
        n = r.shape[0]
        alive = jnp.ones((n,), bool) if alive is None else jnp.asarray(alive, bool)
        lower = jnp.asarray(self.lower, dtype=r.dtype)
        upper = jnp.asarray(self.upper, dtype=r.dtype)
        length = jnp.asarray(self.length, dtype=r.dtype)
        # largest representable value below upper, per axis: [lower, upper) is half-open
        below_upper = jnp.nextafter(upper, lower)
        per = np.asarray(self.periodic_axes)
        sym = np.asarray(self.symmetric_axes)
        cut = np.asarray(self.cutoff_axes)
        live = alive[:, None]

        # periodic: whole box lengths
        n_jump = jnp.floor((r - lower) / length)
        n_jump = jnp.where(per & live, n_jump, 0.0)
        r_per = r - n_jump * length
        # guard against rounding putting a wrapped value on the upper face
        over = r_per >= upper
        r_per = jnp.where(over, r_per - length, r_per)
        n_jump = n_jump + jnp.where(per & live & over, 1.0, 0.0)
        r_per = jnp.clip(r_per, lower, below_upper)

        # symmetric: mirror back inside
        r_sym = jnp.where(r >= upper, 2.0 * upper - r, r)
        r_sym = jnp.where(r_sym < lower, 2.0 * lower - r_sym, r_sym)
        r_sym = jnp.clip(r_sym, lower, below_upper)

        r_new = jnp.where(per, r_per, jnp.where(sym, r_sym, r))
        r_new = jnp.where(live, r_new, r)

        inside = (r >= lower) & (r < upper)
        inside_cut = jnp.all(jnp.where(cut, inside, True), axis=1)
        alive_new = alive & inside_cut
        return r_new, alive_new, n_jump.astype(jnp.int32)

    def mirror(self, r, code):
        """Mirror image of positions for one mirror pattern (helper for ghosts and tests).

        Args:
            r: ``(..., d)`` positions.
            code: per-axis tuple of ints: 0 = not mirrored, -1 = mirrored about ``lower``,
                +1 = mirrored about ``upper``.

        Returns:
            ``(..., d)`` array: ``2*lower - x`` / ``2*upper - x`` on mirrored axes, ``x`` elsewhere.
        """
        r = jnp.asarray(r)
        sign = np.array([-1.0 if c else 1.0 for c in code])
        offset = np.array(
            [
                2 * lo if c < 0 else (2 * hi if c > 0 else 0.0)
                for c, lo, hi in zip(code, self.lower, self.upper)
            ]
        )
        return r * jnp.asarray(sign, r.dtype) + jnp.asarray(offset, r.dtype)


jax.tree_util.register_static(Domain)
