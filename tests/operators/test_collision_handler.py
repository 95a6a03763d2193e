"""``collision_handler(R, unused, cond, r, c)`` (operators/collision.py) against a hand
computation and an independent loop over pairs.

Four discs on a line (radii 0.4, 0.5, 0.6, 0.5) are moved by a prescribed back-and-forth
motion (no forces): disc 0 moves right and disc 2 left at 1 m/s for 41 steps, then back,
with a period of 0.8 s (80 steps of 0.01 s); disc 1 and disc 3 stand still, disc 3 has
``cond = 0`` and overlaps disc 2 at the start. Checked against a plain Python loop with a
dictionary of contacts (created when ``d < R_i + R_j`` and both conditions hold, forgotten
when not; an up event when the overlap exceeds ``beta = (R_i + R_j)/100`` fixed at the
contact's start, once per contact; all decrements of a step from the radii at its start):
the event counts of every step and the radii to 1e-14; the first events by hand.
"""

import meshio
import numpy as np
import pytest

from nauticle_jax.case import case_from_text
from nauticle_jax.rollout import Rollout
from nauticle_jax.scene import Scene

SCENE = """
simulation:
  case:
    workspace:
      constants:
        - rexp: 0.2
        - c: 0.005
      variables:
        - dt: 0.01
        - T: 0
      particle_system:
        domain: {cell_size: 1.25|1.25, minimum: 0|0, maximum: 4|2, boundary: cutoff|cutoff}
        grid: {gid: 0, file: points.txt}
      fields:
        - R: 0.5
          file: R.txt
        - v: 0|0
          file: v.txt
        - on: neq(id, 3)
        - n: 0
    equations:
      - move: r = r + v*dt*(1 - 2*gt(mod(T, 0.8), 0.4))
      - collide: n = collision_handler(R, 0, on, rexp, c)
      - clock: T = T + dt
  parameter_space:
    simulated_time: 0.35
    print_interval: 0.35
"""
X0 = np.array([0.8, 2.0, 3.395, 4.395])
R0 = np.array([0.4, 0.5, 0.6, 0.5])
V = np.array([1.0, 0.0, -1.0, 0.0])
ON = np.array([1, 1, 1, 0])
STEPS, DT, REXP, C = 200, 0.01, 0.2, 0.005


def oracle():
    """Counts ``(steps, 4)`` and radii ``(steps, 4)`` after every step, pair by pair."""
    x, radius, t = X0.copy(), R0.copy(), 0.0
    contacts: dict[tuple[int, int], list[float]] = {}  # (i, j) -> [state, beta]
    counts, radii = [], []
    for _ in range(STEPS):
        x = x + V * DT * (1 - 2 * float(np.mod(t, 0.8) > 0.4))
        events, wear, kept = np.zeros(4), np.zeros(4), {}
        for i in range(4):
            for j in range(i + 1, 4):
                reach, d = radius[i] + radius[j], abs(x[j] - x[i])
                if not (d < reach and ON[i] and ON[j]):
                    continue
                state, beta = contacts.get((i, j), [0.0, reach / 100])
                if state == 0 and reach - d > beta:
                    state = 1.0
                    events[[i, j]] += 1
                    wear[i] += C * radius[i] ** (1 + REXP) * radius[j] ** (1 - REXP) / reach
                    wear[j] += C * radius[j] ** (1 + REXP) * radius[i] ** (1 - REXP) / reach
                kept[i, j] = [state, beta]
        contacts = kept
        radius = radius - wear
        t = t + DT
        counts.append(events)
        radii.append(radius.copy())
    return np.array(counts), np.array(radii)


def write_inputs(folder):
    np.savetxt(folder / "points.txt", np.stack([X0, np.full(4, 1.25)], 1), fmt="%.17g")
    np.savetxt(folder / "R.txt", R0[:, None], fmt="%.17g")
    np.savetxt(folder / "v.txt", np.stack([V, np.zeros(4)], 1), fmt="%.17g")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("collision")
    write_inputs(folder)
    scene = Scene(case_from_text(SCENE, file=folder / "scene.yaml"))
    roll = Rollout(
        scene,
        steps=STEPS,
        observables={"R": "R", "n": "n"},
        checkpoint=None,
        neighbour_capacity=(3, 0, 4),
    )
    out = roll(scene.params)
    return scene, np.asarray(out["n"]), np.asarray(out["R"]), roll.final_state(scene.params)


def test_the_radii_shrink_once_per_contact_as_by_hand(run):
    """Step 30 (the 31st): the overlaps of discs 0-1 (0.9 - 0.89 = 0.01 > 0.009) and 1-2
    (1.1 - 1.085 = 0.015 > 0.011) pass their thresholds together: disc 1 counts 2 events and
    loses c (0.5^1.2 0.4^0.8/0.9 + 0.5^1.2 0.6^0.8/1.1), discs 0 and 2 one each; nothing
    more happens while the contacts last (the state stays up) and disc 3 (cond = 0) never
    takes part, although it overlaps disc 2 by 0.1 at the start."""
    scene, counts, radii, _ = run
    assert scene.plan.field("R").written  # the operator's side effect carries R
    first = np.nonzero(counts.sum(axis=1))[0][0]
    assert first == 30
    assert counts[30].tolist() == [1.0, 2.0, 1.0, 0.0]
    a, b, c = R0[:3]
    want = R0.copy()
    want[0] -= C * a**1.2 * b**0.8 / (a + b)
    want[1] -= C * b**1.2 * a**0.8 / (a + b) + C * b**1.2 * c**0.8 / (b + c)
    want[2] -= C * c**1.2 * b**0.8 / (b + c)
    assert radii[30] == pytest.approx(want, abs=1e-15)
    assert np.all(radii[:30] == R0)
    assert np.all(counts[31:80] == 0)  # one event per contact: none while it lasts
    assert np.all(counts[:, 3] == 0) and np.all(radii[:, 3] == 0.5)


def test_counts_and_radii_match_a_loop_over_pairs(run):
    """All 200 steps (2.5 periods: the contacts open and close again, each closing has one
    event, at steps 30, 110, 111 and 191): counts equal and radii within 1e-14 of the loop's;
    6 events for disc 1, 12 in all; at the end two contacts are stored, in both rows, up."""
    _, counts, radii, state = run
    want_counts, want_radii = oracle()
    assert np.array_equal(counts, want_counts)
    assert np.abs(radii - want_radii).max() < 1e-14
    assert counts[:, 1].sum() == 6 and counts.sum() == 12
    mem = next(iter(state.pairs.values()))
    stored = np.asarray(mem.partner) >= 0
    assert stored.sum() == 4  # at the end: two contacts, stored in both rows
    assert np.all(np.asarray(mem.data["state"])[stored] == 1)


def test_contacts_are_written_to_vtk_as_lines(tmp_path):
    """A run to t = 0.35 (step 35: discs 0-1 and 1-2 touch, both up since step 30): the
    frame holds the two contacts as lines with the original's cell data: initial_length
    (the distance at their first step), alpha = 0, beta = (R_i + R_j)/100 of their start,
    state 1 and event 0 (no event in that step)."""
    write_inputs(tmp_path)
    scene = Scene(case_from_text(SCENE, file=tmp_path / "scene.yaml"))
    scene.run(tmp_path / "out")
    mesh = meshio.read(str(tmp_path / "out" / "step_0001.vtk"))
    block = [c.type for c in mesh.cells].index("line")
    np.testing.assert_array_equal(mesh.cells[block].data, [[0, 1], [1, 2]])
    data = {k: np.asarray(v[block]) for k, v in mesh.cell_data.items()}
    np.testing.assert_allclose(data["beta"], [0.009, 0.011], rtol=1e-12)
    np.testing.assert_array_equal(data["alpha"], [0.0, 0.0])
    np.testing.assert_array_equal(data["state"], [1.0, 1.0])
    np.testing.assert_array_equal(data["event"], [0.0, 0.0])
    # both contacts began at step 29, after 30 moves: d = 1.2 - 0.3 (0.9 less 3e-16 in
    # floating point, inside R_0 + R_1 = 0.9) and 1.395 - 0.3 (inside 1.1)
    np.testing.assert_allclose(data["initial_length"], [0.9, 1.095], atol=1e-12)
