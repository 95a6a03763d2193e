"""The vocabulary interface between the language and the operators that implement it.

:mod:`sfl` knows how to parse and evaluate a tree, but not what ``sin`` or ``sph_G11`` mean.
Those live in the :mod:`operators` package, which fills a :class:`Registry` with one
:class:`FunctionSpec` per function (its arity, its needs, its implementation) and with the
hidden built-in constants (``pi``, kernel names, ...). The language imports neither the
operators nor the engine: the :mod:`operators` package installs its registry as the default
with :func:`install_default` when it is imported, and :func:`default_registry` returns it.

What a function needs from the engine beyond its arguments (pairs of particles within a
radius, all pairs, bonded pairs, ...) is said by *requirement objects* in
:attr:`FunctionSpec.requires`. They are defined by the operators and read by the engine; the
language carries them without looking inside.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

CATEGORIES = (
    "operator",
    "arithmetic",
    "tensor",
    "comparison",
    "logic",
    "random",
    "integrator",
    "reduction",
    "sph",
    "interaction",
)


@dataclass(frozen=True)
class FunctionSpec:
    """One SFL function.

    ``kind == "elementwise"``: ``impl(*tensors)`` works on single-particle tensors (shapes
    ``()``, ``(n,)``, ``(1, n)`` or ``(r, c)``) and is lifted over particles automatically.
    ``kind == "special"``: ``impl(ctx, call, args)`` receives the evaluation context, the call
    node and the evaluated arguments (:class:`~sfl.evaluator.Val`) and returns a ``Val``.

    ``host`` (elementwise only, optional): the same function on NumPy arrays, for values
    known before the run (constants, literals), so that they are computed without an XLA
    program. It must give bit-for-bit the results of ``impl`` (single IEEE-exact operations
    such as ``+ - * /``, ``sqrt``, ``floor``; not ``pow`` or transcendental functions, whose
    XLA and NumPy versions may differ in the last bit) and may return ``None`` to leave a
    case to ``impl``; the evaluator leaves subnormal numbers, which XLA flushes to zero, to
    ``impl``.
    """

    name: str
    arity: tuple[int, ...]
    impl: Callable[..., Any]
    doc: str
    category: str
    signature: str
    kind: str = "elementwise"
    static_args: tuple[int, ...] = ()  # must be known before the run (kernel, shape deciders)
    history_args: tuple[int, ...] = ()  # must be symbols; their previous level is read
    random: bool = False  # draws from the carried PRNG key
    requires: tuple[Any, ...] = ()  # requirement objects for the engine (see module doc)
    host: Callable[..., Any] | None = None  # NumPy twin of impl for known values (see above)

    def arity_text(self) -> str:
        """Human-readable accepted argument counts, e.g. ``"2"`` or ``"1 or 2"``."""
        return " or ".join(str(a) for a in self.arity)


@dataclass(frozen=True)
class BuiltinConstant:
    """A hidden constant such as ``pi`` or a kernel selector; ``value`` is a float or array."""

    name: str
    value: Any
    doc: str


@dataclass
class Registry:
    """Functions, operators and built-in constants available to SFL text."""

    functions: dict[str, FunctionSpec] = field(default_factory=dict)
    operators: dict[str, FunctionSpec] = field(default_factory=dict)
    constants: dict[str, BuiltinConstant] = field(default_factory=dict)
    unsupported: dict[str, str] = field(default_factory=dict)  # name -> why, and what instead

    def register(self, spec: FunctionSpec) -> FunctionSpec:
        """Add a function (or, for category ``"operator"``, an infix operator)."""
        table = self.operators if spec.category == "operator" else self.functions
        if spec.name in table:
            raise ValueError(f"SFL name {spec.name!r} registered twice")
        table[spec.name] = spec
        return spec

    def constant(self, name: str, value: Any, doc: str) -> None:
        """Add a hidden built-in constant."""
        if name in self.constants or name in self.functions:
            raise ValueError(f"SFL name {name!r} registered twice")
        self.constants[name] = BuiltinConstant(name, value, doc)

    def function(self, name: str) -> FunctionSpec | None:
        """The function called ``name``, or None."""
        return self.functions.get(name)

    def reserved(self) -> set[str]:
        """Every name a user may not use for a constant, variable or field."""
        return set(self.functions) | set(self.constants) | set(self.unsupported)


_DEFAULT: list[Registry] = []


def install_default(registry: Registry) -> None:
    """Make ``registry`` the vocabulary that :func:`default_registry` returns."""
    _DEFAULT[:] = [registry]


def default_registry() -> Registry:
    """The installed standard vocabulary (``import operators`` installs it)."""
    if not _DEFAULT:
        raise LookupError(
            "no SFL vocabulary is installed: 'import operators' (the standard "
            "one) or pass registry=... explicitly"
        )
    return _DEFAULT[0]
