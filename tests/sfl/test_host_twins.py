"""The NumPy twins of SFL functions (``FunctionSpec.host``) give XLA's results bit for bit.

Values known before the run (constants, literals) are computed by a function's NumPy twin
instead of one small XLA program per operation; the twin must not change a single bit of any
scene's constants. Checked on normal, special (signed zeros, infinities, NaN, the largest and
smallest normal numbers) and subnormal values in float32 and float64: where the evaluator
takes the host path (:func:`sfl.evaluator._on_host` does not decline) the result equals the
XLA one exactly; subnormal inputs and results, which XLA on the CPU flushes to zero, are left
to XLA.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import operators
import sfl
from sfl import evaluator

REG = operators.REGISTRY
TWINS = sorted(
    name for name, spec in {**REG.operators, **REG.functions}.items() if spec.host is not None
)
DTYPES = [np.float64, np.float32]


def spec_of(name):
    return REG.operators.get(name) or REG.functions[name]


def sample(dtype, rng) -> np.ndarray:
    info = np.finfo(dtype)
    special = [0.0, -0.0, 1.0, -1.0, 3.0, 0.1, 2.9999999, 1e-7, np.inf, -np.inf, np.nan]
    edges = [info.tiny, -info.tiny, info.max, -info.max, info.smallest_subnormal, info.tiny / 3]
    scales = [10.0, 1e-30 if dtype == np.float64 else 1e-3, float(info.tiny) * 1e3]
    rand = [rng.standard_normal(150) * s for s in scales]
    with np.errstate(all="ignore"):
        return np.concatenate([np.array(special + edges, dtype)] + [r.astype(dtype) for r in rand])


def test_the_twins_are_the_exact_operations():
    """Which functions have a twin: the IEEE-exact ones (not pow, transcendental functions,
    min/max/sgn, whose zeros' signs differ, or mod, whose quotient may be subnormal)."""
    assert TWINS == sorted(["+", "-", "*", "/", ":", "%", "neg", "sqrt", "abs", "floor", "trunc"])


@pytest.mark.parametrize("dtype", DTYPES, ids=["f64", "f32"])
@pytest.mark.parametrize("name", TWINS)
def test_twin_equals_xla_bit_for_bit(name, dtype):
    spec = spec_of(name)
    rng = np.random.default_rng(7)
    x = sample(dtype, rng)
    if spec.arity == (1,):
        args = [(v,) for v in x]
    else:
        a, b = rng.choice(x, 3000), rng.choice(x, 3000)
        args = list(zip(a, b)) + [(v, v) for v in x]
    xla = jax.jit(jax.vmap(spec.impl))(*[jnp.asarray(np.array(col, dtype)) for col in zip(*args)])
    xla = np.asarray(xla)
    taken = 0
    for k, values in enumerate(args):
        host = evaluator._on_host(spec.host, [np.asarray(v, dtype) for v in values])
        if host is None:
            continue
        taken += 1
        assert host.dtype == dtype
        same = host.tobytes() == xla[k].tobytes() or (np.isnan(host) and np.isnan(xla[k]))
        assert same, (name, values, host, xla[k])
    assert taken > 0.8 * len(args)  # the host path is the rule, not the exception


def test_subnormal_values_are_left_to_xla():
    tiny = np.finfo(np.float64).tiny
    div = spec_of("/").host
    assert evaluator._on_host(div, [np.asarray(tiny / 4), np.asarray(2.0)]) is None  # input
    assert evaluator._on_host(div, [np.asarray(tiny), np.asarray(4.0)]) is None  # result
    assert evaluator._on_host(div, [np.asarray(1.0), np.asarray(0.0)]) == np.inf  # silently


def test_products_of_tensors_are_left_to_xla():
    mul = spec_of("*").host
    m = np.eye(2)
    assert mul(m, np.ones(2)) is None
    assert np.array_equal(mul(np.asarray(2.0), m), 2 * m)


def test_constants_of_an_expression_are_the_same_either_way(monkeypatch, host_path_calls):
    """A whole expression of known values, with and without the host path."""
    text = "(floor(L/2/(dx*3.1)) * sqrt(2)/3 - abs(-dx)^2 / 7) * (1|2):(3|4) % (5|7)"
    symbols = {"L": 1.0, "dx": 1.0 / 50}
    fast = {dtype: np.asarray(sfl.evaluate(text, dtype=dtype, **symbols)) for dtype in DTYPES}
    assert sum(host_path_calls) >= 20  # every operation but the power, in both dtypes
    monkeypatch.setattr(evaluator, "_on_host", lambda host, datas: None)
    for dtype in DTYPES:
        slow = np.asarray(sfl.evaluate(text, dtype=dtype, **symbols))
        assert fast[dtype].dtype == slow.dtype == dtype
        assert fast[dtype].tobytes() == slow.tobytes()
