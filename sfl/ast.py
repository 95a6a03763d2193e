"""Syntax tree of SFL expressions: small frozen nodes that remember where they came from.

Every node carries ``span = (start, end)``: character offsets into the source text it was
parsed from, so errors found later (unknown symbol, wrong shapes) can point at the exact text.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import cast

Span = tuple[int, int]


@dataclass(frozen=True)
class Node:
    """Base of all expression nodes."""

    span: Span = field(compare=False)

    def children(self) -> tuple[Node, ...]:
        """Direct sub-expressions, left to right."""
        return ()

    def walk(self) -> Iterator[Node]:
        """This node and every node below it, depth first, left to right."""
        yield self
        for child in self.children():
            yield from child.walk()


@dataclass(frozen=True)
class Number(Node):
    """A numeric literal; ``text`` is kept for printing exactly what the user wrote."""

    value: float = 0.0
    text: str = "0"


@dataclass(frozen=True)
class Name(Node):
    """A symbol reference: constant, variable, field or built-in."""

    id: str = ""


@dataclass(frozen=True)
class Call(Node):
    """A function call ``func(args...)``; ``name_span`` covers the function name only."""

    func: str = ""
    args: tuple[Node, ...] = ()
    name_span: Span = field(default=(0, 0), compare=False)

    def children(self) -> tuple[Node, ...]:
        return self.args


@dataclass(frozen=True)
class BinOp(Node):
    """A binary operator ``left op right``; op is one of ``+ - * / ^ : %``."""

    op: str = "+"
    # Always given by the parser; the None default only satisfies dataclass field ordering.
    left: Node = cast(Node, None)
    right: Node = cast(Node, None)
    op_span: Span = field(default=(0, 0), compare=False)

    def children(self) -> tuple[Node, ...]:
        return (self.left, self.right)


@dataclass(frozen=True)
class Neg(Node):
    """Unary minus."""

    # Always given by the parser; the None default only satisfies dataclass field ordering.
    operand: Node = cast(Node, None)

    def children(self) -> tuple[Node, ...]:
        return (self.operand,)


@dataclass(frozen=True)
class Tensor(Node):
    """A tensor literal: rows separated by ``|``, columns by ``;``; at most 3 x 3."""

    rows: tuple[tuple[Node, ...], ...] = ()

    def children(self) -> tuple[Node, ...]:
        return tuple(c for row in self.rows for c in row)


@dataclass(frozen=True)
class Expression:
    """A parsed expression together with its source text."""

    text: str
    root: Node

    def names(self) -> set[str]:
        """Every symbol name referenced (function names excluded)."""
        return {n.id for n in self.root.walk() if isinstance(n, Name)}

    def calls(self) -> list[Call]:
        """Every function call node, depth first."""
        return [n for n in self.root.walk() if isinstance(n, Call)]

    def __str__(self) -> str:
        return to_text(self.root)


@dataclass(frozen=True)
class Equation:
    """``lhs = rhs`` parsed from one equation string; ``lhs_span`` points at the assigned name."""

    text: str
    lhs: str
    lhs_span: Span
    rhs: Expression


_PRECEDENCE = {"|": 0, ";": 1, "+": 2, "-": 2, "*": 3, "/": 3, ":": 3, "%": 3, "neg": 4, "^": 5}


def to_text(node: Node, parent: int = -1) -> str:
    """Render a node back to SFL text with the minimal parentheses (round trip: parse(to_text(x)) == x)."""
    if isinstance(node, Number):
        return node.text
    if isinstance(node, Name):
        return node.id
    if isinstance(node, Call):
        return f"{node.func}({', '.join(to_text(a) for a in node.args)})"
    if isinstance(node, Tensor):
        body = "|".join(";".join(to_text(c, 1) for c in row) for row in node.rows)
        return f"({body})" if parent >= 0 else body
    if isinstance(node, Neg):
        prec = _PRECEDENCE["neg"]
        text = "-" + to_text(node.operand, prec)
        return f"({text})" if parent > prec else text
    if isinstance(node, BinOp):
        prec = _PRECEDENCE[node.op]
        if node.op == "^":  # right-associative: the left side needs parentheses at equal precedence
            left = to_text(node.left, prec + 1)
            right = to_text(node.right, prec - 1)
        else:
            left = to_text(node.left, prec)
            right = to_text(node.right, prec + 1)
        text = f"{left}{node.op}{right}" if node.op in "^" else f"{left} {node.op} {right}"
        return f"({text})" if parent > prec else text
    raise TypeError(f"not an SFL node: {node!r}")
