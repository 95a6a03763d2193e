"""The splitter block: adaptive refinement by splitting (features §5.1-5.2).

Every expected daughter is computed here in NumPy from the formulas of features §5.2, one
candidate at a time, and matched to the step's result. Tolerances (float64): positions
1e-14 absolute (a few ulp of a coordinate of order 1, the cos/sin of NumPy and XLA may
differ by an ulp); radii and masses 1e-15 relative (one product or quotient); every other
field is copied and must be equal bit for bit.

What the algorithm guarantees, and so what is asserted on conservation:

* mass: each split shares m among its n + P daughters (the parent or its copy counts as one
  with P), so the total is kept to round-off (with ``passive`` the parent keeps its mass
  too, and the total grows by design: not asserted there);
* linear momentum: daughters copy the parent's velocity, so sum(m v) is kept to round-off;
* centre of mass and angular momentum sum(m r x v): kept only if the daughters' offsets
  cancel, sum_k o_k = 0. That holds for a 2-D ring of n >= 2 and for a 3-D zig-zag ring
  of even n (daughters = 6 here). It does NOT hold for a 2-D ring of one daughter
  (daughters = 2, parent = 1) nor for an odd 3-D ring, whose z offsets sum to -eps R/sqrt(2)
  (k = 0 is below): there the centre of mass moves down by m/(n + P) eps R/sqrt(2) per
  split, which the last conservation test checks. No intrinsic spin is given to the
  daughters, so L = sum(m r x v) is the only angular momentum there is.
"""

import math
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import nauticle_jax as nj
from nauticle_jax.case import case_from_text
from nauticle_jax.errors import CaseError
from nauticle_jax.scene import Scene
from sfl import SFLError

GRIDS = {
    2: """        grid: {gid: 0, gpos: 0.5|0.5, gsize: 1|1, gip_dist: dx|dx}
        grid: {gid: 7, gpos: 2.5|2.5, gsize: 1|0.5, gip_dist: dx|dx}
""",
    3: """        grid: {gid: 0, gpos: 0.5|0.5|0.5, gsize: 1|1|0.5, gip_dist: dx|dx|dx}
        grid: {gid: 7, gpos: 2.5|2.5|2.5, gsize: 0.5|0.5|0.5, gip_dist: dx|dx|dx}
""",
}


def scene_text(dim, splitter, fields="", domain="", equations=""):
    """A box of 4^dim cells of 0.5 with two grids (gid 0 and 7); no interactions. The
    splitter reads its per-particle values from fields the tests set directly."""
    vec = "|".join(["0"] * dim)
    return f"""
simulation:
  case:
    workspace:
      constants:
        - dx: 0.25
      variables:
        - dt: 0.1
        - T: 0
      particle_system:
        domain: {{cell_size: {"|".join(["0.5"] * dim)}, minimum: {vec}, maximum: \
{"|".join(["8"] * dim)}, boundary: {"|".join(["cutoff"] * dim)}}}
{domain}{GRIDS[dim]}      fields:
        - h: dx*(1 + 0.05*id)
        - m: 1 + id
        - v: {"|".join(["1 + 0.1*id"] + ["0.5 - 0.2*id"] * (dim - 1))}
        - rho: 1000 + id
        - sel: 0
        - keep: 1
        - alpha: 0.9
        - eps: 0.4
        - rot: 0
        - A: 0
        - Pf: 0
{fields}    equations:
      - clock: T = T + dt
{equations}  splitter:
{splitter}  parameter_space:
    simulated_time: 0.2
    print_interval: 0.1
"""


PER_PARTICLE = """    condition: gt(sel, 0.5)
    parent: keep
    smoothing_ratio: alpha
    separation_parameter: eps
    rotation: rot
"""
DAUGHTERS = {2: 7, 3: 6}
ROOM = 600  # slots: every particle of these scenes may split in every step tested


class Split:
    """A compiled scene with its jitted step; ``go`` sets fields by slot and steps once."""

    def __init__(self, dim, splitter, daughters, passive=None, active=None, capacity=ROOM):
        self.dim, self.daughters, self.passive, self.active = dim, daughters, passive, active
        self.scene = Scene(case_from_text(scene_text(dim, splitter)), capacity=capacity)
        self.step = jax.jit(self.scene.step)

    def with_fields(self, state, **values):
        fields = dict(state.fields)
        for name, value in values.items():
            fields[name] = jnp.asarray(value, fields[name].dtype).reshape(fields[name].shape)
        return state.replace(fields=fields)

    def go(self, state):
        after = self.step(self.scene.params, state)
        assert int(after.counters["capacity_needed"]) <= self.scene.plan.capacity  # all fit
        return after, expected_split(
            host(state.fields), np.asarray(state.alive), self.dim, self.daughters,
            passive=self.passive, active=self.active,
        )  # fmt: skip


_SCENES = {}


def split_scene(key):
    """Module-wide compiled scenes (each compiles once)."""
    if key not in _SCENES:
        if key == "2d":
            block = PER_PARTICLE + "    daughters: 7\n    active: A\n"
            _SCENES[key] = Split(2, block, 7, active="A")
        elif key == "3d":
            block = PER_PARTICLE + "    daughters: 6\n    active: A\n"
            _SCENES[key] = Split(3, block, 6, active="A")
        elif key == "passive":
            block = PER_PARTICLE + "    daughters: 5\n    passive: Pf\n    active: A\n"
            _SCENES[key] = Split(2, block, 5, passive="Pf", active="A")
        elif key == "3d-odd":
            block = PER_PARTICLE + "    daughters: 5\n"
            _SCENES[key] = Split(3, block, 5)
    return _SCENES[key]


def host(fields):
    return {k: np.array(v) for k, v in fields.items()}


def expected_split(f, alive, dim, daughters, passive=None, active=None):
    """Features §5.2 in NumPy, one candidate (sel > 0.5) at a time in slot order.

    Returns ``(old, new)``: ``old`` maps the id of every particle living before the step to
    its expected fields afterwards (None: removed); ``new`` lists the expected daughters
    (their ``id`` entry is the parent's, to be replaced by a new one)."""
    old, new = {}, []
    for i in np.flatnonzero(alive):
        p = {k: v[i].copy() for k, v in f.items()}
        pid = int(p["id"])
        if not p["sel"] > 0.5:
            old[pid] = p
            continue
        P = int(p["keep"] != 0)
        R, m, alpha, eps, theta = p["h"], p["m"], p["alpha"], p["eps"], p["rot"]
        n = daughters - P if dim == 2 else daughters
        child = dict(p, h=alpha * R, m=m / (n + P))
        if passive is not None:  # the parent is kept unchanged, flagged; a copy at it if P
            old[pid] = dict(p, **{passive: np.float64(1.0)})
            if P:
                new.append(dict(child))
        elif P:  # the parent itself, in place: radius and mass of a daughter
            old[pid] = dict(child)
        else:
            old[pid] = None
        step = 2 * math.pi / n
        for k in range(n):
            a = k * step + theta
            if dim == 2:
                offset = eps * R * np.array([math.cos(a), math.sin(a)])
            else:
                s = eps * R / math.sqrt(2.0)
                offset = s * np.array([math.sin(a), math.cos(a), 2.0 * (k % 2) - 1.0])
            d = dict(child, r=p["r"] + offset)
            if active is not None:
                d[active] = np.float64(1.0)
            new.append(d)
    return old, new


def assert_fields_equal(got, want, what):
    for name, value in want.items():
        if name == "id":
            continue
        if name == "r":
            np.testing.assert_allclose(got[name], value, rtol=0, atol=1e-14, err_msg=what)
        elif name in ("h", "m"):
            np.testing.assert_allclose(got[name], value, rtol=1e-15, atol=0, err_msg=what)
        else:
            np.testing.assert_array_equal(got[name], value, err_msg=f"{what}: {name}")


def check_step(before, after, expected):
    """``after`` is ``before`` split as ``expected`` says, slot by slot; returns the slots
    of the new daughters."""
    (old, new), f0, f1 = expected, host(before.fields), host(after.fields)
    a0, a1 = np.asarray(before.alive), np.asarray(after.alive)
    next_id = int(before.counters["next_id"])
    ids = f1["id"][a1]
    assert len(np.unique(ids)) == len(ids), "two living particles share an id"
    assert np.all(f1["id"][~a1] == -1)
    # the particles that lived before: kept in their slots, changed as expected, or removed
    for slot in np.flatnonzero(a0):
        pid = int(f0["id"][slot])
        if old[pid] is None:
            assert not a1[slot], f"parent {pid} was not removed"
        else:
            assert a1[slot] and f1["id"][slot] == pid, f"particle {pid} left its slot"
            assert_fields_equal({k: v[slot] for k, v in f1.items()}, old[pid], f"id {pid}")
    # the daughters: new ids, in free slots (the lowest, removed parents' not yet reused)
    slots = np.flatnonzero(a1 & ~a0)
    assert len(slots) == len(new)
    np.testing.assert_array_equal(slots, np.flatnonzero(~a0)[: len(new)])
    new_ids = np.sort(f1["id"][slots])
    np.testing.assert_array_equal(new_ids, next_id + np.arange(len(new)))
    assert int(after.counters["next_id"]) == next_id + len(new)
    if new:  # match each expected daughter to the particle at its position
        want_r = np.array([d["r"] for d in new])
        dist = np.linalg.norm(f1["r"][slots][:, None, :] - want_r[None, :, :], axis=-1)
        match = np.argmin(dist, axis=0)
        assert len(set(match)) == len(new), "two expected daughters in the same place"
        for j, d in enumerate(new):
            got = {k: v[slots[match[j]]] for k, v in f1.items()}
            assert_fields_equal(got, d, f"daughter {j} of parent {int(d['id'])}")
    removed = sum(v is None for v in old.values())
    assert a1.sum() == a0.sum() + len(new) - removed
    return slots


@pytest.mark.parametrize("key", ["2d", "3d"])
def test_daughters_follow_the_formulas_for_parent_1_and_0(key):
    s = split_scene(key)
    state = s.scene.state
    ids = np.asarray(state.fields["id"])
    c = len(ids)
    last = int(ids.max())  # the last ones are of the second grid (gid 7)
    chosen = np.isin(ids, [1, 4, 5, 9, last - 3, last]) & np.asarray(state.alive)
    assert int(np.asarray(state.fields["gid"])[chosen].max()) == 7  # both grids split
    state = s.with_fields(
        state,
        sel=chosen,
        keep=np.isin(ids, [4, 9, last]),  # parent = 1 for these, 0 for the others
        alpha=0.7 + 0.01 * np.arange(c),
        eps=0.3 + 0.005 * np.arange(c),
        rot=0.25 - 0.3 * np.arange(c),
        rho=1000 + np.arange(c) ** 2,
    )
    after, expected = s.go(state)
    new = expected[1]
    assert len(new) == 6 * DAUGHTERS[s.dim] - (3 if s.dim == 2 else 0)  # 2-D: P counts
    check_step(state, after, expected)
    # 2-D: daughters 7 counts the centre (a ring of 6 and the parent); 3-D: a ring of 6
    # and the parent: either way the parent kept in place has 1/7 of the mass
    f, a = host(after.fields), np.asarray(after.alive)
    centre = a & (f["id"] == 4)
    np.testing.assert_allclose(f["m"][centre], (1 + 4) / 7, rtol=1e-15)  # m = 1 + id
    assert f["A"][centre] == 0  # the parent kept in place is not flagged active
    assert not (a & np.isin(f["id"], [1, 5, last - 3])).any()  # parent = 0: removed

    # a second step: the removed parents' slots are free now; an untouched particle, the
    # centre (again with the parent) and a daughter (without) split
    ids1 = np.asarray(after.fields["id"])
    newest = int(ids1.max())
    again = s.with_fields(
        after,
        sel=np.isin(ids1, [0, 4, newest]) & np.asarray(after.alive),
        keep=np.isin(ids1, [4]),
    )
    final, expected2 = s.go(again)
    slots = check_step(again, final, expected2)
    freed = np.flatnonzero(np.asarray(state.alive) & ~np.asarray(after.alive))
    assert set(freed) <= set(slots)  # the removed parents' slots come first (lowest free)


def conserved(state, dim):
    f, a = host(state.fields), np.asarray(state.alive)
    m, r, v = f["m"][a], f["r"][a], f["v"][a]
    p = (m[:, None] * v).sum(axis=0)
    if dim == 2:
        ang = np.sum(m * (r[:, 0] * v[:, 1] - r[:, 1] * v[:, 0]))
    else:
        ang = np.sum(m[:, None] * np.cross(r, v), axis=0)
    scale_p = np.sum(m * np.linalg.norm(v, axis=1))
    scale_l = np.sum(m * np.linalg.norm(r, axis=1) * np.linalg.norm(v, axis=1))
    com = (m[:, None] * r).sum(axis=0) / m.sum()
    return m.sum(), p, ang, com, scale_p, scale_l


def random_candidates(s, state, seed, fraction=0.35):
    rng = np.random.default_rng(seed)
    c = state.alive.shape[0]
    return s.with_fields(
        state,
        sel=rng.random(c) < fraction,
        keep=rng.random(c) < 0.5,
        alpha=rng.uniform(0.6, 0.95, c),
        eps=rng.uniform(0.2, 0.5, c),
        rot=rng.uniform(-math.pi, math.pi, c),
        m=rng.uniform(0.5, 3.0, c),
        h=rng.uniform(0.1, 0.4, c),
        v=rng.normal(size=(c, s.dim)),
    )


@pytest.mark.parametrize("key", ["2d", "3d"])
def test_many_candidates_conserve_mass_momentum_and_angular_momentum(key):
    s = split_scene(key)
    state = s.scene.state
    worst = np.zeros(4)
    for seed in range(2):  # two steps, each splitting about a third of the living particles
        state = random_candidates(s, state, seed)
        m0, p0, l0, c0, sp, sl = conserved(state, s.dim)
        live0 = int(np.asarray(state.alive).sum())
        after, expected = s.go(state)
        check_step(state, after, expected)  # distinct slots, live = old + new - removed
        old, new = expected
        assert int(np.asarray(after.alive).sum()) == live0 + len(new) - sum(
            v is None for v in old.values()
        )
        assert len(new) > 10
        m1, p1, l1, c1, _, _ = conserved(after, s.dim)
        errors = [
            abs(m1 - m0) / m0,
            np.max(np.abs(p1 - p0)) / sp,
            np.max(np.abs(l1 - l0)) / sl,
            np.max(np.abs(c1 - c0)),
        ]
        worst = np.maximum(worst, errors)
        state = after
    print(f"{key}: relative errors mass, momentum, angular momentum, com: {worst}")
    assert worst[0] < 1e-14
    assert worst[1] < 1e-14
    assert worst[2] < 1e-14
    assert worst[3] < 1e-14


def test_an_odd_3d_ring_keeps_mass_and_momentum_but_moves_the_centre_of_mass():
    s = split_scene("3d-odd")
    state = random_candidates(s, s.scene.state, 7)
    m0, p0, _, c0, sp, _ = conserved(state, 3)
    after, expected = s.go(state)
    check_step(state, after, expected)
    m1, p1, _, c1, _, _ = conserved(after, 3)
    assert abs(m1 - m0) / m0 < 1e-14
    assert np.max(np.abs(p1 - p0)) / sp < 1e-14
    f, a = host(state.fields), np.asarray(state.alive)
    split = a & (f["sel"] > 0.5)
    # each split moves m/(n+P) eps R/sqrt(2) of mass-weighted z down (n = 5, odd)
    dz = -np.sum(f["m"][split] / (5 + f["keep"][split]) * f["eps"][split] * f["h"][split])
    dz /= math.sqrt(2.0) * m0
    np.testing.assert_allclose(c1 - c0, [0, 0, dz], rtol=0, atol=1e-14)
    assert dz < -1e-3


def test_passive_keeps_the_parent_and_copies_it_if_parent_is_set():
    s = split_scene("passive")
    state = s.scene.state
    ids = np.asarray(state.fields["id"])
    c = len(ids)
    state = s.with_fields(
        state,
        sel=np.isin(ids, [2, 3, 18]),
        keep=np.isin(ids, [3, 18]),
        rot=0.1 * np.arange(c),
        eps=0.35 + 0.01 * np.arange(c),
        A=np.where(ids == 18, 0.5, 0.0),
    )
    after, expected = s.go(state)
    old, new = expected
    assert len(new) == 5 + 2 * 5  # 2: a ring of 5; 3 and 18: a ring of 4 and the copy
    check_step(state, after, expected)
    f, a = host(after.fields), np.asarray(after.alive)
    for pid in (2, 3, 18):  # kept unchanged, flagged passive
        (slot,) = np.flatnonzero(a & (f["id"] == pid))
        assert f["Pf"][slot] == 1
        assert f["m"][slot] == 1 + pid and f["h"][slot] == np.asarray(state.fields["h"])[slot]
    new_slots = np.flatnonzero(a & (f["id"] >= 24))
    assert np.all(f["Pf"][new_slots] == 0)  # daughters copy the parent before it is flagged
    r0 = np.asarray(state.fields["r"])
    for pid in (3, 18):  # the copy at the parent, mass m/daughters, not flagged active
        at = new_slots[np.all(f["r"][new_slots] == r0[pid], axis=1)]
        assert len(at) == 1
        np.testing.assert_allclose(f["m"][at], (1 + pid) / 5, rtol=1e-15)
        assert f["A"][at] == (0.5 if pid == 18 else 0.0)
    ring = new_slots[~np.any(np.all(f["r"][new_slots, None] == r0[None, [3, 18]], axis=2), 1)]
    assert len(ring) == 13 and np.all(f["A"][ring] == 1)


# Four particles split three times (while T < 0.25) into rings of 3 without the parent:
# 4 -> 12 -> 36 -> 108 living, with the default random rotation, and move with v.
GROWTH = """
simulation:
  case:
    workspace:
      variables:
        - dt: 0.1
        - T: 0
      particle_system:
        domain: {cell_size: 1|1, minimum: 0|0, maximum: 6|6, boundary: cutoff|cutoff}
        grid: {gid: 0, gpos: 2|2, gsize: 2|2, gip_dist: 1|1}
      fields:
        - h: 0.5
        - m: 2 + id
        - v: 0.1*id|0.2
    equations:
      - move: r = r + v*dt
      - clock: T = T + dt
  splitter:
    condition: lt(T, 0.25)
    daughters: 3
    parent: 0
  parameter_space:
    simulated_time: 0.5
    print_interval: 0.1
"""


def by_id(state, name):
    a = np.asarray(state.alive)
    order = np.argsort(np.asarray(state.fields["id"])[a])
    return np.asarray(state.fields[name])[a][order]


def test_a_run_that_outgrows_its_slots_equals_one_with_enough_and_compiles_once():
    small = Scene(case_from_text(GROWTH))
    assert small.plan.capacity == 5  # n + n/4 by default
    grown = small.run()
    roomy_scene = Scene(case_from_text(GROWTH), capacity=128)
    roomy = roomy_scene.run()
    assert grown.state.alive.shape[0] >= 108 > 5
    assert int(np.asarray(roomy.state.alive).sum()) == 108
    np.testing.assert_array_equal(by_id(grown.state, "id"), by_id(roomy.state, "id"))
    # generations of ids 4-15, 16-51, then 52-159 (the parents are removed)
    np.testing.assert_array_equal(by_id(grown.state, "id"), np.arange(52, 160))
    for name in ("r", "m", "h", "v"):
        np.testing.assert_allclose(
            by_id(grown.state, name), by_id(roomy.state, name), rtol=1e-14, atol=1e-14
        )
    np.testing.assert_allclose(by_id(roomy.state, "m").sum(), 2 + 3 + 4 + 5, rtol=1e-14)
    # five frames, three of them splitting: one compiled step
    assert roomy.frames == 5 and roomy_scene.program.trace_count == 1


def test_a_split_that_does_not_fit_does_nothing_and_a_rollout_names_the_capacity():
    scene = Scene(case_from_text(GROWTH))
    # 4 parents want 12 new slots while their own 4 are still taken: 16 of 5
    state = scene.step(scene.params, scene.state)
    np.testing.assert_array_equal(np.asarray(state.alive), np.asarray(scene.state.alive))
    np.testing.assert_array_equal(
        np.asarray(state.fields["m"]), np.asarray(scene.state.fields["m"])
    )
    assert int(state.counters["capacity_needed"]) == 16
    assert int(state.counters["next_id"]) == 4
    roll = nj.Rollout(scene, steps=3, observables=["T"])
    with pytest.raises(nj.CapacityError, match=re.escape("set particle_system.capacity: 16")):
        roll(scene.params)


ERROR_BASE = scene_text(2, "    condition: gt(sel, 0.5)\n    daughters: 4\n")


@pytest.mark.parametrize(
    "old, new, message",
    [
        (
            GRIDS[2] + "      fields:",
            "        grid: {gid: 0, gpos: 0.5, gsize: 1, gip_dist: dx}\n      fields:",
            "splitting places its daughters on a ring (2-D) or a zig-zag ring (3-D); this "
            "scene is 1-D",
        ),
        ("daughters: 4", "daughters: m", "daughters must be known before the run"),
        ("daughters: 4", "daughters: 4\n    radius_field: hh", "radius_field 'hh' is not a field"),
        ("condition: gt(sel, 0.5)", "condition: v", "must be a scalar per particle"),
        ("daughters: 4", "daughters: 4\n    mass_field: v", "mass_field 'v' must be a scalar"),
        ("daughters: 4", "daughters: 1", "daughters must be an integer >= 2"),
    ],
)
def test_bad_splitters_are_reported(old, new, message):
    text = ERROR_BASE.replace(old, new)
    if "1-D" in message:
        text = text.replace(
            "cell_size: 0.5|0.5, minimum: 0|0, maximum: 8|8, boundary: cutoff|cutoff",
            "cell_size: 0.5, minimum: 0, maximum: 8, boundary: cutoff",
        )
        text = text.replace("1 + 0.1*id|0.5 - 0.2*id", "1")
    assert text != ERROR_BASE
    with pytest.raises((CaseError, SFLError), match=re.escape(message)):
        Scene(case_from_text(text)).check()
