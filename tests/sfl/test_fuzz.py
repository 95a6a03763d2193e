"""Fuzzing the language: random text never crashes the parser, valid text means what it says.

Two kinds of input:

* random text over the SFL characters plus arbitrary unicode: it either parses (and then
  prints back to an equal tree) or raises :class:`sfl.SFLSyntaxError`; evaluating what parses
  raises nothing but :class:`sfl.SFLError`;
* random *valid* expressions built together with their intended tree: the parser must build
  exactly that tree, and :func:`sfl.evaluate` must agree with a small Python evaluator.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import sfl
from sfl.ast import BinOp, Call, Name, Neg, Number, Tensor

FUZZ = settings(
    max_examples=300, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow]
)
VALID = settings(
    max_examples=150, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow]
)

SFL_CHARS = list("abcxyzeEsinopq_0123456789+-*/^:%|;(),.= ") + ["\n", "\t"]
TOKENS = [
    "sin",
    "cos",
    "max",
    "a",
    "b",
    "x",
    "e",
    "1",
    "2.5",
    ".5",
    "3.",
    "1e3",
    "2E-2",
    "+",
    "-",
    "*",
    "/",
    "^",
    ":",
    "%",
    "|",
    ";",
    "(",
    ")",
    ",",
    "=",
    " ",
    "(1|2)",
    "1;2",
    "identity(2)",
    "elem(",
    "é",
    "#",
    "٣",
    "\u00a0",
    "!",
    "==",
    "0/0",
    "1e999",
]

random_text = st.one_of(
    st.text(st.one_of(st.sampled_from(SFL_CHARS), st.characters()), max_size=40),
    st.lists(st.sampled_from(TOKENS), max_size=14).map("".join),
)

SYMBOLS = dict(a=1.25, b=-0.5, c=3.0, x=0.75, y=2.0, z=-1.5, e=2.0, s=0.1)


def assert_syntax_error(err: sfl.SFLSyntaxError, text: str) -> None:
    assert type(err) is sfl.SFLSyntaxError
    assert err.text == text
    assert err.start is not None and 0 <= err.start <= max(len(text), 1)
    assert err.end is not None and err.end >= err.start
    rendered = str(err)
    assert rendered.startswith("SFL syntax error")
    if text.strip():
        assert "^" in rendered


def assert_round_trip(root) -> None:
    printed = sfl.to_text(root)
    again = sfl.parse(printed).root
    assert again == root, (printed, again, root)
    assert sfl.to_text(again) == printed


def small_exponents(root) -> bool:
    """No huge matrix powers (they unroll into that many products)."""
    return not any(
        isinstance(n, BinOp)
        and n.op == "^"
        and isinstance(n.right, Number)
        and abs(n.right.value) > 50
        for n in root.walk()
    )


@FUZZ
@given(random_text)
def test_random_text_parses_or_raises_a_syntax_error(text):
    try:
        expr = sfl.parse(text)
    except sfl.SFLSyntaxError as err:
        assert_syntax_error(err, text)
    else:
        assert isinstance(expr, sfl.Expression) and expr.text == text
        assert_round_trip(expr.root)
        if small_exponents(expr.root):
            try:
                out = sfl.evaluate(text, **SYMBOLS)
            except sfl.SFLError as err:  # unknown names, shapes, ...: but never another type
                assert err.text == text and err.start is not None
                str(err)
            else:
                assert np.ndim(out) <= 2 and all(d <= 3 for d in np.shape(out))


@FUZZ
@given(random_text)
def test_random_equations_parse_or_raise_a_syntax_error(text):
    try:
        eq = sfl.parse_equation(text)
    except sfl.SFLSyntaxError as err:
        assert_syntax_error(err, text)
    else:
        assert text.count("=") == 1
        assert text[eq.lhs_span[0] : eq.lhs_span[1]] == eq.lhs and eq.lhs.isidentifier()
        assert_round_trip(eq.rhs.root)


@settings(max_examples=200, deadline=None, database=None)
@given(st.text(st.sampled_from(list("0123456789.eE+-")), min_size=1, max_size=12))
def test_number_like_text(text):
    """Numbers are the trickiest tokens: whatever parses must mean what Python's float says."""
    try:
        root = sfl.parse(text).root
    except sfl.SFLSyntaxError:
        return
    assert_round_trip(root)
    for n in root.walk():
        if isinstance(n, Number):
            assert n.value == float(n.text) and text[n.span[0] : n.span[1]] == n.text


def test_non_ascii_digits_and_spaces_are_not_sfl():
    for text in ["٣", "1+٣", "x\u00a0+ 1", "1²", "ｘ"]:
        with pytest.raises(sfl.SFLSyntaxError, match="unexpected character"):
            sfl.parse(text)


# --- valid expressions against a reference evaluator -------------------------------------------
#
# A tree is a tuple: ("num", text) | ("name", id) | ("neg", t) | ("pos", t) |
# (op, left, right) with op in + - * / ^ | ("call", func, args...)

NAMES = ["a", "b", "c", "x"]
FUNCS = {"sin": 1, "cos": 1, "exp": 1, "abs": 1, "max": 2}
# No subnormal numbers: XLA on CPU flushes them to zero (0/2.2e-309 is 0/0 = nan there, 0 in
# numpy), a property of the platform, not of SFL.
NUMBER_TEXTS = st.one_of(
    st.integers(0, 20).map(str),
    st.floats(0, 50, allow_nan=False, allow_infinity=False, allow_subnormal=False).map(repr),
    st.sampled_from(["0.5", ".25", "3.", "1e-3", "2.5E+1", "007", "1e0"]),
)

leaves = st.one_of(
    NUMBER_TEXTS.map(lambda t: ("num", t)), st.sampled_from(NAMES).map(lambda n: ("name", n))
)


def extend(children):
    return st.one_of(
        st.tuples(st.sampled_from(["+", "-", "*", "/", "^"]), children, children),
        children.map(lambda t: ("neg", t)),
        children.map(lambda t: ("pos", t)),
        st.tuples(st.just("call"), st.sampled_from(["sin", "cos", "exp", "abs"]), children),
        st.tuples(st.just("call"), st.just("max"), children, children),
    )


trees = st.recursive(leaves, extend, max_leaves=12)

# binding strength of what a tree renders to without parentheses: atoms bind tightest
LEVEL = {"+": 1, "-": 1, "*": 2, "/": 2, "neg": 3, "pos": 3, "^": 4, "atom": 5}


def level(t):
    return LEVEL.get(t[0], LEVEL["atom"])


def render(t, draw_paren, draw_space):
    """SFL text for tree t, with the parentheses the grammar needs plus some random extra."""

    def sp():
        return draw_space()

    def sub(child, min_level):
        text = render(child, draw_paren, draw_space)
        if level(child) < min_level or draw_paren():
            return f"({sp()}{text}{sp()})"
        return text

    kind = t[0]
    if kind == "num":
        return t[1]
    if kind == "name":
        return t[1]
    if kind in ("neg", "pos"):
        return ("-" if kind == "neg" else "+") + sp() + sub(t[1], LEVEL["neg"])
    if kind == "call":
        return (
            t[1]
            + "("
            + ",".join(sp() + render(a, draw_paren, draw_space) + sp() for a in t[2:])
            + ")"
        )
    op, left, right = t
    if op == "^":  # atom ^ unary
        return sub(left, LEVEL["atom"]) + sp() + "^" + sp() + sub(right, LEVEL["neg"])
    own = LEVEL[op]
    return sub(left, own) + sp() + op + sp() + sub(right, own + 1)


def expected_tree(t):
    """The structure the parser must build (unary plus disappears)."""
    kind = t[0]
    if kind == "num":
        return ("num", float(t[1]))
    if kind == "name":
        return ("name", t[1])
    if kind == "neg":
        return ("neg", expected_tree(t[1]))
    if kind == "pos":
        return expected_tree(t[1])
    if kind == "call":
        return ("call", t[1]) + tuple(expected_tree(a) for a in t[2:])
    return (t[0], expected_tree(t[1]), expected_tree(t[2]))


def sfl_tree(node):
    if isinstance(node, Number):
        return ("num", node.value)
    if isinstance(node, Name):
        return ("name", node.id)
    if isinstance(node, Neg):
        return ("neg", sfl_tree(node.operand))
    if isinstance(node, Call):
        return ("call", node.func) + tuple(sfl_tree(a) for a in node.args)
    if isinstance(node, BinOp):
        return (node.op, sfl_tree(node.left), sfl_tree(node.right))
    assert not isinstance(node, Tensor)
    raise TypeError(node)


UNARY_REF = {"sin": np.sin, "cos": np.cos, "exp": np.exp, "abs": np.abs}
BINARY_REF = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide, "^": np.power}


def reference(t, env, noise=None):
    """IEEE float64 value of t; ``noise()`` perturbs every intermediate result (sensitivity)."""
    kind = t[0]
    if kind == "num":
        v = np.float64(float(t[1]))
    elif kind == "name":
        v = np.float64(env[t[1]])
    elif kind == "neg":
        v = -reference(t[1], env, noise)
    elif kind == "pos":
        v = reference(t[1], env, noise)
    elif kind == "call":
        args = [reference(a, env, noise) for a in t[2:]]
        v = np.maximum(*args) if t[1] == "max" else UNARY_REF[t[1]](args[0])
    else:
        v = BINARY_REF[kind](reference(t[1], env, noise), reference(t[2], env, noise))
    if noise is not None and kind not in ("num", "name"):
        v = v * (1.0 + noise())
    return np.float64(v)


def sensitivity(t, env, rng):
    """How far the value moves when every operation is off by about 1e-13 (conditioning)."""
    with np.errstate(all="ignore"):
        base = reference(t, env)
        spread = 0.0
        for _ in range(4):
            moved = reference(t, env, noise=lambda: rng.uniform(-1e-13, 1e-13))
            spread = max(spread, abs(float(moved) - float(base)))
    return spread


values = st.floats(-10, 10, allow_nan=False, allow_infinity=False, allow_subnormal=False)


@VALID
@given(trees, st.randoms(use_true_random=False), st.fixed_dictionaries({n: values for n in NAMES}))
def test_valid_expressions_match_a_reference_evaluator(t, rnd, env):
    text = render(t, lambda: rnd.random() < 0.15, lambda: " " * (rnd.random() < 0.3))
    expr = sfl.parse(text)
    assert sfl_tree(expr.root) == expected_tree(t), text
    assert_round_trip(expr.root)
    with np.errstate(all="ignore"):
        ref = reference(t, env)
    assume(math.isfinite(ref))
    spread = sensitivity(t, env, np.random.default_rng(rnd.getrandbits(32)))
    assume(math.isfinite(spread) and spread <= 1e-9 * max(1.0, abs(ref)) * 1e3)
    out = sfl.evaluate(text, dtype=np.float64, **env)
    assert np.shape(out) == ()
    out = float(out)
    # round-off of the two implementations differs by ~1e-16 per operation: 1e3 x less than the
    # 1e-13 perturbations measured by `sensitivity`
    assert abs(out - ref) <= 1e-9 * abs(ref) + 1e-12 + 10 * spread, (text, out, ref, spread)


@pytest.mark.parametrize(
    "t, text",
    [
        (("-", ("name", "a"), ("-", ("name", "b"), ("name", "c"))), "a-(b-c)"),
        (("^", ("neg", ("num", "2")), ("num", "2")), "(-2)^2"),
        (("neg", ("^", ("num", "2"), ("num", "2"))), "-2^2"),
        (("^", ("num", "2"), ("neg", ("num", "1"))), "2^-1"),
        (("*", ("name", "a"), ("neg", ("name", "b"))), "a*-b"),
        (("^", ("^", ("num", "2"), ("num", "3")), ("num", "2")), "(2^3)^2"),
        (("^", ("num", "2"), ("^", ("num", "3"), ("num", "2"))), "2^3^2"),
        (("/", ("name", "a"), ("*", ("name", "b"), ("name", "c"))), "a/(b*c)"),
        (("neg", ("+", ("name", "a"), ("name", "b"))), "-(a+b)"),
        (("^", ("call", "max", ("name", "a"), ("num", "1")), ("num", "2")), "max(a,1)^2"),
    ],
)
def test_renderer_of_the_reference_is_right(t, text):
    """The test's own renderer inserts exactly the parentheses SFL needs."""
    assert render(t, lambda: False, lambda: "") == text
    env = dict(a=1.5, b=-2.0, c=0.5)
    assert float(sfl.evaluate(text, **env)) == pytest.approx(float(reference(t, env)), rel=1e-15)
