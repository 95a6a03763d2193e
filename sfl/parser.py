"""Text -> syntax tree, with lark (LALR) and errors that point at the offending character.

The grammar is in ``grammar.lark`` beside this file. Nothing here evaluates anything: see
:mod:`sfl.lowering` for turning a tree into JAX computations.
"""

from __future__ import annotations

import functools
from pathlib import Path

import lark
from lark import Lark, Token, Transformer_NonRecursive, v_args

from .ast import BinOp, Call, Equation, Expression, Name, Neg, Node, Number, Tensor
from .errors import SFLSyntaxError

MAX_DEPTH = 150  # deeper nesting is refused (it is never intended and would exhaust recursion)

_TERMINALS = {
    "PLUS": "'+'",
    "MINUS": "'-'",
    "STAR": "'*'",
    "SLASH": "'/'",
    "COLON": "':'",
    "PERCENT": "'%'",
    "CIRCUMFLEX": "'^'",
    "LPAR": "'('",
    "RPAR": "')'",
    "COMMA": "','",
    "VBAR": "'|'",
    "SEMICOLON": "';'",
    "NAME": "a name",
    "NUMBER": "a number",
    "EQUAL": "'='",
    "$END": "the end of the text",
}
_OPERATORS = {"PLUS", "MINUS", "STAR", "SLASH", "COLON", "PERCENT", "CIRCUMFLEX"}


_CACHE: str | None = None  # where lark keeps the analysed grammar (see use_cache)


def use_cache(path: str | Path | None) -> None:
    """Keep the parser's analysed grammar in the file ``path`` (``None``: analyse it again in
    every process, the default).

    Building the LALR tables of the grammar takes ~60 ms of every process that parses; lark
    can keep them in a file instead (``Lark(cache=path)``), which it checks against a hash of
    the grammar, its options and the lark and Python versions, and rebuilds when stale or
    unreadable. The command line sets it beside its compilation cache
    (:func:`nauticle_jax.compilation_cache.enable`). Call it before the first parse.
    """
    global _CACHE
    _CACHE = None if path is None else str(path)
    _lark.cache_clear()


@functools.cache
def _lark() -> Lark:
    grammar = (Path(__file__).with_name("grammar.lark")).read_text()
    return Lark(
        grammar,
        parser="lalr",
        start=["start", "equation"],
        propagate_positions=True,
        maybe_placeholders=True,
        cache=_CACHE if _CACHE is not None else False,
    )


class _Cols:
    """A ';'-separated row under construction (becomes a tensor row or a row vector)."""

    def __init__(self, items, span):
        self.items, self.span = tuple(items), span


def _span(meta) -> tuple[int, int]:
    return (meta.start_pos, meta.end_pos)


def _tok_span(tok: Token) -> tuple[int, int]:
    # lark types Token positions Optional; tokens from its lexer always carry them
    return (tok.start_pos, tok.end_pos)  # type: ignore[return-value]


def _as_node(x) -> Node:
    if isinstance(x, _Cols):
        return Tensor(span=x.span, rows=(x.items,))
    return x


@v_args(meta=True)
class _Build(Transformer_NonRecursive):
    def number(self, meta, children):
        tok = children[0]
        return Number(span=_tok_span(tok), value=float(tok), text=str(tok))

    def name(self, meta, children):
        tok = children[0]
        return Name(span=_tok_span(tok), id=str(tok))

    def call(self, meta, children):
        tok, *args = children
        args = tuple(_as_node(a) for a in args if a is not None)
        return Call(span=_span(meta), func=str(tok), args=args, name_span=_tok_span(tok))

    def binop(self, meta, children):
        left, op, right = children
        return BinOp(
            span=_span(meta),
            op=str(op),
            left=_as_node(left),
            right=_as_node(right),
            op_span=_tok_span(op),
        )

    def neg(self, meta, children):
        return Neg(span=_span(meta), operand=_as_node(children[1]))

    def pos(self, meta, children):
        return _as_node(children[1])

    def group(self, meta, children):
        return _as_node(children[0])

    def cols(self, meta, children):
        return _Cols([_as_node(c) for c in children], _span(meta))

    def rows(self, meta, children):
        rows = tuple(c.items if isinstance(c, _Cols) else (c,) for c in children)
        return Tensor(span=_span(meta), rows=rows)

    def equation(self, meta, children):
        tok, rhs = children
        return (tok, _as_node(rhs))


def _describe(token_type: str) -> str:
    return _TERMINALS.get(token_type, token_type.lower())


def _expected_text(expected) -> str:
    if "NUMBER" in expected or "NAME" in expected:
        return "expected a value here: a number, a name, a function call, '(' or a unary '-'"
    names = sorted({_describe(t) for t in expected if not t.startswith("__")})
    ops = sorted(_TERMINALS[t] for t in expected if t in _OPERATORS)
    others = [n for n in names if n not in ops]
    parts = []
    if ops:
        parts.append("an operator (" + " ".join(o.strip("'") for o in ops) + ")")
    parts += others
    if not parts:
        return ""
    if len(parts) == 1:
        return "expected " + parts[0]
    return "expected " + ", ".join(parts[:-1]) + " or " + parts[-1]


def _unclosed_paren(text: str, upto: int) -> int | None:
    stack = []
    for i, ch in enumerate(text[:upto]):
        if ch == "(":
            stack.append(i)
        elif ch == ")" and stack:
            stack.pop()
    return stack[-1] if stack else None


_EQUALS_HINT = (
    "'=' may appear once, between the assigned name and its value; "
    "to compare values use eq(a, b), lt(a, b), gte(a, b), ..."
)


def _syntax_error(text: str, err: lark.exceptions.UnexpectedInput) -> SFLSyntaxError:
    if isinstance(err, lark.exceptions.UnexpectedCharacters):
        # lark declares pos_in_stream as None on the base class; UnexpectedCharacters sets an int
        pos: int = err.pos_in_stream  # type: ignore[assignment]
        ch = text[pos] if pos < len(text) else ""
        hint = None
        if ch == "=":
            hint = _EQUALS_HINT
        elif ch == "#":
            hint = "'#' is not part of SFL (YAML comments must be outside quotes)"
        elif ch in "!&<>":
            hint = "use the functions not(), and(), or(), lt(), gt(), lte(), gte(), eq(), neq()"
        return SFLSyntaxError(f"unexpected character {ch!r}", text, pos, pos + 1, hint)
    tok = getattr(err, "token", None)
    expected = getattr(err, "expected", None) or getattr(err, "accepts", None) or set()
    if tok is None or tok.type == "$END":
        pos = len(text)
        open_at = _unclosed_paren(text, pos)
        if open_at is not None and "RPAR" in expected:
            return SFLSyntaxError(
                "unexpected end of the text: a '(' is never closed",
                text,
                open_at,
                open_at + 1,
                "add the missing ')'",
            )
        return SFLSyntaxError(
            "unexpected end of the text",
            text,
            max(pos - 1, 0),
            pos,
            _expected_text(expected) or None,
        )
    start, end = tok.start_pos, tok.end_pos
    what = (
        f"unexpected {tok.type.lower()} {str(tok)!r}"
        if tok.type in ("NAME", "NUMBER")
        else f"unexpected {str(tok)!r}"
    )
    hint = _expected_text(expected) or None
    if tok.type == "RPAR" and _unclosed_paren(text, start) is None:
        hint = "this ')' has no matching '('"
    elif tok.type == "EQUAL":  # the contextual lexer reports '=' as a token, not a character
        hint = _EQUALS_HINT
    elif tok.type in ("NAME", "NUMBER", "LPAR") and ("STAR" in expected or "PLUS" in expected):
        hint = "two values side by side need an operator between them (e.g. '*')"
    return SFLSyntaxError(what, text, start, end, hint)


def _check_depth(node: Node, text: str) -> None:
    stack = [(node, 1)]
    while stack:
        n, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise SFLSyntaxError(
                f"expression nested too deeply (more than {MAX_DEPTH} levels)",
                text,
                n.span[0],
                n.span[1],
            )
        stack.extend((c, depth + 1) for c in n.children())


def _run(text: str, start: str):
    if not isinstance(text, str):
        raise SFLSyntaxError(f"expected SFL text, got {type(text).__name__} {text!r}")
    if not text.strip():
        raise SFLSyntaxError("empty expression", text, 0, 1)
    try:
        tree = _lark().parse(text, start=start)
        return _Build().transform(tree)
    except lark.exceptions.UnexpectedInput as err:
        raise _syntax_error(text, err) from None
    except RecursionError:
        raise SFLSyntaxError(
            f"expression nested too deeply (more than {MAX_DEPTH} levels)", text, 0, len(text)
        ) from None


def parse(text: str) -> Expression:
    """Parse one SFL expression (a right-hand side, a field value, a condition).

    Raises :class:`~sfl.errors.SFLSyntaxError` with a caret for anything malformed.
    """
    root = _as_node(_run(text, "start"))
    _check_depth(root, text)
    return Expression(text=text, root=root)


def parse_equation(text: str) -> Equation:
    """Parse ``lhs = rhs``; the left-hand side must be a single name.

    Raises :class:`~sfl.errors.SFLSyntaxError` for a missing or repeated '=' or a
    left-hand side that is not a name.
    """
    if not isinstance(text, str):
        raise SFLSyntaxError(
            f"an equation must be text 'lhs = rhs', got {type(text).__name__} {text!r}"
        )
    eqs = [i for i, ch in enumerate(text) if ch == "="]
    if not eqs:
        raise SFLSyntaxError("an equation needs '=': write 'name = expression'", text, 0, len(text))
    if len(eqs) > 1:
        raise SFLSyntaxError(
            "an equation has exactly one '='",
            text,
            eqs[1],
            eqs[1] + 1,
            "there is no '==' operator; compare with eq(a, b)",
        )
    lhs_text = text[: eqs[0]]
    stripped = lhs_text.strip()
    if not stripped:
        raise SFLSyntaxError(
            "the equation has nothing on the left of '='",
            text,
            eqs[0],
            eqs[0] + 1,
            "write 'name = expression'",
        )
    try:
        tok, rhs = _run(text, "equation")
    except SFLSyntaxError as err:
        if err.start is not None and err.start < eqs[0]:
            lead = len(lhs_text) - len(lhs_text.lstrip())
            raise SFLSyntaxError(
                "the left-hand side of an equation must be a single field or variable name",
                text,
                lead,
                lead + len(stripped),
                "write 'name = expression'; the name must already be declared",
            ) from None
        raise
    _check_depth(rhs, text)
    return Equation(
        text=text, lhs=str(tok), lhs_span=_tok_span(tok), rhs=Expression(text=text, root=rhs)
    )
