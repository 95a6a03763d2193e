"""Every scene in cases/ plans to the same bits with the NumPy twins as without them.

The constants, the domain, the grids and the parameter space are evaluated before the run;
known values go through the NumPy twins of the exact SFL operations (``FunctionSpec.host``)
instead of small XLA programs. Each scene's :class:`Plan` and :class:`Setup` (every array and
number in them) must be bit-for-bit those of the XLA path.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import operators
from nauticle_jax.case import load_case
from nauticle_jax.plan import make_plan
from sfl import evaluator

ROOT = Path(__file__).resolve().parents[2]
CASES = sorted((ROOT / "cases").glob("*.yaml"))


def numbers(obj, path: str = "", out: dict | None = None) -> dict[str, np.ndarray]:
    """Every array and number reachable from ``obj`` through dataclasses, dicts and
    sequences, by its path."""
    out = {} if out is None else out
    if isinstance(obj, (np.ndarray, float, int, np.floating, np.integer)):
        out[path] = np.asarray(obj)
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            numbers(getattr(obj, f.name), f"{path}.{f.name}", out)
    elif isinstance(obj, dict):
        for k, v in obj.items():
            numbers(v, f"{path}[{k!r}]", out)
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            numbers(v, f"{path}[{i}]", out)
    return out


@pytest.mark.parametrize("path", CASES, ids=[p.stem for p in CASES])
def test_plan_is_the_same_with_and_without_the_host_path(path, monkeypatch, host_path_calls):
    case = load_case(path)
    fast = numbers(make_plan(case, operators.REGISTRY))
    monkeypatch.setattr(evaluator, "_on_host", lambda host, datas: None)
    slow = numbers(make_plan(case, operators.REGISTRY))
    assert fast.keys() == slow.keys()
    differ = [
        k for k in fast if fast[k].dtype != slow[k].dtype or fast[k].tobytes() != slow[k].tobytes()
    ]
    assert not differ, differ[:5]
    assert len(fast) > 100
    if path.stem == "taylor_green":
        assert sum(host_path_calls) >= 30  # the host path is taken for the scene's constants
