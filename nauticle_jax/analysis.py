"""One analysis pass over an expression's syntax tree: what it reads and what it needs.

:func:`analyse` walks an :class:`~sfl.ast.Expression` once and records the symbols it reads,
the symbols whose previous level it reads (``corrector(x, ...)``), the names inside
arguments that must be known before the run, whether it draws random numbers, and every
pair requirement of the operators it calls (with the syntax trees of their radius and
kernel arguments). The Plan, the pair providers and the Program all read these records;
nothing else looks for dependencies, and nothing matches expression text.
"""

from __future__ import annotations

from dataclasses import dataclass

from operators.pairs import memory_key
from operators.requirements import (
    Neighbours,
    PairHistory,
    PairRequirement,
    pair_history,
    pair_requirements,
    written_arguments,
)
from sfl.ast import Call, Expression, Name, Node, to_text
from sfl.registry import Registry


def names_in(node: Node) -> frozenset[str]:
    """Every symbol name inside a syntax tree."""
    return frozenset(n.id for n in node.walk() if isinstance(n, Name))


@dataclass(frozen=True)
class PairNeed:
    """One operator call that sums over pairs of particles.

    ``requirement`` says which provider supplies the pairs. For :class:`Neighbours`,
    ``radius`` and ``kernel`` are the syntax trees of its radius and kernel arguments
    (``kernel`` None if the operator takes none); ``radius_names`` the symbols the radius
    depends on. Other requirements have neither (both None). ``memory``: the name and the
    :class:`~operators.requirements.PairHistory` of the per-pair memory the call keeps
    (None if it keeps none).
    """

    function: str
    requirement: PairRequirement
    expression: Expression
    radius: Node | None
    kernel: Node | None
    memory: tuple[str, PairHistory] | None = None

    @property
    def cell_list(self) -> bool:
        """True when the pairs come from the cell-list neighbour search (a radius)."""
        return isinstance(self.requirement, Neighbours)

    @property
    def radius_names(self) -> frozenset[str]:
        return frozenset() if self.radius is None else names_in(self.radius)

    @property
    def radius_text(self) -> str:
        return "" if self.radius is None else to_text(self.radius)

    def radius_expression(self) -> Expression:
        """The radius argument as an expression of its own (for evaluation)."""
        assert self.radius is not None, "only neighbour requirements have a radius"
        return Expression(self.expression.text, self.radius)

    def kernel_expression(self) -> Expression | None:
        """The kernel argument as an expression of its own."""
        return None if self.kernel is None else Expression(self.expression.text, self.kernel)


@dataclass(frozen=True)
class ExprInfo:
    """What one expression reads and needs (see the module docstring)."""

    reads: frozenset[str]
    history: frozenset[str]  # symbols whose value before their last assignment is read
    history_nodes: tuple[tuple[str, Name], ...]  # (function, argument) pairs
    static_names: frozenset[str]  # names inside arguments that must be known before the run
    random: bool
    pairs: tuple[PairNeed, ...]
    kernels: tuple[str, ...]  # the kernel arguments, as written
    writes: frozenset[str] = frozenset()  # fields assigned by calls as a side effect


def analyse(expr: Expression, registry: Registry) -> ExprInfo:
    """The :class:`ExprInfo` of ``expr`` (unknown functions are skipped: evaluation reports them)."""
    history: set[str] = set()
    history_nodes: list[tuple[str, Name]] = []
    static: set[str] = set()
    random = False
    pairs: list[PairNeed] = []
    kernels: list[str] = []
    writes: set[str] = set()
    for node in expr.root.walk():
        if not isinstance(node, Call):
            continue
        spec = registry.function(node.func)
        if spec is None:
            continue
        random |= spec.random
        for i in spec.static_args:
            if i < len(node.args):
                static |= names_in(node.args[i])
        for i in spec.history_args:
            arg = node.args[i] if i < len(node.args) else None
            if isinstance(arg, Name):
                history.add(arg.id)
                history_nodes.append((node.func, arg))
        for i in written_arguments(spec):
            arg = node.args[i] if i < len(node.args) else None
            if isinstance(arg, Name):
                writes.add(arg.id)
        for req in pair_requirements(spec):
            if not isinstance(req, Neighbours):
                pairs.append(PairNeed(node.func, req, expr, None, None))
                continue
            if req.radius_arg >= len(node.args):
                continue  # a wrong argument count: evaluation reports it
            kernel = None
            if req.kernel_arg is not None and req.kernel_arg < len(node.args):
                kernel = node.args[req.kernel_arg]
                kernels.append(to_text(kernel))
            keeps = pair_history(spec)
            memory = None
            if keeps is not None and len(node.args) >= keeps.min_args:
                memory = (memory_key(keeps.group, node), keeps)
            pairs.append(PairNeed(node.func, req, expr, node.args[req.radius_arg], kernel, memory))
    return ExprInfo(
        reads=frozenset(expr.names()),
        history=frozenset(history),
        history_nodes=tuple(history_nodes),
        static_names=frozenset(static),
        random=random,
        pairs=tuple(pairs),
        kernels=tuple(kernels),
        writes=frozenset(writes),
    )
