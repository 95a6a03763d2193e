"""Every notebook (``notebooks/*.py``, jupytext percent scripts) runs to the end in quick mode.

Each script is executed as ``python notebooks/NAME.py`` in a subprocess with the repository
root as working directory and ``NAUTICLE_NOTEBOOK_QUICK=1`` (its reduced-size mode); a
notebook's own asserts decide success, so a zero exit code is the check. Outputs go to a
temporary folder through ``NAUTICLE_NOTEBOOK_OUTPUT`` (notebooks that ignore it write to
``notebooks/output/``). New notebooks are picked up automatically.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("[!_]*.py"))  # _setup.py is shared code
TIMEOUT_S = 600


@pytest.mark.slow
@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_in_quick_mode(notebook, tmp_path):
    env = dict(
        os.environ,
        NAUTICLE_NOTEBOOK_QUICK="1",
        NAUTICLE_NOTEBOOK_OUTPUT=str(tmp_path),
        MPLBACKEND="Agg",
    )
    out = subprocess.run(
        [sys.executable, str(notebook.relative_to(ROOT))],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )
    assert out.returncode == 0, (
        f"{notebook.name} exited with {out.returncode}\n--- stdout (tail) ---\n"
        f"{out.stdout[-3000:]}\n--- stderr (tail) ---\n{out.stderr[-6000:]}"
    )
