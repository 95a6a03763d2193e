"""Shared helpers for the benchmark scripts: timing medians, machine info, saving results."""

from __future__ import annotations

import contextlib
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def machine() -> dict:
    """What the numbers were measured on."""
    import jax

    return {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "cpus": os.cpu_count(),
        "devices": [str(d) for d in jax.devices()],
    }


def median_time(fn, repeats: int = 5) -> tuple[float, list[float]]:
    """Median wall time of ``fn()`` (which must block until its result is ready)."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), times


def save(name: str, payload: dict, out: Path | None = None) -> Path:
    """Write ``benchmarks/results/<name>.json`` (or ``out``) and return its path.

    The file holds the machine, the command that made it and ``payload``. Figures quoted in
    the README or in docstrings are read from such files committed under docs/benchmarks/
    (``--out docs/benchmarks/<name>.json``); benchmarks/results/ is not committed.
    """
    path = RESULTS / f"{name}.json" if out is None else Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    command = "python " + " ".join([os.path.relpath(sys.argv[0])] + sys.argv[1:])
    payload = {"machine": machine(), "command": command, **payload}
    path.write_text(json.dumps(payload, indent=2) + "\n")
    return path


@contextlib.contextmanager
def worktree(rev: str):
    """A temporary git worktree of ``rev`` (the repository's own history), removed after."""
    root = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(
            ["git", "worktree", "add", "--detach", str(tree), rev],
            cwd=root,
            check=True,
            capture_output=True,
        )
        try:
            yield tree
        finally:
            subprocess.run(
                ["git", "worktree", "remove", "--force", str(tree)],
                cwd=root,
                check=False,
                capture_output=True,
            )


def short_rev(rev: str) -> str:
    """``git rev-parse --short rev`` of this repository."""
    root = Path(__file__).resolve().parents[1]
    return subprocess.run(
        ["git", "rev-parse", "--short", rev], cwd=root, capture_output=True, text=True, check=True
    ).stdout.strip()
