"""Mindlin's tangential spring of ``dem_l``/``dem_a`` (the ninth argument ``dt``) and the
per-pair memory it lives in (nauticle_jax/pairmemory.py).

* Memory mechanics: stored values follow their partner when the list's columns move, a new
  pair, a lost pair and a reused slot read zero; :func:`pairmemory.fit` pads and trims the
  width without losing a stored pair; mirror images in a corner have distinct identities.
* Physics (cases/dem_mindlin.yaml, a disc on a flat floor, float64):
  - small-amplitude stick: the contact point oscillates at ``sqrt(k_t (1/m + rc^2/I))``,
    ``k_t = 8 G* sqrt(R* delta0)``, about the rolling speed ``v0/(1 + I/(m rc^2))``;
  - a sliding disc ends up rolling at 2/3 of its speed (with the spring's stick phase);
  - oblique impacts: in gross sliding the rigid-body result ``vx' = vx - mu (1 + e) vn``
    (Maw, Barber & Fawcett's large-angle limit) and the spin from an independent ODE
    solution; with no slip (mu large) the tangential restitution of an independent ODE
    solution of the Hertz-Mindlin equations (scipy, rtol 1e-11); between the two the
    contact point's tangential velocity reverses (Maw, Barber & Fawcett's finding, which a
    Coulomb-only law cannot give);
  - a contact's spring survives neighbour-list rebuilds and a periodic boundary: the same
    oblique collision drifting across the boundary gives the same relative result
    (Galilean invariance); the memory is empty once the contact opened.
* Reverse-mode gradients through an oblique spinning collision with the spring are finite
  and match central differences.
"""

import math
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import nauticle_jax as nj
from nauticle_jax import pairmemory
from nauticle_jax.case import case_from_text
from nauticle_jax.domain import Domain
from nauticle_jax.rollout import Rollout
from nauticle_jax.scene import Scene
from nauticle_jax.state import State
from sfl import SFLArgumentError, SFLShapeError

CASE = "cases/dem_mindlin.yaml"
# the case's disc and floor
R, RF, M, E, NU, G_ACC = 0.01, 1000.0, 0.01, 1e7, 0.3, 9.81
I_DISC = M * R**2 / 2
R_STAR = R * RF / (R + RF)
E_STAR = E / (2 * (1 - NU**2))
K_HERTZ = 4 / 3 * E_STAR * math.sqrt(R_STAR)
G_STAR = E / (2 * (1 + NU)) / (2 * (2 - NU))


# --- the memory: matching by partner -------------------------------------------------------


def fake_source(idx, alive=None):
    """A pair context with a neighbour list ``idx`` (real particles only, no ghosts)."""
    idx = jnp.asarray(idx, jnp.int32)
    nl = SimpleNamespace(
        idx=idx,
        ghost_src=jnp.zeros((0,), jnp.int32),
        ghost_sign=jnp.ones((0, 2)),
        ghost_offset=jnp.zeros((0, 2)),
    )
    spec = SimpleNamespace(domain=Domain((0.0, 0.0), (1.0, 1.0), ("cutoff", "cutoff")))
    return SimpleNamespace(
        nl=nl, alive=alive, owner=SimpleNamespace(spec=spec), geometry=lambda: None
    )


def test_stored_values_follow_their_partner():
    """Three slots (sentinel 3), identities 27 id. Stored: row 0 has partners 1 (value 10)
    and 2 (20), row 1 has partner 0 (30), row 2 partner 1 (40). Now slot 2 holds another
    particle (id 7), row 0's columns are swapped and row 1 meets slot 2 instead of 0: row 0
    reads 0 for slot 2 (a new partner) and 10 for 1, row 1 reads 0 (a new pair), row 2
    reads nothing (its particle changed). Stored again: partners and values where kept."""
    book = pairmemory.Book(
        {
            "m": pairmemory.PairMemory(
                jnp.asarray([0, 1, 2], jnp.int32),
                jnp.asarray([[27, 54], [0, -1], [27, -1]], jnp.int32),
                {"x": jnp.asarray([[10.0, 20.0], [30.0, 0.0], [40.0, 0.0]])},
            )
        }
    )
    src = fake_source([[2, 1], [2, 3], [1, 3]])
    ctx = SimpleNamespace(fields={"id": jnp.asarray([0.0, 1.0, 7.0])})
    got = np.asarray(book.recall(ctx, src, "m")["x"])
    assert got.tolist() == [[0.0, 10.0], [0.0, 0.0], [0.0, 0.0]]
    same = book.recall(ctx, fake_source([[1, 3], [0, 3], [1, 3]]), "m")["x"]
    assert np.asarray(same).tolist() == [[10.0, 0.0], [30.0, 0.0], [0.0, 0.0]]
    keep = jnp.asarray([[0, 1], [1, 1], [1, 1]]) > 0
    book.remember(ctx, src, "m", {"x": jnp.asarray(got + 1)}, keep)
    new = book.result()["m"]
    assert np.asarray(new.partner).tolist() == [[-1, 27], [189, -1], [27, -1]]
    assert np.asarray(new.data["x"]).tolist() == [[0.0, 11.0], [1.0, 0.0], [1.0, 0.0]]
    assert np.asarray(new.owner).tolist() == [0, 1, 7]


def test_fit_pads_and_trims_the_width():
    """A memory of width 3 fitted to lists of width 5 and 1 (and 4 rows): the stored pair of
    each row survives (moved to the first slot), new rows and slots hold nothing."""
    mem = pairmemory.PairMemory(
        jnp.asarray([0, 1, 2], jnp.int32),
        jnp.asarray([[-1, 27, -1], [-1, -1, -1], [-1, -1, 0]], jnp.int32),
        {"x": jnp.asarray([[[0.0, 0], [1, 2], [0, 0]], [[0, 0]] * 3, [[0, 0], [0, 0], [3, 4]]])},
    )

    def state(n, k):
        return State(
            {},
            {},
            {},
            0.0,
            0,
            0,
            neighbours=SimpleNamespace(idx=np.zeros((n, k))),
            pairs={"m": mem},
        )

    wide = pairmemory.fit(state(4, 5)).pairs["m"]
    assert wide.partner.shape == (4, 5) and wide.data["x"].shape == (4, 5, 2)
    assert np.asarray(wide.partner)[:, 0].tolist() == [27, -1, 0, -1]
    assert np.asarray(wide.data["x"])[[0, 2], 0].tolist() == [[1, 2], [3, 4]]
    assert np.asarray(wide.owner).tolist() == [0, 1, 2, -1]
    narrow = pairmemory.fit(state(3, 1)).pairs["m"]
    assert np.asarray(narrow.partner)[:, 0].tolist() == [27, -1, 0]
    assert np.asarray(narrow.data["x"])[:, 0].tolist() == [[1, 2], [0, 0], [3, 4]]


CORNER = """
simulation:
  case:
    workspace:
      constants: [{R: 0.5}, {m: 1}, {E: 1000}, {nu: 0.3}, {mu: 0.4}, {e: 1}]
      variables: [{dt: 0.001}]
      particle_system:
        domain: {cell_size: 1|1, minimum: 0|0, maximum: 4|4, boundary: symmetric|symmetric}
        grid: {gid: 0, file: points.txt}
      fields:
        - v: 0|0
        - w: 0
          symmetric: false
        - f: 0|0
    equations:
      - move: r = r + v*dt
      - force: f = dem_l(v, w, R, m, E, nu, mu, e, dt)
"""


def test_mirror_images_in_a_corner_are_distinct_partners(tmp_path):
    """A disc in the corner of a symmetric box meets three images of itself (x-mirrored,
    y-mirrored, the corner image): three different partner identities 27 id + pattern, and
    none equal to a real particle's 27 id."""
    (tmp_path / "points.txt").write_text("0.3 0.3\n2.5 2.5\n")
    scene = Scene(case_from_text(CORNER, file=tmp_path / "scene.yaml"))
    ctx = scene.program.context(scene.params, scene.state)
    src = ctx.interactions
    own, partner = pairmemory.identities(src, None)
    _, dist, valid = src.geometry()
    near = np.asarray(valid & (dist < 1.0))[0]
    keys = sorted(np.asarray(partner)[0][near].tolist())
    assert np.asarray(own).tolist() == [0, 1]
    assert len(keys) == 3 and len(set(keys)) == 3
    assert all(k % 27 != 0 and k // 27 == 0 for k in keys)
    assert "dem(v, w, R, m, E, nu, mu, e, dt)" in scene.state.pairs


@pytest.mark.parametrize(
    "law, message",
    [
        ("dem_l(v, w, R, m, E, nu, mu, e, dt + 0*id)", "the time step dt must be one"),
        ("collision_handler(R + 0*id, 0, 1, 0.2, 0.01)*(1|1)", "the radius must be a field"),
    ],
)
def test_wrong_arguments_are_sfl_errors(tmp_path, law, message):
    """dt must be one value; collision_handler's radius must be a field (it assigns it)."""
    (tmp_path / "points.txt").write_text("0.3 0.3\n2.5 2.5\n")
    text = CORNER.replace("f = dem_l(v, w, R, m, E, nu, mu, e, dt)", f"f = {law}")
    with pytest.raises((SFLArgumentError, SFLShapeError), match=message):
        Scene(case_from_text(text, file=tmp_path / "scene.yaml")).check()


# --- physics: the disc on the floor ---------------------------------------------------------


@pytest.fixture(scope="module")
def floor():
    """cases/dem_mindlin.yaml as compiled, 2000 steps of dt = 1e-5 s."""
    scene = nj.load(CASE)
    obs = {"vx": "vx", "slip": "slip", "vy": "vy"}
    return scene, Rollout(scene, steps=2000, observables=obs, checkpoint=None)


def test_the_stuck_contact_oscillates_at_the_mindlin_frequency(floor):
    """v0 = 1e-4 m/s, e = 1: vx = v_roll + (v0 - v_roll) cos(omega_t t) with omega_t =
    sqrt(8 G* sqrt(R* delta0) (1/m + rc^2/I)) = 1177.5 rad/s (a disc: 1/m + rc^2/I ~ 3/m;
    sqrt(k_t/m) alone would be 680 rad/s) and v_roll = v0/(1 + I/(m rc^2)): the period from
    the zero crossings of vx - v_roll within 1e-4 (measured 2e-5), the whole curve over 3.7
    periods within 1e-3 of the swing v0 - v_roll (measured 5.5e-4, a phase lag growing
    with t), and the swing does not decay (undamped, stuck: the last period still reaches
    v0 and 2 v_roll - v0 to 2e-5 v0)."""
    scene, roll = floor
    v0 = 1e-4
    out = roll({**scene.params, "v0": v0, "e": 1.0})
    vx, t = np.asarray(out["vx"]), roll.times
    delta0 = (M * G_ACC / K_HERTZ) ** (2 / 3)
    rc = R - delta0 / 2
    k_t = 8 * G_STAR * math.sqrt(R_STAR * delta0)
    omega = math.sqrt(k_t * (1 / M + rc**2 / I_DISC))
    assert omega == pytest.approx(1177.5, abs=0.1)
    v_roll = v0 / (1 + I_DISC / (M * rc**2))
    y = vx - v_roll
    s = np.nonzero(np.sign(y[1:]) != np.sign(y[:-1]))[0]
    crossings = t[s] + (t[s + 1] - t[s]) * y[s] / (y[s] - y[s + 1])
    assert len(crossings) >= 6
    period = 2 * np.mean(np.diff(crossings))
    assert period == pytest.approx(2 * math.pi / omega, rel=1e-4)
    model = v_roll + (v0 - v_roll) * np.cos(omega * t)
    assert np.abs(vx - model).max() < 1e-3 * (v0 - v_roll)
    last = t > t[-1] - 2 * math.pi / omega
    assert vx[last].max() > v0 - 2e-5 * v0 and vx[last].min() < 2 * v_roll - v0 + 2e-5 * v0


def test_a_sliding_disc_rolls_with_the_spring_too(floor):
    """v0 = 0.1 m/s, mu = 0.3, e = 0.5 (as cases/dem_rolling.yaml, with the spring): the disc
    slides until t = v0/(3 mu g) = 11 ms, vx falling at mu g (within 5e-3; measured 2e-6),
    and rolls at v0/(1 + I/(m rc^2)) = 0.066608 m/s by t = 20 ms (within 2e-4 relative;
    measured 1.1e-4)."""
    scene, roll = floor
    v0 = 0.1
    out = roll({**scene.params, "v0": v0, "e": 0.5})
    vx, t = np.asarray(out["vx"]), roll.times
    sliding = t < 0.01
    rate = -np.polyfit(t[sliding], vx[sliding], 1)[0]
    assert rate == pytest.approx(0.3 * G_ACC, rel=5e-3)
    rc = R - (M * G_ACC / K_HERTZ) ** (2 / 3) / 2
    assert vx[-1] == pytest.approx(v0 / (1 + I_DISC / (M * rc**2)), rel=2e-4)


def impact_oracle(vt, vn, mu):
    """An independent solution of a disc's impact on the floor (Hertz normal force, no
    damping; rigid floor): the contact point's tangential velocity and vx after the
    impact. ``mu = inf``: no slip, the Mindlin spring F = -8 G* sqrt(R* delta) s on the
    displacement s of the contact point; otherwise sliding throughout, F = -mu F_n."""

    def rates(_, y):
        d, dd, s, vx, w = y
        if d <= 0:
            return [dd, 0.0, 0.0, 0.0, 0.0]
        rc = R - d / 2
        f_n = K_HERTZ * d**1.5
        f_t = -8 * G_STAR * math.sqrt(R_STAR * d) * s if math.isinf(mu) else -mu * f_n
        return [dd, -f_n / M, vx + w * rc, f_t / M, f_t * rc / I_DISC]

    def ended(t, y):
        return y[0] + (1e-12 if t < 1e-6 else 0.0)

    ended.terminal, ended.direction = True, -1
    sol = solve_ivp(
        rates,
        (0, 0.01),
        [0, vn, 0, vt, 0],
        method="DOP853",
        rtol=1e-11,
        atol=1e-14,
        events=ended,
    )
    _, _, _, vx, w = sol.y[:, -1]
    return vx + w * R, vx


@pytest.fixture(scope="module")
def impacts():
    """The disc thrown onto the floor without gravity from 1e-6 m, vn = 1 m/s, e = 1:
    {(vt, mu): (slip after, vx after, vy after, final state)}."""
    scene = nj.load(CASE, overrides={"g": 0, "h0": 1e-6})
    roll = Rollout(
        scene, steps=300, observables={"vx": "vx", "slip": "slip", "vy": "vy"}, checkpoint=None
    )
    out = {}
    for vt, mu in ((0.1, 1e3), (0.3, 1e3), (1.0, 0.1), (0.5, 0.1)):
        params = {**scene.params, "v0": vt, "vy0": -1.0, "e": 1.0, "mu": mu}
        obs = roll(params)
        out[vt, mu] = (
            float(obs["slip"][-1]),
            float(obs["vx"][-1]),
            float(obs["vy"][-1]),
            roll.final_state(params),
        )
    return out


def test_oblique_impacts_against_the_sliding_and_the_sticking_limits(impacts):
    """vn = 1 m/s, e = 1 (Hertz: vy' = vn to 1e-5):
    * gross sliding (vt = 1, mu = 0.1; vt/vn > 6 mu, the disc's limit for 1 + m R^2/I = 3):
      vx' = vt - mu (1 + e) vn = 0.8 (the rigid-body impulse result, Maw, Barber & Fawcett's
      large-angle limit) within 1e-5 (measured 2.5e-6) and the contact point's velocity as
      the ODE with the lever R - delta/2 (0.41278) within 1e-4 (measured 3e-6);
    * no slip (mu = 1000; vt = 0.1 and 0.3): the tangential restitution slip'/vt of the
      ODE of the Hertz-Mindlin equations, 0.58137 for nu = 0.3 (the same at both angles:
      with no slip the problem is linear in vt), within 1e-3 (measured 3.8e-4, converging
      with dt: 1.1e-3, 3.8e-4, 1.5e-4, 6e-5 at dt = 20, 10, 5, 2.5 us);
    * between (vt = 0.5, mu = 0.1, vt/vn < 6 mu): the contact point leaves backwards, -0.087
      m/s, between the rigid-body value -0.1 and 0 (Coulomb's law alone stops at 0);
    * after each impact the memory is empty (the contact opened: nothing stored)."""
    for _, _, vy, state in impacts.values():
        assert vy == pytest.approx(1.0, abs=1e-5)
        mem = state.pairs["dem(vp, wp, Ri, mi, E, nu, mu, e, dt)"]
        assert np.all(np.asarray(mem.partner) == -1)
        assert np.all(np.asarray(mem.data["xi"]) == 0)
    slip, vx, _, _ = impacts[1.0, 0.1]
    want_slip, want_vx = impact_oracle(1.0, 1.0, 0.1)
    assert want_vx == pytest.approx(0.8, abs=1e-9)
    assert vx == pytest.approx(0.8, abs=1e-5)
    assert slip == pytest.approx(want_slip, abs=1e-4)
    for vt in (0.1, 0.3):
        slip, vx, _, _ = impacts[vt, 1e3]
        want_slip, _ = impact_oracle(vt, 1.0, math.inf)
        assert want_slip / vt == pytest.approx(0.58137, abs=1e-5)
        assert slip / vt == pytest.approx(want_slip / vt, abs=1e-3)
    slip, _, _, _ = impacts[0.5, 0.1]
    assert -0.1 < slip < -0.05


DRIFT = """
simulation:
  case:
    workspace:
      constants:
        - R: 0.5
        - m: 1
        - E: 1000
        - nu: 0.3
        - mu: 10
        - e: 1
        - V: 0
        - I: m*R^2/2
      variables:
        - dt: 0.002
      particle_system:
        domain: {cell_size: 1|1, minimum: 0|0, maximum: 6|6, boundary: periodic|periodic}
        grid: {gid: 0, file: points.txt}
      fields:
        - v: (V + 0.5*(1 - 2*id))|0
        - w: 0
          symmetric: false
        - vp: v
        - wp: w
        - a: 0|0
        - al: 0
    equations:
      - move: r = verlet_r(r, v, a, dt)
      - predict: vp = v + a*dt
      - predict_spin: wp = w + al*dt
      - force: a = dem_l(vp, wp, R, m, E, nu, mu, e, dt)/m
      - torque: al = dem_a(vp, wp, R, m, E, nu, mu, e, dt)/I
      - kick: v = verlet_v(v, a, dt)
      - spin: w = verlet_v(w, al, dt)
"""


def test_the_spring_survives_rebuilds_and_the_periodic_boundary(tmp_path):
    """Two discs collide off-centre (mu = 10: they stick) while the pair drifts at V = 20
    along a periodic x of length 6, so that the contact (about 120 steps) crosses the
    boundary and the list is rebuilt every few steps: the velocities relative to V and the
    spins after 200 steps are those of the same collision at rest to 1e-9 (measured
    ~1e-13), and the spring acted (the spins differ from the frictionless ones by > 10 %)."""
    (tmp_path / "points.txt").write_text("1.5 3.0\n2.48 3.3\n")
    scene = Scene(case_from_text(DRIFT, file=tmp_path / "scene.yaml"))
    roll = Rollout(
        scene,
        steps=200,
        observables={"v": "v", "w": "w"},
        every=200,
        checkpoint=None,
        neighbour_capacity=(4, 0, 4),  # the discs start apart, in two cells
    )
    at_rest = roll(scene.params)
    drifting = roll({**scene.params, "V": 20.0})
    v0, w0 = np.asarray(at_rest["v"][-1]), np.asarray(at_rest["w"][-1])
    v1, w1 = np.asarray(drifting["v"][-1]), np.asarray(drifting["w"][-1])
    assert np.abs(w0).max() > 0.1
    assert np.abs((v1 - [20.0, 0.0]) - v0).max() < 1e-9
    assert np.abs(w1 - w0).max() < 1e-9 * max(1.0, np.abs(w0).max())
    smooth = roll({**scene.params, "mu": 0.0})
    assert np.abs(np.asarray(smooth["w"][-1])).max() < 1e-12
    state = roll.final_state({**scene.params, "V": 20.0})
    mem = next(iter(state.pairs.values()))
    assert np.all(np.asarray(mem.partner) == -1)  # they have separated: nothing stored


OBLIQUE = """
simulation:
  case:
    workspace:
      constants: [{R: 0.5}, {m: 1}, {E: 1000}, {nu: 0.3}, {mu: 0.4}, {e: 0.6}]
      variables: [{dt: 0.002}]
      particle_system:
        domain: {cell_size: 1|1, minimum: 0|0, maximum: 6|6, boundary: cutoff|cutoff}
        grid: {gid: 0, file: points.txt}
      fields:
        - v: (1 - 2*mod(id, 2))*(1|0.3)*lt(id, 2)
        - w: 3*eq(id, 0)
        - vp: v
        - wp: w
        - a: 0|0
        - al: 0
    equations:
      - move: r = verlet_r(r, v, a, dt)
      - predict: vp = v + a*dt
      - predict_spin: wp = w + al*dt
      - force: a = dem_l(vp, wp, R, m, E, nu, mu, e, dt)/m
      - torque: al = dem_a(vp, wp, R, m, E, nu, mu, e, dt)/(m*R^2/2)
      - kick: v = verlet_v(v, a, dt)
      - spin: w = verlet_v(w, al, dt)
"""


def test_gradients_through_a_collision_with_the_spring_are_finite(tmp_path):
    """tests/physics/test_dem.py's oblique spinning collision with the spring (the contact
    sticks and slides): d(final v, w of disc 1)/d(e, mu, E) through the memory is finite and
    matches central differences to 1e-4."""
    (tmp_path / "points.txt").write_text("2 2.9\n2.98 3.1\n5 5\n5 5\n")
    scene = Scene(case_from_text(OBLIQUE, file=tmp_path / "scene.yaml"))
    roll = Rollout(scene, steps=200, observables={"v": "v", "w": "w"}, every=200, checkpoint=None)

    def loss(params):
        out = roll(params)
        return out["v"][-1][1, 0] + 0.3 * out["v"][-1][1, 1] + 0.1 * out["w"][-1][1]

    grad = jax.grad(loss)(scene.params)
    for name, h in (("e", 1e-6), ("mu", 1e-6), ("E", 1e-3)):
        p = scene.params
        up, down = float(loss({**p, name: p[name] + h})), float(loss({**p, name: p[name] - h}))
        fd = (up - down) / (2 * h)
        assert np.isfinite(float(grad[name])), name
        assert abs(fd) > 1e-6, name
        assert float(grad[name]) == pytest.approx(fd, rel=1e-4), name


def test_a_resumed_run_keeps_its_contacts(tmp_path, capsys):
    """The spring's memory is in the checkpoint: a run of 2 ms equals, bit for bit, one of
    1 ms resumed to 2 ms (the disc sits in contact throughout, so a memory started afresh
    would change vx at once), and the checkpoint holds the stored pairs."""
    import h5py

    from nauticle_jax.cli import main

    full, part = tmp_path / "full", tmp_path / "part"
    base = ["run", CASE, "-q", "--no-vtk", "--set", "v0=1e-4", "--set", "e=1"]
    assert main([*base, "--set", "simulated_time=0.002", "-o", str(full)]) == 0
    assert main([*base, "--set", "simulated_time=0.001", "-o", str(part)]) == 0
    with h5py.File(part / "scene.h5", "r") as f:
        memory = f["checkpoint/pairs/memory0"]
        assert memory.attrs["name"].startswith("dem(")
        assert np.sum(memory["partner"][...] >= 0) == 2  # the disc and the floor, each way
    assert main([*base, "--set", "simulated_time=0.002", "-o", str(part), "--resume"]) == 0
    capsys.readouterr()
    with h5py.File(full / "scene.h5", "r") as a, h5py.File(part / "scene.h5", "r") as b:
        for k in a["frames/fields"]:
            np.testing.assert_array_equal(a["frames/fields"][k][...], b["frames/fields"][k][...])
