"""SFL text -> syntax tree: precedence, tensor literals, spans, round trips, equations, errors."""

from __future__ import annotations

import numpy as np
import pytest

import sfl
from sfl.ast import BinOp, Call, Name, Neg, Number, Tensor


def ev(text, **symbols):
    return float(sfl.evaluate(text, **symbols))


def shape_of(node):
    """A compact structural description of a tree (spans ignored), for readable asserts."""
    if isinstance(node, Number):
        return node.value
    if isinstance(node, Name):
        return node.id
    if isinstance(node, Neg):
        return ("neg", shape_of(node.operand))
    if isinstance(node, BinOp):
        return (node.op, shape_of(node.left), shape_of(node.right))
    if isinstance(node, Call):
        return (node.func + "()",) + tuple(shape_of(a) for a in node.args)
    if isinstance(node, Tensor):
        return ("T",) + tuple(tuple(shape_of(c) for c in row) for row in node.rows)
    raise TypeError(node)


def tree(text):
    return shape_of(sfl.parse(text).root)


# --- precedence and associativity ---------------------------------------------------------


@pytest.mark.parametrize(
    "text, value",
    [
        ("1+2*3", 7.0),
        ("(1+2)*3", 9.0),
        ("2^3^2", 512.0),  # right-associative: 2^(3^2)
        ("(2^3)^2", 64.0),
        ("-2^2", -4.0),  # unary minus binds looser than ^
        ("(-2)^2", 4.0),
        ("2^-1", 0.5),  # unary minus allowed after ^
        ("2^-1^2", 0.5),  # 2^(-(1^2))
        ("8/2/2", 2.0),  # left-associative
        ("8/(2/2)", 8.0),
        ("10-3-2", 5.0),
        ("10-(3-2)", 9.0),
        ("2*3^2", 18.0),
        ("-3*-2", 6.0),
        ("3--2", 5.0),
        ("+3", 3.0),
        ("1+-+-2", 3.0),
        ("2*3/4*5", 7.5),  # ((2*3)/4)*5
        ("(1 + 8 % 2)", 5.0),  # '%' binds like '*' inside parentheses (the original's quirk fixed)
        ("(1 + 2 : 3)", 7.0),  # ':' binds like '*'
        ("(12 % 2 * 3)", 18.0),  # left to right at equal precedence: (12%2)*3
        ("(12 / 2 % 3)", 2.0),
        ("(2 * 3 : 4 % 8)", 3.0),
        ("((1 - 6 % 3) * 2)", -2.0),
        ("1e2+2.5E-1+.5+3.", 103.75),
    ],
)
def test_precedence_values(text, value):
    assert ev(text) == pytest.approx(value, rel=1e-15)


@pytest.mark.parametrize(
    "text, expected",
    [
        ("1+2*3", ("+", 1.0, ("*", 2.0, 3.0))),
        ("2^3^2", ("^", 2.0, ("^", 3.0, 2.0))),
        ("-2^2", ("neg", ("^", 2.0, 2.0))),
        ("a*-b", ("*", "a", ("neg", "b"))),
        ("2^-1", ("^", 2.0, ("neg", 1.0))),
        ("8/2/2", ("/", ("/", 8.0, 2.0), 2.0)),
        ("a-b-c", ("-", ("-", "a", "b"), "c")),
        ("a+b%c", ("+", "a", ("%", "b", "c"))),
        ("(a+b%c)", ("+", "a", ("%", "b", "c"))),
        ("(a*b%c)", ("%", ("*", "a", "b"), "c")),
        ("(a%b*c)", ("*", ("%", "a", "b"), "c")),
        ("(a-b:c)", ("-", "a", (":", "b", "c"))),
        ("a:b/c", ("/", (":", "a", "b"), "c")),
        ("-a*b", ("*", ("neg", "a"), "b")),
        ("--a", ("neg", ("neg", "a"))),
        ("+a", "a"),
        ("f(x)^2", ("^", ("f()", "x"), 2.0)),
        ("a^b*c", ("*", ("^", "a", "b"), "c")),
    ],
)
def test_precedence_trees(text, expected):
    assert tree(text) == expected


def test_unary_minus_after_operator_evaluates():
    assert ev("a*-b", a=3.0, b=4.0) == -12.0
    assert ev("a/-b", a=3.0, b=4.0) == -0.75
    assert ev("a^-b", a=2.0, b=2.0) == 0.25


# --- tensor literals -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, shape, values",
    [
        ("0|-9.81", (2,), [0.0, -9.81]),
        ("1|2|3", (3,), [1.0, 2.0, 3.0]),
        ("a;b", (1, 2), [[1.5, -2.0]]),
        ("1;2;3", (1, 3), [[1.0, 2.0, 3.0]]),
        ("1;0|0;1", (2, 2), [[1.0, 0.0], [0.0, 1.0]]),
        ("1;2|3;4|5;6", (3, 2), [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]),
        ("1;2;3|4;5;6", (2, 3), [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]),
        ("a+1|2*b", (2,), [2.5, -4.0]),  # components are whole expressions
        ("-a|-b", (2,), [-1.5, 2.0]),
        ("sin(0)|cos(0)", (2,), [0.0, 1.0]),
        ("(1|2)*3", (2,), [3.0, 6.0]),
        ("2*(1;2)", (1, 2), [[2.0, 4.0]]),
        ("(1|2)", (2,), [1.0, 2.0]),
    ],
)
def test_tensor_literals(text, shape, values):
    out = sfl.evaluate(text, a=1.5, b=-2.0)
    assert out.shape == shape
    np.testing.assert_allclose(out, np.array(values), rtol=1e-15)


def test_tensor_literal_trees():
    assert tree("0|-9.81") == ("T", (0.0,), (("neg", 9.81),))
    assert tree("a;b") == ("T", ("a", "b"))
    assert tree("1;0|0;1") == ("T", (1.0, 0.0), (0.0, 1.0))
    # '|' binds loosest, then ';', then the arithmetic operators
    assert tree("a+b;c|d") == ("T", (("+", "a", "b"), "c"), ("d",))
    # a nested literal inside a call, with and without its own parentheses
    assert tree("f((1|2), 3)") == ("f()", ("T", (1.0,), (2.0,)), 3.0)
    assert tree("f(1|2, 3)") == ("f()", ("T", (1.0,), (2.0,)), 3.0)
    assert tree("f((1;2))") == ("f()", ("T", (1.0, 2.0)))
    # a literal as a component of another literal keeps its parentheses' meaning
    assert tree("(1|2)|3") == ("T", (("T", (1.0,), (2.0,)),), (3.0,))


def test_nested_literal_inside_call_evaluates():
    out = sfl.evaluate("cross((1|0|0), (0|1|0))")
    assert out.shape == (3,)
    assert out.tolist() == [0.0, 0.0, 1.0]
    assert float(sfl.evaluate("magnitude(3|4)")) == 5.0
    assert float(sfl.evaluate("elem((1;2|3;4), 1, 0)")) == 3.0


def test_single_component_literal_may_be_a_tensor():
    out = sfl.evaluate("(identity(2))")
    assert out.tolist() == [[1.0, 0.0], [0.0, 1.0]]


# --- spans -----------------------------------------------------------------------------------


def test_spans_point_at_the_right_characters():
    text = "  -x + sin(b*2.50)"
    root = sfl.parse(text).root
    assert isinstance(root, BinOp) and root.op == "+"
    sl = lambda span: text[span[0] : span[1]]  # noqa: E731
    assert sl(root.span) == "-x + sin(b*2.50)"
    assert sl(root.op_span) == "+"
    assert sl(root.left.span) == "-x"
    assert sl(root.left.operand.span) == "x"
    call = root.right
    assert isinstance(call, Call)
    assert sl(call.span) == "sin(b*2.50)"
    assert sl(call.name_span) == "sin"
    prod = call.args[0]
    assert sl(prod.span) == "b*2.50"
    assert sl(prod.op_span) == "*"
    assert sl(prod.right.span) == "2.50" and prod.right.text == "2.50"


def test_spans_of_groups_and_tensors():
    text = "(a+b)*c ; 1|2"
    root = sfl.parse(text).root
    sl = lambda span: text[span[0] : span[1]]  # noqa: E731
    assert isinstance(root, Tensor)
    assert sl(root.span) == text
    prod = root.rows[0][0]
    assert sl(prod.span) == "(a+b)*c"  # the group's parentheses belong to the product
    assert sl(prod.left.span) == "a+b"  # the group itself is its content
    assert sl(root.rows[0][1].span) == "1"
    assert sl(root.rows[1][0].span) == "2"
    multi = "a +\n  foo(x,\n yy)"
    node = sfl.parse(multi).root.right
    assert multi[node.span[0] : node.span[1]] == "foo(x,\n yy)"
    assert multi[node.args[1].span[0] : node.args[1].span[1]] == "yy"


def test_expression_helpers():
    expr = sfl.parse("sin(a) + b*max(a, c) - pi")
    assert expr.names() == {"a", "b", "c", "pi"}
    assert [c.func for c in expr.calls()] == ["sin", "max"]
    assert str(expr) == "sin(a) + b * max(a, c) - pi"


# --- round trip --------------------------------------------------------------------------------

ROUND_TRIP = [
    "1+2*3",
    "(1+2)*3",
    "2^3^2",
    "(2^3)^2",
    "-2^2",
    "(-2)^2",
    "2^-1",
    "a*-b",
    "a - -b",
    "8/2/2",
    "8/(2/2)",
    "a-(b-c)",
    "a-(b+c)",
    "(a-b)+c",
    "a/(b*c)",
    "a*(b/c)",
    "-(a*b)",
    "-(a+b)^2",
    "(-a)^-b^c",
    "a:b%c",
    "a%(b:c)",
    "(a+b)%c",
    "0|-9.81",
    "a;b",
    "1;0|0;1",
    "(1|2)|3",
    "(1;2)|3",
    "1;(2|3)",
    "(1|2)*3",
    "-(1|2)",
    "a^(1|2)",
    "f((1|2), 3)",
    "f(1|2, 3)",
    "f()",
    "f(g(h(x)), -y, 1e-3)",
    "sin(x)^2 + cos(x)^2",
    "if(lt(a, b), a, b)",
    "1.5e+3*x_1 - .25",
    "3.",
    "--a",
    "+a",
    "euler(r, v, dt) ; 2 | 3 ; 4",
]


@pytest.mark.parametrize("text", ROUND_TRIP)
def test_round_trip(text):
    expr = sfl.parse(text)
    printed = sfl.to_text(expr.root)
    again = sfl.parse(printed)
    assert again.root == expr.root, printed
    assert sfl.to_text(again.root) == printed  # printing is a fixed point


def test_to_text_uses_minimal_parentheses():
    assert sfl.to_text(sfl.parse("((a)+((b)*(c)))").root) == "a + b * c"
    assert sfl.to_text(sfl.parse("(a+b)*c").root) == "(a + b) * c"
    assert sfl.to_text(sfl.parse("a^(b^c)").root) == "a^b^c"
    assert sfl.to_text(sfl.parse("(a^b)^c").root) == "(a^b)^c"
    assert sfl.to_text(sfl.parse("1;0|0;1").root) == "1;0|0;1"


def test_structural_equality_ignores_spans():
    assert sfl.parse("a+b").root == sfl.parse("  a +   b ").root
    assert sfl.parse("a+b").root != sfl.parse("b+a").root
    assert sfl.parse("1.0").root != sfl.parse("1").root  # the literal text is kept


# --- equations -------------------------------------------------------------------------------


def test_equation_parses():
    eq = sfl.parse_equation("  vel = a + 1")
    assert eq.lhs == "vel"
    assert eq.text[eq.lhs_span[0] : eq.lhs_span[1]] == "vel"
    assert shape_of(eq.rhs.root) == ("+", "a", 1.0)
    assert eq.rhs.text == eq.text
    assert eq.text[eq.rhs.root.span[0] : eq.rhs.root.span[1]] == "a + 1"
    eq2 = sfl.parse_equation("r=euler(r,v,dt)")
    assert eq2.lhs == "r" and shape_of(eq2.rhs.root) == ("euler()", "r", "v", "dt")
    eq3 = sfl.parse_equation("g = 0|-9.81")
    assert shape_of(eq3.rhs.root) == ("T", (0.0,), (("neg", 9.81),))


@pytest.mark.parametrize(
    "text, start, end, message",
    [
        ("a+b = c", 0, 3, "left-hand side of an equation must be a single"),
        ("  2x = 1", 2, 4, "left-hand side of an equation must be a single"),
        ("f(x) = 1", 0, 4, "left-hand side of an equation must be a single"),
        ("x = y = z", 6, 7, "exactly one '='"),
        ("x == y", 3, 4, "exactly one '='"),
        ("= 3", 0, 1, "nothing on the left"),
        ("   = 3", 3, 4, "nothing on the left"),
        ("x + 1", 0, 5, "needs '='"),
        ("x =", 2, 3, "unexpected end"),
        ("x = a +* b", 7, 8, "unexpected '*'"),
    ],
)
def test_equation_errors(text, start, end, message):
    with pytest.raises(sfl.SFLSyntaxError) as info:
        sfl.parse_equation(text)
    err = info.value
    assert message in err.message
    assert (err.start, err.end) == (start, end)
    assert err.text == text


def test_equation_error_hint_for_double_equals():
    with pytest.raises(sfl.SFLSyntaxError) as info:
        sfl.parse_equation("x = y = z")
    assert "eq(a, b)" in str(info.value)


def test_equation_not_text():
    with pytest.raises(sfl.SFLSyntaxError):
        sfl.parse_equation(3)
    with pytest.raises(sfl.SFLSyntaxError):
        sfl.parse(None)


# --- syntax errors carry positions and render a caret ---------------------------------------


def line_col(text, pos):
    line = text.count("\n", 0, pos) + 1
    col = pos - (text.rfind("\n", 0, pos) + 1)
    return line, col


@pytest.mark.parametrize(
    "text, start, end, message, hint",
    [
        ("a + * b", 4, 5, "unexpected '*'", "expected a value"),
        ("sin(a))", 6, 7, "unexpected ')'", "no matching '('"),
        ("(a + b", 0, 1, "'(' is never closed", "add the missing ')'"),
        ("f(a, (b + c)", 1, 2, "'(' is never closed", "add the missing ')'"),
        ("a b", 2, 3, "unexpected name 'b'", "operator between them"),
        ("2 3", 2, 3, "unexpected number '3'", "operator between them"),
        ("a # b", 2, 3, "unexpected character '#'", "'#' is not part of SFL"),
        ("a < b", 2, 3, "unexpected character '<'", "lt()"),
        ("a+", 1, 2, "unexpected end of the text", "expected a value"),
        ("", 0, 1, "empty expression", None),
        ("   ", 0, 1, "empty expression", None),
        ("a,b", 1, 2, "unexpected ','", None),
        ("x é", 2, 3, "unexpected character 'é'", None),
        ("a +\n  * b", 6, 7, "unexpected '*'", None),
        ("f(1,\n  2,,3)", 9, 10, "unexpected ','", None),
    ],
)
def test_syntax_errors(text, start, end, message, hint):
    with pytest.raises(sfl.SFLSyntaxError) as info:
        sfl.parse(text)
    err = info.value
    assert isinstance(err, sfl.SFLError) and isinstance(err, sfl.NauticleError)
    assert message in err.message
    assert (err.start, err.end) == (start, end)
    if hint is not None:
        assert hint in (err.hint or "")
    if not text.strip():
        return
    # the rendered text shows the offending line and a caret under the offending character
    rendered = str(err)
    lines = rendered.split("\n")
    assert lines[0].startswith("SFL syntax error: ") and message in lines[0]
    line_no, col = line_col(text, start)
    src_line = text.split("\n")[line_no - 1]
    assert lines[1] == "  " + src_line
    caret = lines[2]
    assert caret.strip() == "^" * max(1, end - start)
    assert caret.index("^") - 2 == col
    assert src_line[col] == text[start]


def test_caret_on_later_line_has_the_right_column():
    text = "a +\n  b +\n    + * c"
    with pytest.raises(sfl.SFLSyntaxError) as info:
        sfl.parse(text)
    err = info.value
    assert text[err.start] == "*"
    assert line_col(text, err.start) == (3, 6)
    lines = str(err).split("\n")
    assert lines[1] == "      + * c"
    assert lines[2] == "        ^"


def test_located_error_names_where():
    with pytest.raises(sfl.SFLSyntaxError) as info:
        sfl.parse("1 +")
    err = info.value.located("equations[2] 'acc0'")
    assert str(err).startswith("SFL syntax error in equations[2] 'acc0': unexpected end")
    assert err.located("somewhere else").where == "equations[2] 'acc0'"  # set once


def test_double_equals_in_expression_gets_the_comparison_hint():
    with pytest.raises(sfl.SFLSyntaxError) as info:
        sfl.parse("a == b")
    err = info.value
    assert (err.start, err.end) == (2, 3)
    assert "eq(a, b)" in (err.hint or "")


def test_too_deep_nesting_is_a_syntax_error():
    with pytest.raises(sfl.SFLSyntaxError, match="nested too deeply"):
        sfl.parse("-" * 400 + "1")
    with pytest.raises(sfl.SFLSyntaxError, match="nested too deeply"):
        sfl.parse("sin(" * 300 + "1" + ")" * 300)
    # parentheses alone do not nest the tree
    assert sfl.parse("(" * 300 + "1" + ")" * 300).root == sfl.parse("1").root


def test_the_parser_tables_are_kept_in_a_cache_file_that_may_be_stale(tmp_path):
    """``use_cache``: the first parser writes its tables; a later one reads them; a corrupt or
    foreign file is rebuilt, never an error."""
    from sfl import parser

    path = tmp_path / "grammar.pickle"
    try:
        parser.use_cache(path)
        assert sfl.parse("a + 2*b").root == sfl.parse("a+2*b").root
        assert path.stat().st_size > 1000
        written = path.read_bytes()
        parser.use_cache(path)  # a new process, as far as the parser knows
        assert sfl.to_text(sfl.parse("sqrt(x)^2").root) == "sqrt(x)^2"
        assert path.read_bytes() == written  # read, not rebuilt
        path.write_bytes(b"not a cache\n")
        parser.use_cache(path)
        assert sfl.to_text(sfl.parse("(a+b)*c").root) == "(a + b) * c"
        rebuilt = path.read_bytes()  # rebuilt and written again, under the same hash
        assert rebuilt.split(b"\n")[0] == written.split(b"\n")[0] and len(rebuilt) > 1000
    finally:
        parser.use_cache(None)
    assert parser._lark().options.cache is False
