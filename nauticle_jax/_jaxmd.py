"""jax-md's ``partition`` module, imported without running jax-md's package ``__init__``.

``import jax_md`` imports every jax-md subsystem (rigid bodies, neural networks, energies),
which takes about 7 s on this machine; the engine needs only ``partition`` and ``space``
(about 1 s). If jax-md is not imported yet, its package is created without executing the
``__init__``, the two modules are imported, and the bare package is removed again, so a
later ``import jax_md`` by user code runs the real ``__init__`` and reuses these modules.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys


def _load():
    if "jax_md" in sys.modules:
        return importlib.import_module("jax_md.partition")
    spec = importlib.util.find_spec("jax_md")
    if spec is None:  # pragma: no cover - jax-md is a core dependency
        raise ImportError("jax-md is not installed (pip install jax-md)")
    sys.modules["jax_md"] = importlib.util.module_from_spec(spec)
    try:
        return importlib.import_module("jax_md.partition")
    finally:
        del sys.modules["jax_md"]


partition = _load()
