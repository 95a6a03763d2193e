"""Shared set-up of the notebooks: where the repository is, quick mode, the output folder.

Imported by every notebook (``from _setup import ROOT, QUICK, OUTPUT``); it works when a
notebook runs as ``python notebooks/NAME.py`` (the script's folder is on ``sys.path``) and
when it is opened in Jupyter from ``notebooks/`` (the working folder is on ``sys.path``).
Not a notebook itself: ``tests/notebooks/test_notebooks.py`` skips files starting with ``_``.
"""

import os
from pathlib import Path


def repository_root() -> Path:
    """The repository root: the nearest folder above this file holding ``cases/``."""
    here = Path(__file__).resolve().parent
    for folder in (here, *here.parents):
        if (folder / "cases").is_dir() and (folder / "nauticle_jax").is_dir():
            return folder
    raise FileNotFoundError("the notebooks must stay inside the nauticle-jax repository")


ROOT = repository_root()
#: reduced-size mode (``NAUTICLE_NOTEBOOK_QUICK=1``), what the test suite runs
QUICK = os.environ.get("NAUTICLE_NOTEBOOK_QUICK", "") not in ("", "0")
#: where figures and tables go (``$NAUTICLE_NOTEBOOK_OUTPUT``, default ``notebooks/output``)
OUTPUT = Path(os.environ.get("NAUTICLE_NOTEBOOK_OUTPUT", ROOT / "notebooks" / "output"))
OUTPUT.mkdir(parents=True, exist_ok=True)


def print_fit_progress(row: dict) -> None:
    """``progress=`` callback for ``nj.fit``: one line per iteration (loss, gradient norm, values)."""
    values = "  ".join(f"{k} = {v:.8g}" for k, v in row["params"].items())
    print(
        f"  iter {row['iteration']:3d}  loss {row['loss']:.3e}  |grad| {row['grad_norm']:.2e}"
        f"  {values}",
        flush=True,
    )
