"""Errors a user can make in SFL: each has the right type, a clear message and a caret."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import operators
import sfl

V2 = np.array([1.0, 2.0])
V3 = np.array([1.0, 2.0, 3.0])
M2 = np.array([[1.0, 2.0], [3.0, 4.0]])
A23 = np.arange(6.0).reshape(2, 3)
SYMBOLS = dict(v=V2, w=V3, M=M2, A=A23, dt=0.1, s=2.0)


def check(err, text, marked):
    """The error carries the source text, points at ``marked`` and renders a caret under it."""
    assert isinstance(err, sfl.SFLError) and isinstance(err, sfl.NauticleError)
    assert err.text == text
    assert text[err.start : err.end] == marked
    lines = str(err).split("\n")
    assert lines[0].startswith(err.kind + ": ") and err.message in lines[0]
    assert lines[1] == "  " + text
    assert lines[2] == "  " + " " * err.start + "^" * (err.end - err.start)
    if err.hint:
        assert lines[3] == "  " + err.hint


def fails(text, cls, message, marked, **symbols):
    with pytest.raises(cls) as info:
        sfl.evaluate(text, **{**SYMBOLS, **symbols})
    err = info.value
    assert type(err) is cls
    assert message in err.message, err.message
    check(err, text, marked)
    return err


# --- shapes ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, message, marked",
    [
        ("v+1", "cannot add a 2-vector and a scalar: the shapes must match", "+"),
        ("1 - w", "cannot subtract a scalar and a 3-vector", "-"),
        ("v + w", "cannot add a 2-vector and a 3-vector", "+"),
        ("M + transpose(v)", "cannot add a 2x2 matrix and a 1x2 row vector", "+"),
        ("M * w", "cannot multiply a 2x2 matrix by a 3-vector: the inner dimensions differ", "*"),
        ("A * v", "cannot multiply a 2x3 matrix by a 2-vector", "*"),
        ("v * v", "write transpose(a)*b", "*"),
        ("transpose(w) * v", "cannot multiply a 1x3 row vector by a 2-vector", "*"),
        ("1 / v", "can only divide by a scalar, not by a 2-vector", "v"),
        ("M / M", "can only divide by a scalar, not by a 2x2 matrix", "M"),
        ("M^-1", "non-negative integer exponent, not -1 (use inverse() for negative powers)", "-1"),
        ("M^0.5", "non-negative integer exponent, not 0.5", "0.5"),
        ("M^v", "the exponent must be a scalar, not a 2-vector", "v"),
        ("v^2", "'^' needs a scalar or a square matrix, not a 2-vector", "v"),
        ("A^2", "'^' needs a scalar or a square matrix, not a 2x3 matrix", "A"),
        ("v : w", "cannot take the term-by-term product of a 2-vector and a 3-vector", ":"),
        ("v % M", "cannot divide term by term a 2-vector and a 2x2 matrix", "%"),
        (
            "v;1",
            "each component of a tensor literal with several components must be a scalar; "
            "this one is a 2-vector",
            "v",
        ),
        ("1|M", "this one is a 2x2 matrix", "M"),
        ("1;2|3", "every row of a tensor literal needs the same number", "1;2|3"),
        ("1;2;3;4", "tensors are at most 3x3; this literal is 1x4", "1;2;3;4"),
        ("1|2|3|4", "tensors are at most 3x3; this literal is 4x1", "1|2|3|4"),
        (
            "1;2;3;4|5;6;7;8|9;1;2;3|4;5;6;7",
            "this literal is 4x4",
            "1;2;3;4|5;6;7;8|9;1;2;3|4;5;6;7",
        ),
        ("trace(v)", "trace needs a square matrix, not a 2-vector", "v"),
        ("determinant(A)", "determinant needs a square matrix, not a 2x3 matrix", "A"),
        (
            "inverse(transpose(w))",
            "inverse needs a square matrix, not a 1x3 row vector",
            "transpose(w)",
        ),
        ("cross(v, v)", "cross needs two 3-vectors, not a 2-vector and a 2-vector", "cross(v, v)"),
        ("elem(M, 2, 0)", "elem index (2, 0) is outside a 2x2 matrix", "elem(M, 2, 0)"),
        ("elem(M, 0, -1)", "elem index (0, -1) is outside", "elem(M, 0, -1)"),
        ("if(1, v, 1)", "if(c, a, b) needs a and b of the same shape", "if(1, v, 1)"),
        ("min(v, 1)", "cannot apply min to a 2-vector and a scalar", "min(v, 1)"),
        ("atan2(v, w)", "cannot apply atan2 to a 2-vector and a 3-vector", "atan2(v, w)"),
        ("mod(M, v)", "cannot apply mod to a 2x2 matrix and a 2-vector", "mod(M, v)"),
        ("euler(v, 1, dt)", "the value and its rate need the same shape", "euler(v, 1, dt)"),
        (
            "verlet_r(v, v, w, dt)",
            "the value and its rate need the same shape",
            "verlet_r(v, v, w, dt)",
        ),
        ("euler(v, v, v)", "the time step must be a scalar, not a 2-vector", "v"),
        ("identity(4)", "identity(n) needs n = 1, 2 or 3", "4"),
        ("identity(1.5)", "identity(n) needs n = 1, 2 or 3", "1.5"),
        ("identity(v)", "identity(n) needs n = 1, 2 or 3", "v"),
        ("fsum(v)", "a reduction over particles needs particles", "fsum(v)"),
    ],
)
def test_shape_errors(text, message, marked):
    fails(text, sfl.SFLShapeError, message, marked)


def test_shape_error_hints_point_to_the_right_operator():
    assert (
        "use '%' for a term-by-term division"
        in fails("1 / v", sfl.SFLShapeError, "divide", "v").message
    )
    assert (
        "use ':' for a term-by-term product"
        in fails("M * w", sfl.SFLShapeError, "multiply", "*").message
    )


def test_errors_inside_nested_expressions_point_at_the_inner_operator():
    text = "sin(s) + 2*(M * (1|2|3)) - v"
    err = fails(text, sfl.SFLShapeError, "cannot multiply a 2x2 matrix by a 3-vector", "*")
    assert err.start == text.index("M * (") + 2


def test_shape_errors_per_particle():
    parts = {"x": np.zeros((4, 2)), "q": np.zeros(4)}
    with pytest.raises(sfl.SFLShapeError, match="fmin needs a scalar per particle, not a 2-vector"):
        sfl.evaluate("fmin(x)", particles=parts)
    with pytest.raises(sfl.SFLShapeError, match="fmax needs a scalar per particle"):
        sfl.evaluate("fmax(x)", particles=parts)
    with pytest.raises(sfl.SFLShapeError, match="cannot add a 2-vector and a 3-vector"):
        sfl.evaluate("x + w", particles=parts, w=V3)
    with pytest.raises(sfl.SFLShapeError, match="both arguments need the same shape"):
        sfl.evaluate("rand(x, 1)", particles=parts, key=jax.random.key(0))
    with pytest.raises(ValueError, match="disagree on the particle count"):
        sfl.evaluate("x", particles={"x": np.zeros(3), "y": np.zeros(4)})


# --- names -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, guess",
    [
        ("sinn(s)", "sin"),
        ("Sin(s)", "sin"),
        ("expp(s)", "exp"),
        ("atann2(s, s)", "atan2"),
        ("tranpose(v)", "transpose"),
        ("determinat(M)", "determinant"),
        ("fsumm(s)", "fsum"),
        ("eulr(s, s, dt)", "euler"),
    ],
)
def test_unknown_function_with_a_close_match(text, guess):
    name = text.split("(")[0]
    err = fails(
        text,
        sfl.UnknownFunctionError,
        f"'{name}' is not an SFL function (did you mean '{guess}'?)",
        name,
    )
    assert str(err).startswith("Unknown function: ")


def test_unknown_function_without_a_close_match():
    err = fails(
        "s + zzqqxx(1)", sfl.UnknownFunctionError, "'zzqqxx' is not an SFL function", "zzqqxx"
    )
    assert "did you mean" not in err.message
    assert "nauticle functions" in err.hint


@pytest.mark.parametrize(
    "text, name, guess",
    [
        ("velocty*2", "velocty", "velocity"),
        ("1 + Velocity", "Velocity", "velocity"),
        ("pii/2", "pii", "pi"),
        ("tru + 1", "tru", "true"),
    ],
)
def test_unknown_symbol_with_a_close_match(text, name, guess):
    err = fails(
        text,
        sfl.UnknownSymbolError,
        f"'{name}' is not defined (did you mean '{guess}'?)",
        name,
        velocity=1.0,
    )
    assert f"sfl.evaluate(text, {name}=...)" in err.hint


def test_unknown_symbol_without_a_close_match():
    err = fails(
        "s * qwertyuiop", sfl.UnknownSymbolError, "'qwertyuiop' is not defined", "qwertyuiop"
    )
    assert "did you mean" not in err.message


@pytest.mark.parametrize(
    "text, name", [("sin", "sin"), ("2*exp + 1", "exp"), ("magnitude|1", "magnitude"), ("if", "if")]
)
def test_function_name_used_as_a_symbol(text, name):
    fails(text, sfl.SFLArgumentError, f"'{name}' is a function; call it as {name}(...)", name)


def test_constant_called_as_a_function():
    fails("pi(2)", sfl.SFLArgumentError, "'pi' is a built-in constant, not a function", "pi")


def test_builtin_constants_have_their_values():
    assert float(sfl.evaluate("pi")) == np.pi
    assert [
        float(sfl.evaluate(n))
        for n in ("true", "false", "periodic", "symmetric", "cutoff", "ASCII", "BINARY")
    ] == [1.0, 0.0, 0.0, 1.0, 2.0, 0.0, 1.0]


# --- arity ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, message",
    [
        ("atan2(1)", "atan2 takes 2 arguments (atan2(y, x)), got 1"),
        ("sin()", "sin takes 1 argument (sin(x)), got 0"),
        ("sin(1, 2)", "sin takes 1 argument (sin(x)), got 2"),
        ("limit(1, 2)", "limit takes 3 arguments (limit(x, lo, hi)), got 2"),
        ("verlet_r(1, 2, 3)", "verlet_r takes 4 arguments (verlet_r(r, v, a, dt)), got 3"),
        ("if(1, 2)", "if takes 3 arguments (if(cond, a, b)), got 2"),
        ("elem(M, 1)", "elem takes 3 arguments (elem(T, row, col)), got 2"),
        ("fsum()", "fsum takes 1 argument (fsum(expr)), got 0"),
        ("rand(1)", "rand takes 2 arguments (rand(lo, hi)), got 1"),
        ("corrector(s, s)", "corrector takes 3 arguments (corrector(x, xdot, dt)), got 2"),
    ],
)
def test_wrong_arity(text, message):
    fails(text, sfl.SFLArgumentError, message, text)


def test_every_function_reports_its_arity():
    """Calling any registered function with one argument too many names its arity."""
    for name, spec in operators.REGISTRY.functions.items():
        n = max(spec.arity) + 1
        text = f"{name}({', '.join(['1'] * n)})"
        with pytest.raises(sfl.SFLArgumentError) as info:
            sfl.evaluate(text)
        assert f"{name} takes {spec.arity_text()} argument" in info.value.message
        assert spec.signature in info.value.message and f"got {n}" in info.value.message


# --- names that are reserved but not provided -------------------------------------------------


@pytest.mark.parametrize(
    "text, name, hint",
    [
        ("div(v)", "div", "sph_D"),
        ("grad(s)", "grad", "sph_G"),
        ("hysteron(s, 1, 2, s)", "hysteron", "not provided"),
        ("int1(s, dt)", "int1", "euler"),
    ],
)
def test_not_available(text, name, hint):
    err = fails(text, sfl.UnknownFunctionError, f"'{name}' is not available in nauticle-jax", name)
    assert hint in err.hint
    if name in ("div", "grad"):
        assert "never implemented in the original" in err.hint


# --- history and randomness -------------------------------------------------------------------


def test_history_and_key_errors():
    fails("corrector(s, s, dt)", sfl.SFLArgumentError, "'s' has no history here", "s")
    fails("verlet_v(v, v, dt)", sfl.SFLArgumentError, "'v' has no history here", "v")
    fails(
        "corrector(2*s, s, dt)",
        sfl.SFLArgumentError,
        "argument 1 of corrector must be a field or variable name",
        "2*s",
    )
    fails("1 + rand(0, 1)", sfl.SFLArgumentError, "random numbers need a PRNG key", "rand(0, 1)")


# --- arguments that must be known before the run ----------------------------------------------


def test_identity_needs_n_known_before_the_run():
    @jax.jit
    def f(n):
        return sfl.evaluate("identity(n)", n=n)

    with pytest.raises(sfl.SFLArgumentError) as info:
        f(2.0)
    err = info.value
    assert "argument 1 of identity must be known before the run" in err.message
    check(err, "identity(n)", "n")
    # the same value known before the run is fine, also under jit
    np.testing.assert_array_equal(jax.jit(lambda: sfl.evaluate("identity(n)", n=2.0))(), np.eye(2))


def test_a_jax_array_counts_as_not_known_before_the_run():
    # jax arrays are treated like traced values; NumPy arrays and Python numbers are static
    with pytest.raises(sfl.SFLArgumentError, match="must be known before the run"):
        sfl.evaluate("identity(n)", n=jnp.asarray(2.0))
    np.testing.assert_array_equal(sfl.evaluate("identity(n)", n=np.asarray(3.0)), np.eye(3))


def test_identity_with_a_per_particle_argument():
    with pytest.raises(sfl.SFLArgumentError, match="must be known before the run"):
        sfl.evaluate("identity(n)", particles={"n": np.full(3, 2.0)})


def test_matrix_power_needs_an_exponent_known_before_the_run():
    text = "M^k"
    with pytest.raises(sfl.SFLShapeError) as info:
        jax.jit(lambda k: sfl.evaluate(text, M=M2, k=k))(2.0)
    err = info.value
    assert "a matrix power needs an exponent known before the run" in err.message
    check(err, text, "k")
    out = jax.jit(lambda m: sfl.evaluate(text, M=m, k=2.0))(M2)  # a traced base is fine
    np.testing.assert_allclose(np.asarray(out), M2 @ M2)


def test_where_is_attached_to_evaluation_errors():
    from sfl.standalone import _PlainContext

    ctx = _PlainContext(operators.REGISTRY, np.float64, {"v": V2}, None, None)
    with pytest.raises(sfl.SFLShapeError) as info:
        sfl.evaluate_expression(sfl.parse("v + 1"), ctx, where="equations[0] 'x'")
    assert str(info.value).startswith("Shape error in equations[0] 'x': cannot add")


@pytest.mark.parametrize(
    "text, message, marked",
    [
        ("elem(M, 1e999, 0)", "elem index (inf, 0) is not a finite number", "elem(M, 1e999, 0)"),
        ("elem(M, 0, 0/0)", "elem index (0, nan) is not a finite number", "elem(M, 0, 0/0)"),
        ("identity(1e999)", "identity(n) needs n = 1, 2 or 3", "1e999"),
        ("identity(0/0)", "identity(n) needs n = 1, 2 or 3", "0/0"),
        ("M^1e999", "non-negative integer exponent, not inf", "1e999"),
        ("M^-1e999", "non-negative integer exponent, not -inf", "-1e999"),
        ("M^(0/0)", "non-negative integer exponent, not nan", "0/0"),
    ],
)
def test_non_finite_static_arguments(text, message, marked):
    """inf and nan where an integer is needed are SFL errors (not OverflowError/ValueError)."""
    fails(text, sfl.SFLShapeError, message, marked)
