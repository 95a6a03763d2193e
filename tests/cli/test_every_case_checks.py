"""Every scene shipped in ``cases/`` loads and traces (``nauticle check``).

A scene that a change of the language or the engine breaks fails here by name, before a user
runs it. Only the check (an abstract trace of one step and of the outputs), not a run.
"""

from pathlib import Path

import pytest

import nauticle_jax as nj

CASES = sorted((Path(__file__).resolve().parents[2] / "cases").glob("*.yaml"))


def test_the_cases_folder_is_found():
    assert len(CASES) >= 15


@pytest.mark.parametrize("path", CASES, ids=[p.stem for p in CASES])
def test_case_checks(path):
    scene = nj.load(path)
    scene.check()
    assert scene.plan.n > 0
