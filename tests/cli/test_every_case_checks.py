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


def test_checking_a_scene_allocates_no_neighbour_list():
    """``nauticle check`` and ``plan`` trace with a placeholder list; the state's real list is
    allocated (from the initial positions) only when the state is first read."""
    scene = nj.load(CASES[0].parent / "taylor_green.yaml")
    scene.check()
    inter = scene.program.interactions
    assert inter._initial is None
    assert scene.probe_state.neighbours.capacity == 1 and bool(
        scene.probe_state.neighbours.did_overflow
    )
    nl = scene.state.neighbours
    assert inter._initial is nl and nl.capacity > 20 and not bool(nl.did_overflow)
    assert scene.state is scene.state  # allocated once
