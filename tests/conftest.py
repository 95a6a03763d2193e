"""Test configuration: double precision available for every test.

Float64 is switched on for the whole test session so that tests can run the same scene in
float32 and float64 side by side (float32 arrays are requested explicitly by dtype).
Rank promotion stays at JAX's default: jax-md relies on implicit broadcasting internally.
The command line's compilation cache is a fresh directory per session.
"""

import os
import tempfile

import jax
import pytest

import operators  # noqa: F401  (installs the standard SFL vocabulary for sfl.evaluate)

jax.config.update("jax_enable_x64", True)

# the command line's persistent compilation cache goes to a directory of this session, not
# to the user's ~/.cache (a test that checks the cache itself sets its own); it serves the
# command lines started as subprocesses. This process compiles once now, which fixes its own
# cache as none (JAX decides at the first compilation), so the in-process command-line tests
# do not make every later compilation of the session write a cache entry.
os.environ.setdefault("NAUTICLE_JAX_CACHE", tempfile.mkdtemp(prefix="nauticle-jax-cache-"))
jax.jit(lambda x: x + 1)(1.0)


@pytest.fixture
def host_path_calls(monkeypatch):
    """Count the SFL evaluator's host-path calls (``sfl.evaluator._on_host``): the list gets
    one bool per call, True where the NumPy twin gave the value."""
    from sfl import evaluator

    on_host = evaluator._on_host
    taken: list[bool] = []

    def counted(host, datas):
        out = on_host(host, datas)
        taken.append(out is not None)
        return out

    monkeypatch.setattr(evaluator, "_on_host", counted)
    return taken
