"""The merger block: adaptive refinement by merging, wired into a scene (features §5.3-5.4).

The pure math (nauticle_jax/merging.py) is tested in test_merging.py; here the block is run
inside scenes. Particles start from files (random positions, masses, radii, velocities and a
scalar ``rho`` of distinct values); per-particle fields ``sel`` (candidate), ``ok`` (allowed
as a partner) and ``maxd`` (the partner's max_neighbor_distance) drive the block, so one
compiled step serves many random selections.

The selection is checked against a NumPy replay of the original's serial rule (features
§5.4 step 1): candidates in slot order; the two nearest living j != i within the neighbour
list's radius (``scene.program.interactions.radius``) with ``neighbor_condition(j)`` and
``d < max_neighbor_distance(j)``; accepted if none of the three is used yet. Every accepted
triplet either merged (all three originals gone) or was skipped (all three kept, counted in
``merge_skipped``), and nothing else changed: every survivor keeps its slot and every field
bit for bit.

Tolerances (float64):

* per merge and for the whole scene, mass, centre of mass, linear momentum and angular
  momentum about the origin (sum m x cross v) within 1e-13 of their natural scales
  (sum m; sum m |v|; sum m |x| |v|; positions of order 1), i.e. a few hundred ulp for sums
  of a few hundred terms; the measured errors are printed (observed: ~1e-16);
* the pairwise merge: mass and momentum as above; the angular momentum it loses equals the
  pairs' spin about their centres, sum mu (x_1 - x_2) cross (v_1 - v_2), to 1e-13, and that
  loss is more than 1e-3 of the scale (measurably not conserved);
* float32: the total mass within 1e-6 relative (float32 eps 6e-8 times a few terms);
* copied fields (every field but r, v, m, h and id) equal bit for bit.
"""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from nauticle_jax import merger
from nauticle_jax.case import case_from_text
from nauticle_jax.errors import CaseError
from nauticle_jax.neighbours import placement_room
from nauticle_jax.scene import Scene
from sfl import SFLError

ROUND_OFF = 1e-13
SELF = 1e-6  # pairs closer than this are the particle itself (operators.pairs)

# --- scenes ----------------------------------------------------------------------------------
# The box (in cell units, physical = value * cell_size), cell size, particles of gid 0 and 1.
BOXES = {2: (10, 0.3, 220, 80), 3: (5, 0.4, 200, 100)}
MERGER = """  merger:
    condition: gt(sel, 0.5)
    neighbor_condition: gt(ok, 0.5)
    max_neighbor_distance: maxd
"""


def write(folder, name, rows):
    np.savetxt(folder / name, np.asarray(rows), fmt="%.17g")


def random_scene_text(dim, boundary="cutoff", merger=MERGER):
    cells, cell, _, _ = BOXES[dim]
    vec = "|".join
    zero = vec(["0"] * dim)
    return f"""
simulation:
  case:
    workspace:
      variables:
        - dt: 0.1
        - T: 0
      particle_system:
        domain: {{cell_size: {vec([str(cell)] * dim)}, minimum: {zero}, \
maximum: {vec([str(cells)] * dim)}, boundary: {vec([boundary] * dim)}}}
        grid: {{gid: 0, file: points0.txt}}
        grid: {{gid: 1, file: points1.txt}}
      fields:
        - h: 0
          file: h.txt
        - m: 0
          file: m.txt
        - v: {zero}
          file: v.txt
        - rho: 0
          file: rho.txt
        - sel: 0
        - ok: 1
        - maxd: 1e12
    equations:
      - clock: T = T + dt
{merger}  parameter_space:
    simulated_time: 0.1
    print_interval: 0.1
"""


def random_particles(folder, dim, seed=0):
    """Random points of two grids (gid 0 and 1) in the box, and random h, m, v and distinct
    rho, written as the scene's files. The points keep a cell size from the walls: a new
    particle lies within the list radius of its triplet's centre of mass, so none is cut off
    (which would remove its mass, by design, like any particle leaving a cutoff box)."""
    cells, cell, n0, n1 = BOXES[dim]
    rng = np.random.default_rng(seed)
    side = cells * cell
    n = n0 + n1
    x = rng.uniform(cell, side - cell, (n, dim))
    write(folder, "points0.txt", x[:n0])
    write(folder, "points1.txt", x[n0:])
    write(folder, "h.txt", rng.uniform(0.15, 0.4, n))
    write(folder, "m.txt", rng.uniform(0.5, 2.0, n))
    write(folder, "v.txt", rng.normal(size=(n, dim)))
    write(folder, "rho.txt", 1000 + rng.permutation(n))


class Merging:
    """A compiled scene with its jitted step."""

    def __init__(self, text, folder, precision="double", pairwise=False, computed=()):
        self.computed = set(computed)  # fields the equations write after the merge
        self.scene = Scene(case_from_text(text, file=folder / "scene.yaml"), precision)
        self.step = jax.jit(self.scene.step)
        self.pairwise = pairwise
        self.dim = self.scene.plan.dim
        self.radius = float(self.scene.program.interactions.radius)
        domain = self.scene.plan.domain
        self.box = np.asarray(domain.length) if domain.periodic_axes[0] else None

    def with_fields(self, state, **values):
        fields = dict(state.fields)
        for name, value in values.items():
            fields[name] = jnp.asarray(value, fields[name].dtype).reshape(fields[name].shape)
        return state.replace(fields=fields)

    def go(self, state):
        after = self.step(self.scene.params, state)
        assert not bool(after.neighbours.did_overflow)
        return after


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    out = {}
    for dim in (2, 3):
        folder = tmp_path_factory.mktemp(f"merge{dim}d")
        random_particles(folder, dim, seed=dim)
        out[dim] = Merging(random_scene_text(dim), folder)
    folder = tmp_path_factory.mktemp("pairwise")
    random_particles(folder, 2, seed=5)
    out["pairwise"] = Merging(
        random_scene_text(2, merger=MERGER + "    pairwise: true\n"), folder, pairwise=True
    )
    return out


# --- the oracle ------------------------------------------------------------------------------
def host(fields):
    return {k: np.array(v) for k, v in fields.items()}


def separation(x, y, box):
    """y - x, the minimum image in a periodic box."""
    d = y - x
    return d if box is None else d - box * np.round(d / box)


def serial_selection(f, alive, radius, partners=2, box=None, partner_value="partner"):
    """Features §5.4 step 1, the original's serial pass: the accepted (candidate, nearest,
    second nearest) slots in candidate order. ``partner_value="candidate"`` reads ``ok`` and
    ``maxd`` at the candidate instead (a wrong rule, to show the tests tell them apart)."""
    living = np.flatnonzero(alive)
    used, out = set(), []
    for i in living:
        if not f["sel"][i] > 0.5:
            continue
        d = np.linalg.norm(separation(f["r"][i], f["r"][living], box), axis=1)
        at = living if partner_value == "partner" else np.full(len(living), i)
        ok = (living != i) & (d > SELF) & (d < radius)
        ok &= (f["ok"][at] > 0.5) & (d < f["maxd"][at])
        nearest = living[ok][np.argsort(d[ok], kind="stable")][:partners]
        if len(nearest) < partners:
            continue
        members = (int(i), *map(int, nearest))
        if used.isdisjoint(members):
            used.update(members)
            out.append(members)
    return out


def spin(x, v):
    """x cross v: the z component in 2-D, the vector in 3-D (rows)."""
    if x.shape[-1] == 2:
        return (x[..., 0] * v[..., 1] - x[..., 1] * v[..., 0])[..., None]
    return np.cross(x, v)


def invariants(m, x, v):
    """Total mass, centre of mass, momentum, angular momentum about the origin, and the
    scales of momentum and angular momentum (sum m |v|, sum m |x| |v|)."""
    speed = np.linalg.norm(v, axis=1)
    return (
        m.sum(),
        (m[:, None] * x).sum(0) / m.sum(),
        (m[:, None] * v).sum(0),
        (m[:, None] * spin(x, v)).sum(0),
        np.sum(m * speed),
        np.sum(m * np.linalg.norm(x, axis=1) * speed),
    )


def errors(before, after):
    """Relative errors of mass, momentum, angular momentum and the absolute error of the
    centre of mass between two ``invariants``."""
    m0, c0, p0, l0, sp, sl = before
    m1, c1, p1, l1, _, _ = after
    return np.array(
        [
            abs(m1 - m0) / m0,
            np.max(np.abs(p1 - p0)) / sp,
            np.max(np.abs(l1 - l0)) / sl,
            np.max(np.abs(c1 - c0)),
        ]
    )


def living_invariants(state):
    f, a = host(state.fields), np.asarray(state.alive)
    return invariants(f["m"][a], f["r"][a], f["v"][a])


def check_merge(s, before, after, selection):
    """``after`` is ``before`` with the ``selection``'s triplets (pairs) merged or skipped.

    Returns the merged triplets (pairs) and the largest relative conservation error of one
    merge (mass, momentum, angular momentum; and centre of mass, absolute)."""
    f0, f1 = host(before.fields), host(after.fields)
    a0, a1 = np.asarray(before.alive), np.asarray(after.alive)
    ids0, ids1 = f0["id"].astype(int), f1["id"].astype(int)
    next_id = int(before.counters["next_id"])
    merged = int(after.counters["merged"]) - int(before.counters["merged"])
    skipped = int(after.counters["merge_skipped"]) - int(before.counters["merge_skipped"])
    assert merged + skipped == len(selection)
    assert np.all(ids1[~a1] == -1)
    living = ids1[a1]
    assert len(np.unique(living)) == len(living), "two living particles share an id"
    gone = set(ids0[a0]) - set(living)
    done = []
    for members in selection:
        out = [int(ids0[k]) in gone for k in members]
        assert all(out) or not any(out), f"only part of {ids0[list(members)]} merged"
        if all(out):
            done.append(members)
    assert len(done) == merged
    members_per_merge = 2 if s.pairwise else 3
    assert len({k for t in done for k in t}) == members_per_merge * len(done)  # none twice
    assert gone == {int(ids0[k]) for t in done for k in t}  # nothing else disappeared
    new = 1 if s.pairwise else 2
    assert a1.sum() == a0.sum() - merged  # 3 -> 2, 2 -> 1: one particle fewer per merge
    fresh = np.sort(living[living >= next_id])
    np.testing.assert_array_equal(fresh, next_id + np.arange(new * merged))  # fresh, unique
    assert int(after.counters["next_id"]) == next_id + new * merged
    # the survivors keep their slots and every field
    for slot in np.flatnonzero(a0):
        if int(ids0[slot]) in gone:
            continue
        assert a1[slot] and ids1[slot] == ids0[slot], f"particle {ids0[slot]} moved slot"
        for name, value in f1.items():
            if name not in s.computed:
                np.testing.assert_array_equal(value[slot], f0[name][slot], err_msg=name)
    # each merge: its new particles (ids in candidate order), slots, copies, conservation
    worst = np.zeros(4)
    for rank, members in enumerate(done):
        slots = [
            int(np.flatnonzero(a1 & (ids1 == next_id + new * rank + k))[0]) for k in range(new)
        ]
        assert slots == list(members[:new])  # the candidate's slot (and the first partner's)
        template = members[0] if s.pairwise else members[1]
        for name, value in f1.items():
            if name not in {"r", "v", "m", "h", "id", "periodic_jump"} | s.computed:
                for slot in slots:
                    np.testing.assert_array_equal(value[slot], f0[name][template], err_msg=name)
        np.testing.assert_array_equal(f1["m"][slots], f1["m"][slots[0]])
        np.testing.assert_array_equal(f1["h"][slots], f1["h"][slots[0]])
        assert np.all(f1["h"][slots] > 0)
        origin = f0["r"][members[0]]  # unwrapped about the candidate (minimum images)
        x0 = origin + separation(origin, f0["r"][list(members)], s.box)
        x1 = origin + separation(origin, f1["r"][slots], s.box)
        if s.box is not None:  # wrapped into the box
            assert np.all((f1["r"][slots] >= 0) & (f1["r"][slots] < s.box))
        m0, v0, v1 = f0["m"][list(members)], f0["v"][list(members)], f1["v"][slots]
        e = errors(invariants(m0, x0, v0), invariants(f1["m"][slots], x1, v1))
        if s.pairwise:  # the pair's spin about its centre is lost, by design
            e[2] = 0
            np.testing.assert_allclose(x1[0], (m0[:, None] * x0).sum(0) / m0.sum(), atol=1e-14)
        worst = np.maximum(worst, e)
    return done, worst


# --- tests -----------------------------------------------------------------------------------
def random_selection(s, state, seed, fraction=0.3):
    """Random candidates and new random masses, radii, velocities; positions unchanged."""
    rng = np.random.default_rng(seed)
    c, dim = state.alive.shape[0], s.dim
    return s.with_fields(
        state,
        sel=rng.random(c) < fraction,
        m=rng.uniform(0.5, 2.0, c),
        h=rng.uniform(0.15, 0.4, c),
        v=rng.normal(size=(c, dim)) + rng.normal(size=dim),
        rho=1000 + rng.permutation(c),
    )


@pytest.mark.parametrize("dim", [2, 3])
def test_many_merges_follow_the_serial_rule_and_conserve_everything(scenes, dim):
    s = scenes[dim]
    state = s.scene.state
    worst, total = np.zeros(4), 0
    for seed in range(3):  # three steps: later ones merge new particles and use dead slots
        state = random_selection(s, state, 10 * dim + seed)
        f, a = host(state.fields), np.asarray(state.alive)
        selection = serial_selection(f, a, s.radius)
        assert len(selection) > 10
        before = living_invariants(state)
        after = s.go(state)
        done, per_merge = check_merge(s, state, after, selection)
        total += len(done)
        worst = np.maximum(worst, np.maximum(per_merge, errors(before, living_invariants(after))))
        state = after
    print(f"{dim}-D, {total} merges: mass, momentum, angular momentum, COM errors {worst}")
    assert total > 60 and int(state.counters["merge_skipped"]) <= total // 20
    assert np.all(worst < ROUND_OFF)


def test_partners_are_judged_by_their_own_values_within_the_list_radius(scenes):
    """Random ok and maxd: reading them at the candidate, or a wider radius, would give
    other triplets here, so the comparison with the oracle can fail."""
    s = scenes[2]
    state = random_selection(s, s.scene.state, 99, fraction=0.5)
    rng = np.random.default_rng(1)
    c = state.alive.shape[0]
    state = s.with_fields(state, maxd=rng.uniform(0.05, 0.3, c), ok=rng.random(c) < 0.7)
    f, a = host(state.fields), np.asarray(state.alive)
    selection = serial_selection(f, a, s.radius)
    assert selection != serial_selection(f, a, s.radius, partner_value="candidate")
    after = s.go(state)
    done, worst = check_merge(s, state, after, selection)
    assert len(done) > 10 and np.all(worst < ROUND_OFF)


def test_partners_only_where_neighbor_condition_holds(scenes):
    s = scenes[2]
    state = random_selection(s, s.scene.state, 7, fraction=0.6)
    gid = np.asarray(state.fields["gid"])
    state = s.with_fields(state, ok=gid == 1)  # partners of gid 1 only
    f, a = host(state.fields), np.asarray(state.alive)
    selection = serial_selection(f, a, s.radius)
    assert selection != serial_selection(f, a, 2 * s.radius)  # the list radius matters here
    after = s.go(state)
    done, _ = check_merge(s, state, after, selection)
    assert len(done) > 5
    assert all(gid[j] == 1 for t in done for j in t[1:])
    assert any(gid[t[0]] == 0 for t in done)  # candidates of either grid


def test_neighbor_condition_and_max_distance_as_written_in_the_scene(tmp_path):
    merger = MERGER.replace("gt(ok, 0.5)", "eq(gid, 1)").replace("maxd", "0.5*h")
    random_particles(tmp_path, 2, seed=4)
    s = Merging(random_scene_text(2, merger=merger), tmp_path)
    state = random_selection(s, s.scene.state, 3, fraction=0.6)
    f, a = host(state.fields), np.asarray(state.alive)
    f["ok"], f["maxd"] = (f["gid"] == 1).astype(float), 0.5 * f["h"]  # the oracle's inputs
    selection = serial_selection(f, a, s.radius)
    after = s.go(state)
    done, worst = check_merge(s, state, after, selection)
    assert len(done) > 3 and np.all(worst < ROUND_OFF)


def test_a_small_max_neighbor_distance_forbids_every_merge(scenes):
    s = scenes[3]
    state = random_selection(s, s.scene.state, 1, fraction=1.0)
    f, a = host(state.fields), np.asarray(state.alive)
    assert len(serial_selection(f, a, s.radius)) > 20  # they would merge
    x = f["r"][a]
    closest = np.min(np.linalg.norm(x[:, None] - x[None], axis=-1) + np.eye(len(x)) * 9)
    state = s.with_fields(state, maxd=np.full(a.shape, 0.9 * closest))
    f = host(state.fields)
    after = s.go(state)
    assert int(after.counters["merged"]) == int(state.counters["merged"])
    assert int(after.counters["merge_skipped"]) == int(state.counters["merge_skipped"])
    np.testing.assert_array_equal(np.asarray(after.alive), a)
    for name, value in host(after.fields).items():
        np.testing.assert_array_equal(value, f[name], err_msg=name)


def test_pairwise_merges_into_one_and_loses_the_pairs_spin(scenes):
    s = scenes["pairwise"]
    state = random_selection(s, s.scene.state, 2, fraction=0.4)
    f, a = host(state.fields), np.asarray(state.alive)
    pairs = serial_selection(f, a, s.radius, partners=1)
    assert len(pairs) > 20
    before = living_invariants(state)
    after = s.go(state)
    done, worst = check_merge(s, state, after, pairs)
    assert len(done) == len(pairs)  # a pair merge cannot fail
    total = errors(before, living_invariants(after))
    print(f"pairwise, {len(done)} merges: per merge {worst}, whole scene {total}")
    assert worst[0] < ROUND_OFF and worst[1] < ROUND_OFF and worst[3] < 1e-14
    assert total[0] < ROUND_OFF and total[1] < ROUND_OFF and total[3] < ROUND_OFF
    i, j = np.array(done).T
    mu = f["m"][i] * f["m"][j] / (f["m"][i] + f["m"][j])
    lost = np.sum(mu[:, None] * spin(f["r"][i] - f["r"][j], f["v"][i] - f["v"][j]), axis=0)
    l0, l1, scale = before[3], living_invariants(after)[3], before[5]
    np.testing.assert_allclose(l1 - l0, -lost, rtol=0, atol=ROUND_OFF * scale)
    assert np.max(np.abs(lost)) > 1e-5 * scale  # 1e8 times the tolerance


@pytest.mark.parametrize("kind", [2, 3, "pairwise"])
def test_the_candidates_rows_are_searched_a_chunk_at_a_time(scenes, kind, monkeypatch):
    """The partner search runs on the candidates' rows, ``placement_room(N)`` at a time:
    with several chunks it gives the serial rule's merges and the very state of one
    chunk holding every row."""
    s = scenes[kind]
    state = random_selection(s, s.scene.state, 7, fraction=0.3)
    f, a = host(state.fields), np.asarray(state.alive)
    wanting = int(np.sum((f["sel"] > 0.5) & a))
    assert wanting > 2 * placement_room(a.shape[0])  # three chunks or more
    selection = serial_selection(f, a, s.radius, partners=1 if s.pairwise else 2)
    assert len(selection) >= 3
    after = s.go(state)
    check_merge(s, state, after, selection)
    monkeypatch.setattr(merger, "placement_room", lambda n: n)  # one chunk: every row
    everywhere = jax.jit(s.scene.step)(s.scene.params, state)
    for name, value in after.fields.items():
        np.testing.assert_array_equal(np.asarray(value), np.asarray(everywhere.fields[name]))
    np.testing.assert_array_equal(np.asarray(after.alive), np.asarray(everywhere.alive))


def test_the_new_particles_copy_the_nearest_partner(scenes):
    s = scenes[2]
    state = random_selection(s, s.scene.state, 4)
    c = state.alive.shape[0]
    state = s.with_fields(state, ok=1 + np.arange(c) % 7, maxd=1e12 - np.arange(c))
    f, a = host(state.fields), np.asarray(state.alive)
    selection = serial_selection(f, a, s.radius)
    after = s.go(state)
    done, _ = check_merge(s, state, after, selection)  # every copied field equals j1's
    f1, a1 = host(after.fields), np.asarray(after.alive)
    for i, j1, j2 in done:
        d = [np.linalg.norm(f["r"][j] - f["r"][i]) for j in (j1, j2)]
        assert d[0] < d[1]
        assert len({f["rho"][i], f["rho"][j1], f["rho"][j2]}) == 3
        got = f1["rho"][a1 & (f1["rho"] == f["rho"][j1])]
        assert len(got) == 2  # the two copies (j1 itself is gone)


PERIODIC = """
simulation:
  case:
    workspace:
      variables:
        - dt: 0.1
      particle_system:
        domain: {cell_size: 0.5|0.5, minimum: 0|0, maximum: 6|6, boundary: periodic|periodic}
        grid: {gid: 0, file: points.txt}
      fields:
        - h: 0.3
        - m: 1 + id
        - v: 0.5*id|1 - id
        - u: 0|0
        - sel: 0
        - ok: 1
        - maxd: 1e12
        - rho: 10 + id
    equations:
      - unwrap: u = r + 3*periodic_jump
  merger:
    condition: gt(sel, 0.5)
    neighbor_condition: gt(ok, 0.5)
    max_neighbor_distance: maxd
  parameter_space:
    simulated_time: 0.1
    print_interval: 0.1
"""
# a triplet around the corner (0, 0) of the box [0, 3)^2 (its members in three corners), and
# three loners
CORNER = [[0.04, 0.05], [2.93, 0.1], [0.1, 2.92], [1.5, 1.5], [0.6, 2.0], [2.2, 0.9]]


def test_a_triplet_across_a_periodic_corner_merges_with_minimum_images(tmp_path):
    write(tmp_path, "points.txt", CORNER)
    s = Merging(PERIODIC, tmp_path, computed=["u"])
    state = s.with_fields(s.scene.state, sel=np.arange(6) == 0)
    f, a = host(state.fields), np.asarray(state.alive)
    selection = serial_selection(f, a, s.radius, box=s.box)
    assert selection == [(0, 1, 2)] or selection == [(0, 2, 1)]
    before = living_invariants(state)
    after = s.go(state)
    done, worst = check_merge(s, state, after, selection)  # minimum-image conservation
    assert len(done) == 1 and np.all(worst < ROUND_OFF)
    f1, a1 = host(after.fields), np.asarray(after.alive)
    new = a1 & (f1["id"] >= 6)
    r_new = f1["r"][new]
    assert np.all((r_new >= 0) & (r_new < 3))
    assert np.all(np.linalg.norm(separation(0.0, r_new, s.box), axis=1) < 0.2)  # at the corner
    total = errors(before, living_invariants(after))
    assert total[0] < ROUND_OFF and total[1] < ROUND_OFF  # mass and momentum (no COM: wrapped)


def test_the_new_particles_unwrap_next_to_the_candidate(tmp_path):
    """periodic_jump: the members' unwrapped positions r + 3 periodic_jump are next to each
    other (the partners came round the box); so must the new particles' be."""
    write(tmp_path, "points.txt", CORNER)
    s = Merging(PERIODIC, tmp_path, computed=["u"])
    jump = np.zeros((6, 2))
    jump[1], jump[2] = [-1, 0], [0, -1]  # unwrapped: (-0.07, 0.1) and (0.1, -0.08)
    state = s.with_fields(s.scene.state, sel=np.arange(6) == 0, periodic_jump=jump)
    after = s.go(state)
    assert int(after.counters["merged"]) == 1
    f1, a1 = host(after.fields), np.asarray(after.alive)
    new = a1 & (f1["id"] >= 6)
    unwrapped = f1["r"][new] + 3 * f1["periodic_jump"][new]
    assert np.all(np.linalg.norm(unwrapped, axis=1) < 0.2), unwrapped


# --- a splitter and a merger together --------------------------------------------------------
BOTH = """
simulation:
  case:
    workspace:
      constants:
        - dx: 0.1
      variables:
        - dt: 0.05
        - T: 0
      particle_system:
        capacity: 400
        domain: {cell_size: 0.3|0.3, minimum: 0|0, maximum: 8|8, boundary: cutoff|cutoff}
        grid: {gid: 0, gpos: 0.6|0.6, gsize: 1.2|1.2, gip_dist: dx|dx}
      fields:
        - h: 2*dx
        - m: 1 + id/10
        - v: 0.2*sin(id)|0.2*cos(3*id)
    equations:
      - move: r = r + v*dt
      - clock: T = T + dt
  splitter:
    condition: eq(floor(id/5)*5, id)*gt(T, 0.2)*lt(T, 0.35)
    daughters: 3
    parent: 0
  merger:
    condition: eq(floor(id/3)*3, id)*gt(T, 0.1)
  parameter_space:
    simulated_time: 0.5
    print_interval: 0.1
"""


def test_splitting_and_merging_for_several_frames_keep_the_mass_and_compile_once():
    scene = Scene(case_from_text(BOTH))
    a0 = np.asarray(scene.state.alive)
    mass0 = np.sum(np.asarray(scene.state.fields["m"])[a0])
    n0 = int(a0.sum())
    result = scene.run()
    state = result.state
    a = np.asarray(state.alive)
    mass = np.sum(np.asarray(state.fields["m"])[a])
    merged, next_id = int(state.counters["merged"]), int(state.counters["next_id"])
    print(f"split and merge: {n0} -> {a.sum()} particles, {merged} merges, mass error "
          f"{abs(mass - mass0) / mass0:.2e}")  # fmt: skip
    assert result.frames == 5 and scene.program.trace_count == 1
    splits, rest = divmod(next_id - n0 - 2 * merged, 3)  # 3 daughters, 2 merged particles
    assert merged > 50 and splits > 10 and rest == 0
    assert abs(mass - mass0) / mass0 < ROUND_OFF
    ids = np.asarray(state.fields["id"])[a]
    assert len(np.unique(ids)) == len(ids)


SMOKE = """
simulation:
  case:
    workspace:
      constants:
        - dx: 0.1
      variables:
        - dt: 0.1
        - T: 0
      particle_system:
        domain: {cell_size: 0.3|0.3, minimum: 0|0, maximum: 4|4, boundary: cutoff|cutoff}
        grid: {gid: 0, gpos: 0.2|0.2, gsize: 1|1, gip_dist: dx|dx}
      fields:
        - h: 2*dx
        - m: 1 + id/10
        - v: sin(id)|cos(3*id)
    equations:
      - clock: T = T + dt
  merger:
    condition: lt(T, 0.05)*eq(floor(id/7)*7, id)
  parameter_space:
    simulated_time: 0.2
    print_interval: 0.1
"""


def test_a_float32_run_conserves_mass_to_float32_round_off():
    scene = Scene(case_from_text(SMOKE), "single")
    assert scene.state.fields["m"].dtype == np.float32
    m0 = np.asarray(scene.state.fields["m"], np.float64).sum()
    state = scene.run().state
    a = np.asarray(state.alive)
    m1 = np.asarray(state.fields["m"], np.float64)[a].sum()
    print(f"float32: mass error {abs(m1 - m0) / m0:.2e}")
    assert int(state.counters["merged"]) == 15 and a.sum() == 85
    assert int(state.counters["merge_skipped"]) == 0
    assert abs(m1 - m0) / m0 < 1e-6


@pytest.mark.parametrize(
    "old, new, message",
    [
        (
            "domain: {cell_size: 0.3|0.3, minimum: 0|0, maximum: 4|4, boundary: cutoff|cutoff}\n"
            "        grid: {gid: 0, gpos: 0.2|0.2, gsize: 1|1, gip_dist: dx|dx}",
            "domain: {cell_size: 0.3, minimum: 0, maximum: 4, boundary: cutoff}\n"
            "        grid: {gid: 0, gpos: 0.2, gsize: 1, gip_dist: dx}",
            "merging fits 2-D or 3-D Gaussian kernels to its particles; this scene is 1-D",
        ),
        (
            "eq(floor(id/7)*7, id)\n",
            "eq(floor(id/7)*7, id)\n    mass_field: v\n",
            "the merger's mass_field 'v' must be a scalar field",
        ),
        (
            "eq(floor(id/7)*7, id)\n",
            "eq(floor(id/7)*7, id)\n    velocity_field: m\n",
            "the merger's velocity_field 'm' must be a vector field like r",
        ),
    ],
)
def test_bad_mergers_are_reported(old, new, message):
    text = SMOKE.replace(old, new)
    if "1-D" in message:
        text = text.replace("sin(id)|cos(3*id)", "sin(id)")
    assert text != SMOKE
    with pytest.raises((CaseError, SFLError), match=re.escape(message)):
        Scene(case_from_text(text)).check()


@pytest.mark.parametrize("count", [1, 2])
@pytest.mark.parametrize("columns", [1, 2, 7])
def test_the_nearest_partners_are_the_columns_top_k_picks(count, columns):
    # _nearest replaces lax.top_k (a sort on XLA's CPU): the same columns, ties to the lower
    # column, also among infinite scores (no partner), and the same "found" flags
    from nauticle_jax.merger import _nearest

    rng = np.random.default_rng(columns * 10 + count)
    score = rng.integers(0, 4, size=(400, columns)).astype(np.float64)  # many ties
    score[rng.random(score.shape) < 0.4] = np.inf  # and rows with one or no finite score
    score[:5] = np.inf
    col, found = _nearest(jnp.asarray(score), count)
    padded = np.concatenate([score, np.full((400, max(0, count - columns)), np.inf)], axis=1)
    neg, ref = jax.lax.top_k(-jnp.asarray(padded), count)
    np.testing.assert_array_equal(np.asarray(col), np.minimum(np.asarray(ref), columns - 1))
    np.testing.assert_array_equal(np.asarray(found), np.isfinite(np.asarray(neg)))
    assert col.dtype == jnp.int32 and col.shape == (400, count)


ARRIVALS = """
simulation:
  case:
    workspace:
      variables:
        - dt: 0.1
        - T: 0
      particle_system:
        capacity: 12
        domain: {cell_size: 0.3|0.3, minimum: 0|0, maximum: 10|10, boundary: cutoff|cutoff}
        grid: {gid: 0, file: points.txt}
      fields:
        - h: 0.2
        - m: 0
          file: m.txt
        - v: 0|0
        - sel: 0
          file: sel.txt
        - split: 0
          file: split.txt
    equations:
      - clock: T = T + dt
  splitter:
    condition: gt(split, 0.5)
    daughters: 3
    parent: 0
    separation_parameter: 0.5
    rotation: 0
  merger:
    condition: gt(sel, 0.5)
  parameter_space:
    simulated_time: 0.1
    print_interval: 0.1
"""


def test_a_merger_after_a_splitter_does_not_see_the_steps_daughters(tmp_path, monkeypatch):
    """The merger searches the list as it was before the step's splits (as the original,
    whose merger searches the cell lists of the step's start), and the list is not rebuilt
    for it: the candidate A (mass 1) merges with the old particles B (2, at 0.25) and C (4, at
    0.27), not with the daughter of P (9, split 1 -> 3 of mass 3) that lands 0.1 from A. On a
    list rebuilt with the daughters (the engine before this rule) A would take that daughter
    and B."""
    write(tmp_path, "points.txt", [[1.0, 1.0], [1.25, 1.0], [1.0, 1.27], [0.8, 1.0]])
    write(tmp_path, "m.txt", [1.0, 2.0, 4.0, 9.0])
    write(tmp_path, "sel.txt", [1, 0, 0, 0])
    write(tmp_path, "split.txt", [0, 0, 0, 1])

    def masses():
        scene = Scene(case_from_text(ARRIVALS, file=tmp_path / "scene.yaml"))
        state = scene.run().state
        a = np.asarray(state.alive)
        assert int(state.counters["merged"]) == 1
        return sorted(np.asarray(state.fields["m"])[a].tolist())

    assert masses() == [3.0, 3.0, 3.0, 3.5, 3.5]  # three daughters, A + B + C merged

    from nauticle_jax.interactions import PairContext

    def with_daughters(pc):
        pc.geometry()  # brings the list up to date: with the daughters
        return pc.nl

    monkeypatch.setattr(PairContext, "list_before_arrivals", with_daughters)
    assert masses() == [3.0, 3.0, 3.0, 3.0, 4.0]  # A + daughter + B merged, C kept
