"""The contact laws ``dem_l``, ``dem_a`` and ``dem_energy`` (operators/dem.py).

* Oracle: a double loop in float64 over jittered discs and spheres with per-particle R, m,
  E, nu, mu, e, velocities and spins, in cutoff, periodic and symmetric boxes (mirror images
  with mirrored velocities and opposite spins), and the original's damping (7 arguments).
* Pair symmetry: the forces sum to zero and the torques plus x x F sum to zero (linear and
  angular momentum are conserved by every contact), to round-off, in 2-D and 3-D.
* -grad fsum(dem_energy) = dem_l where nothing moves; finite reverse-mode gradients through
  an oblique, spinning collision, matching central differences.
* Physics: cases/dem_head_on.yaml against Hertz's contact time (second order in dt) and the
  restitution of Tsuji's dashpot (Antypov & Elliott 2011); a disc sliding on a floor of
  frozen discs starts rolling at 2/3 of its speed; cases/dem_box.yaml comes to rest without
  gaining energy.
"""

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import nauticle_jax as nj
from nauticle_jax import neighbours as nb
from nauticle_jax.case import case_from_text
from nauticle_jax.rollout import Rollout
from nauticle_jax.scene import Scene
from operators.dem import ALPHA_ORIGINAL, damping_alpha, restitution
from sfl import SFLArgumentError, SFLShapeError

HEAD_ON = "cases/dem_head_on.yaml"
BOX = "cases/dem_box.yaml"
# Hertz: t_c = 2 int_0^1 (1 - x^(5/2))^(-1/2) dx delta_max/v0 = C (m*^2/(R* E*^2 v0))^(1/5)
# with delta_max = (5 m* v0^2/(4 k))^(2/5), k = 4/3 E* sqrt(R*): C = 0.8 B(2/5, 1/2) (15/16)^(2/5)
HERTZ_C = 0.8 * math.gamma(0.4) * math.gamma(0.5) / math.gamma(0.9) * (15 / 16) ** 0.4


def test_the_hertz_constant_and_the_original_restitution():
    """The textbook constant 2.868 (Johnson 1985, Contact Mechanics, ch. 11, with
    k = 4/3 E* sqrt(R*)); the original's dashpot eta = sqrt(k m*/2)/8 restitutes 0.8831."""
    assert HERTZ_C == pytest.approx(2.8683, abs=1e-4)
    assert restitution(ALPHA_ORIGINAL) == pytest.approx(0.88313, abs=1e-5)
    for e in (0.1, 0.5, 0.9, 1.0):
        assert restitution(float(damping_alpha(e))) == pytest.approx(e, rel=1e-12)


# --- the oracle ---------------------------------------------------------------------------


def images(x, box, boundary):
    """Every point and its mirror images (symmetric walls at 0 and box on every axis):
    positions ``(M, d)``, the index each copies ``(M,)`` and its per-axis signs ``(M, d)``."""
    n, dim = x.shape
    if boundary != "symmetric":
        return x, np.arange(n), np.ones_like(x)
    pos, src, sign = [], [], []
    for choice in itertools.product((0, 1, 2), repeat=dim):
        p, s = x.copy(), np.ones_like(x)
        for axis, c in enumerate(choice):
            if c:
                p[:, axis] = (0.0 if c == 1 else 2 * box) - x[:, axis]
                s[:, axis] = -1.0
        pos.append(p)
        src.append(np.arange(n))
        sign.append(s)
    return np.concatenate(pos), np.concatenate(src), np.concatenate(sign)


def dem_oracle(x, v, w, p, box, boundary, original=False):
    """Force ``(N, d)``, torque ``(N,)`` (2-D) or ``(N, 3)`` and elastic energy ``(N,)`` of
    the contact law in float64, particle by particle over every other particle and image
    (``p``: per-particle R, m, E, nu, mu, e)."""
    n, dim = x.shape
    pos, src, sign = images(x, box, boundary)
    force = np.zeros((n, dim))
    torque = np.zeros(n) if dim == 2 else np.zeros((n, 3))
    energy = np.zeros(n)
    for i in range(n):
        r = pos - x[i]
        if boundary == "periodic":
            r -= box * np.round(r / box)
        d = np.linalg.norm(r, axis=1)
        reach = p["R"][i] + p["R"][src]
        near = (d > 1e-6) & (d < reach)
        j, s, r, d = src[near], sign[near], r[near], d[near]
        nrm = r / d[:, None]
        delta = reach[near] - d
        ri, rj = p["R"][i], p["R"][j]
        estar = 1.0 / ((1 - p["nu"][i] ** 2) / p["E"][i] + (1 - p["nu"][j] ** 2) / p["E"][j])
        k = 4.0 / 3.0 * estar * np.sqrt(ri * rj / (ri + rj))
        mstar = p["m"][i] * p["m"][j] / (p["m"][i] + p["m"][j])
        if original:
            eta = np.sqrt(k * mstar / 2) / 8
        else:
            le = np.log(0.5 * (p["e"][i] + p["e"][j]))
            eta = np.sqrt(5) * -le / np.sqrt(np.pi**2 + le**2) * np.sqrt(mstar * k)
        vrel = s * v[j] - v[i]  # a mirror image moves mirrored ...
        parity = np.prod(s, axis=1)  # ... and spins the other way
        wj = parity * w[j] if dim == 2 else (parity[:, None] * s) * w[j]
        vn = np.sum(vrel * nrm, axis=1)
        fn = eta * delta**0.25 * vn - k * delta**1.5
        rci, rcj = ri - delta / 2, rj - delta / 2
        if dim == 2:
            spin = rci * w[i] + rcj * wj
            rot = spin[:, None] * np.stack([-nrm[:, 1], nrm[:, 0]], axis=1)
        else:
            rot = np.cross(rci[:, None] * w[i] + rcj[:, None] * wj, nrm)
        slip = vrel - vn[:, None] * nrm - rot
        speed = np.linalg.norm(slip, axis=1)
        mu = 0.5 * (p["mu"][i] + p["mu"][j])
        ft = np.where(speed > 1e-6, mu * np.maximum(-fn, 0.0) / np.maximum(speed, 1e-300), 0.0)
        ft = ft[:, None] * slip
        force[i] = np.sum(fn[:, None] * nrm + ft, axis=0)
        arm = rci[:, None] * nrm
        if dim == 2:
            torque[i] = np.sum(arm[:, 0] * ft[:, 1] - arm[:, 1] * ft[:, 0])
        else:
            torque[i] = np.sum(np.cross(arm, ft), axis=0)
        energy[i] = np.sum(0.5 * 0.4 * k * delta**2.5)
    return force, torque, energy


STATIC = """
simulation:
  case:
    workspace:
      particle_system:
        domain:
          cell_size: {cell}
          minimum: {zeros}
          maximum: {cells}
          boundary: {boundary}
        grid: {{gid: 0, file: points.txt}}
      fields:
        - v: {zeros}
          file: v.txt
        - w: {spin}
          symmetric: false
          file: w.txt
        - R: 1
          file: R.txt
        - m: 1
          file: m.txt
        - E: 1
          file: E.txt
        - nu: 1
          file: nu.txt
        - mu: 1
          file: mu.txt
        - e: 1
          file: e.txt
        - f: {zeros}
        - t: {spin}
        - u: 0
        - f7: {zeros}
        - f0: {zeros}
    equations:
      - force: f = dem_l(v, w, R, m, E, nu, mu, e)
      - torque: t = dem_a(v, w, R, m, E, nu, mu, e)
      - energy: u = dem_energy(R, E, nu)
      - original: f7 = dem_l(v, w, R, m, E, nu, mu)
      - frictionless: f0 = dem_l(v, w, R, m, E, nu, 0, e)
"""


def evaluate(scene):
    """One step of a static scene: its fields (force f, torque t, energy u, the original's
    force f7 and the frictionless f0) as float64 arrays; nothing moves."""
    fields = scene.fields(scene.step(scene.params, scene.state))
    return {k: np.asarray(fields[k], np.float64) for k in ("f", "t", "u", "f7", "f0")}


BOXES = {2: (8.0, 6), 3: (4.0, 3)}  # box side and cells per axis: 64 particles, cells 4/3


def scene_text(dim, boundary="cutoff"):
    """The static scene in the box of ``BOXES`` (data files: see :func:`static_scene`)."""
    box, cells = BOXES[dim]
    return STATIC.format(
        cell="|".join([f"{box / cells!r}"] * dim),
        zeros="|".join(["0"] * dim),
        cells="|".join([str(cells)] * dim),
        boundary="|".join([boundary] * dim),
        spin="0" if dim == 2 else "0|0|0",
    )


def static_scene(folder, x, v, w, p, boundary="cutoff", text=None):
    """A scene of the points ``x`` (in the box of ``BOXES``) with per-particle data from
    files in ``folder``; ``text`` replaces the scene's text."""
    np.savetxt(folder / "points.txt", x, fmt="%.17g")
    np.savetxt(folder / "v.txt", v, fmt="%.17g")
    np.savetxt(folder / "w.txt", w.reshape(len(x), -1), fmt="%.17g")
    for key, val in p.items():
        np.savetxt(folder / f"{key}.txt", val[:, None], fmt="%.17g")
    text = scene_text(x.shape[1], boundary) if text is None else text
    return Scene(case_from_text(text, file=folder / "scene.yaml"))


def random_packing(dim, rng):
    """A jittered lattice of spacing 1 in the box of ``BOXES`` with radii in [0.45, 0.65]
    (many overlaps, up to 0.3 R), random velocities, spins and materials."""
    box = BOXES[dim][0]
    n_side = int(box)
    g = np.arange(n_side) + 0.5
    x = np.stack(np.meshgrid(*[g] * dim, indexing="ij"), -1).reshape(-1, dim)
    x = x + rng.uniform(-0.15, 0.15, x.shape)
    n = len(x)
    v = rng.normal(0, 1, (n, dim))
    w = rng.normal(0, 2, n if dim == 2 else (n, 3))
    p = {
        "R": rng.uniform(0.45, 0.65, n),
        "m": rng.uniform(0.5, 2.0, n),
        "E": rng.uniform(50.0, 200.0, n),
        "nu": rng.uniform(0.1, 0.45, n),
        "mu": rng.uniform(0.1, 0.6, n),
        "e": rng.uniform(0.3, 0.95, n),
    }
    return x, v, w, p


@pytest.mark.parametrize("dim,boundary", [(2, "periodic"), (2, "symmetric"), (3, "symmetric")])
def test_dem_matches_a_brute_force_oracle(tmp_path, dim, boundary):
    """64 discs / 64 spheres with every argument per particle (the symmetric boxes have
    interior pairs and mirror pairs; cutoff boxes: the next test): force, torque and energy to
    1e-12 of the largest value (measured below 2e-15); the original's damping (7 arguments)
    too. Friction and spin matter: the same scene with mu = 0 differs by more than 10 %."""
    rng = np.random.default_rng(3 + dim)
    x, v, w, p = random_packing(dim, rng)
    scene = static_scene(tmp_path, x, v, w, p, boundary)
    out = evaluate(scene)
    got = [out[k] for k in ("f", "t", "u")]
    want = dem_oracle(x, v, w, p, BOXES[dim][0], boundary)
    assert got[0].shape == (len(x), dim) and got[1].shape == w.shape
    for g, wnt in zip(got, want):
        scale = np.abs(wnt).max()
        assert scale > 1.0
        assert np.abs(g - wnt).max() < 1e-12 * scale
    if boundary == "symmetric":  # the walls push: particles near them feel their images
        inner = dem_oracle(x, v, w, p, BOXES[dim][0], "cutoff")[0]
        assert np.abs(inner - want[0]).max() > 0.1 * np.abs(want[0]).max()
    original = out["f7"]
    want_o = dem_oracle(x, v, w, p, BOXES[dim][0], boundary, original=True)[0]
    assert np.abs(original - want_o).max() < 1e-12 * np.abs(want_o).max()
    frictionless = out["f0"]
    assert np.abs(frictionless - got[0]).max() > 0.1 * np.abs(got[0]).max()


@pytest.mark.parametrize("dim", [2, 3])
def test_contacts_conserve_momentum_and_angular_momentum(tmp_path, dim):
    """Cutoff box (no walls): sum_i F_i = 0 and sum_i (x_i x F_i + tau_i) = 0 to 1e-13 of
    sum |F| and sum |x| |F| (measured below 3e-17): the pair forces are opposite and the
    lever arms R_i - delta/2 and R_j - delta/2 add up to the distance d."""
    rng = np.random.default_rng(11 + dim)
    x, v, w, p = random_packing(dim, rng)
    scene = static_scene(tmp_path, x, v, w, p)
    out = evaluate(scene)
    f, t = out["f"], out["t"]
    assert np.abs(t).max() > 1.0  # friction acts, so the torques are not trivially zero
    scale = np.abs(f).sum()
    assert np.abs(f.sum(axis=0)).max() < 1e-13 * scale
    if dim == 2:
        moment = x[:, 0] * f[:, 1] - x[:, 1] * f[:, 0] + t
    else:
        moment = np.cross(x, f) + t
    lever = np.linalg.norm(x, axis=1) @ np.linalg.norm(f, axis=1)
    assert np.abs(moment.sum(axis=0)).max() < 1e-13 * lever
    # the orbital part alone is not conserved: the spins take up what it loses
    orbital = moment - t
    assert np.abs(orbital.sum(axis=0)).max() > 1e-3 * lever


def test_the_energy_gradient_is_the_elastic_force(tmp_path):
    """At rest (v = 0, w = 0: no dashpot, no slip) dem_l is -grad fsum(dem_energy), to 1e-9
    of the largest force (measured 5e-16), at symmetric walls too."""
    rng = np.random.default_rng(2)
    x, v, w, p = random_packing(2, rng)
    scene = static_scene(tmp_path, x, 0 * v, 0 * w, p, "symmetric")
    state = scene.state
    r0 = jnp.asarray(scene.fields(state)["r"])

    def total(r):
        s = state.replace(fields={**state.fields, "r": r})
        return jnp.sum(scene.evaluate_global("dem_energy(R, E, nu)", s))

    grad = np.asarray(jax.jit(jax.grad(total))(r0))
    force = evaluate(scene)["f"]
    assert np.abs(force).max() > 1.0
    assert np.abs(-grad - force).max() < 1e-9 * np.abs(force).max()


OBLIQUE = """
simulation:
  case:
    workspace:
      constants:
        - R: 0.5
        - m: 1
        - E: 1000
        - nu: 0.3
        - mu: 0.4
        - e: 0.6
      variables:
        - dt: 0.002
      particle_system:
        domain: {cell_size: 1|1, minimum: 0|0, maximum: 6|6, boundary: cutoff|cutoff}
        grid: {gid: 0, file: points.txt}
      fields:
        - v: (1 - 2*mod(id, 2))*(1|0.3)*lt(id, 2)
        - w: 3*eq(id, 0)
        - vp: v
        - wp: w
        - a: dem_l(v, w, R, m, E, nu, mu, e)/m
        - al: dem_a(v, w, R, m, E, nu, mu, e)/(m*R^2/2)
    equations:
      - move: r = verlet_r(r, v, a, dt)
      - predict: vp = v + a*dt
      - predict_spin: wp = w + al*dt
      - force: a = dem_l(vp, wp, R, m, E, nu, mu, e)/m
      - torque: al = dem_a(vp, wp, R, m, E, nu, mu, e)/(m*R^2/2)
      - kick: v = verlet_v(v, a, dt)
      - spin: w = verlet_v(w, al, dt)
"""


def test_gradients_through_an_oblique_spinning_collision_are_finite(tmp_path):
    """Two discs collide off-centre (one spinning) while two more sit apart at the same
    point (d = 0: not a contact; empty slots too): d(final v, w of disc 1)/d(e, mu, E)
    through the 200 steps of the contact is finite and matches a central difference to
    1e-5 (the contact is sliding throughout)."""
    (tmp_path / "points.txt").write_text("2 2.9\n2.98 3.1\n5 5\n5 5\n")
    scene = Scene(case_from_text(OBLIQUE, file=tmp_path / "scene.yaml"))
    roll = Rollout(scene, steps=200, observables={"v": "v", "w": "w"}, every=200, checkpoint=None)

    def loss(params):
        out = roll(params)
        return out["v"][-1][1, 0] + 0.3 * out["v"][-1][1, 1] + 0.1 * out["w"][-1][1]

    grad = jax.grad(loss)(scene.params)  # the rollout is compiled: loss needs no jit
    for name, h in (("e", 1e-6), ("mu", 1e-6), ("E", 1e-3)):
        p = scene.params
        up, down = float(loss({**p, name: p[name] + h})), float(loss({**p, name: p[name] - h}))
        fd = (up - down) / (2 * h)
        assert np.isfinite(float(grad[name])), name
        assert abs(fd) > 1e-6, name
        assert float(grad[name]) == pytest.approx(fd, rel=1e-5), name


# --- head-on collisions: Hertz's contact time and the restitution -------------------------


def hertz_time(v0, R=0.01, m=0.01, E=1e7, nu=0.3):
    """Hertz's contact time of two equal spheres approaching at v0."""
    r_star, m_star, e_star = R / 2, m / 2, E / (2 * (1 - nu**2))
    return HERTZ_C * (m_star**2 / (r_star * e_star**2 * v0)) ** 0.2


# the collisions run at each step: (e, v0); dt = t_c(1 m/s)/n for n in STEPS
COLLISIONS = {"elastic": (1.0, 1.0), "slow": (0.5, 0.3), "fast": (0.5, 3.0)}
ORIGINAL_E = restitution(ALPHA_ORIGINAL)  # the 8-argument form of the original's damping
COLLISIONS["original"] = (ORIGINAL_E, 1.0)
STEPS = (25, 50, 100)


def contact(times, gap, vn, v0):
    """The contact time (where the recorded gap changes sign, linearly interpolated) and
    the restitution -vn_after/v0 of one recorded collision."""
    inside = np.nonzero(gap < 0)[0]
    a, b = inside[0], inside[-1]
    assert np.all(gap[a : b + 1] < 0) and b + 1 < len(gap)  # one contact, and it ended
    start = times[a - 1] + (times[a] - times[a - 1]) * gap[a - 1] / (gap[a - 1] - gap[a])
    end = times[b] + (times[b + 1] - times[b]) * gap[b] / (gap[b] - gap[b + 1])
    return end - start, -vn[-1] / v0


@pytest.fixture(scope="module")
def collisions():
    """cases/dem_head_on.yaml at dt = t_c(1 m/s)/n: {(name, n): (contact time, e)}; one
    compiled rollout per dt runs every collision of COLLISIONS (e and v0 are parameters)."""
    result = {}
    for n in STEPS:
        dt = hertz_time(1.0) / n
        scene = nj.load(HEAD_ON, overrides={"dt": dt})
        t_end = max(0.0005 / v0 + 1.6 * hertz_time(v0) for _, v0 in COLLISIONS.values())
        roll = Rollout(
            scene,
            steps=math.ceil(t_end / dt),
            observables={"gap": "gap", "vn": "vn"},
            checkpoint=None,
        )
        for name, (e, v0) in COLLISIONS.items():
            out = roll({**scene.params, "e": e, "v0": v0})
            result[name, n] = contact(roll.times, np.asarray(out["gap"]), np.asarray(out["vn"]), v0)
    return result


def test_the_contact_time_is_hertz_s_and_converges_as_dt_squared(collisions):
    """e = 1, v0 = 1 m/s: t_c = 2.8683 (m*^2/(R* E*^2 v0))^(1/5) = 2.0019 ms. Relative errors
    -7.9e-4, -2.0e-4 and -5.2e-5 at t_c/dt = 25, 50, 100 (ratios 4.0 and 3.8: second
    order); the discs leave at v0 to 2.4e-4, 3.4e-6, 2.4e-6."""
    tc = hertz_time(1.0)
    err = {n: (collisions["elastic", n][0] - tc) / tc for n in STEPS}
    assert abs(err[25]) < 1.5e-3 and abs(err[100]) < 1e-4
    assert 3.0 < err[25] / err[50] < 5.0 and 3.0 < err[50] / err[100] < 5.0
    for n in STEPS:
        rebound = collisions["elastic", n][1]
        assert rebound == pytest.approx(1.0, abs=3e-4 if n == 25 else 1e-5), n


@pytest.mark.parametrize("name", ["slow", "fast", "original"])
def test_the_restitution_follows_from_the_dashpot(collisions, name):
    """e = 0.5 at v0 = 0.3 and 3 m/s (the model's restitution does not depend on v0) and
    the original's damping, e = 0.88313, at 1 m/s, against e = exp(-pi z/sqrt(1 - z^2)),
    z = alpha/sqrt(5) (Antypov & Elliott 2011). The step error is not smooth: a contact
    opens and closes within a step, where the dashpot's delta^(1/4) rises steeply, which
    leaves an impulse error ~ alpha (dt/t_c)^(5/4) of a sign that depends on where the
    contact falls between steps. Bound: |error| < 2 alpha (dt/t_c)^(5/4), t_c Hertz's time
    at v0; measured |error|/(alpha (dt/t_c)^(5/4)) below 1.2 (0.55, 0.73 at t_c(1)/dt = 25,
    errors -3.5e-3, 8.2e-3; 7.8e-4 for the original at 50; at 100: -8.2e-5, -5.2e-4,
    -2.6e-4)."""
    e, v0 = COLLISIONS[name]
    alpha = float(damping_alpha(e))
    for n in STEPS:
        err = collisions[name, n][1] - e
        bound = 2 * alpha * (hertz_time(1.0) / n / hertz_time(v0)) ** 1.25
        assert abs(err) < bound, (n, err, bound)
    assert bound < 5e-3  # at t_c(1)/dt = 100 the bound is 2.3e-3, 4.0e-3 and 8e-4


# --- friction and torque: a sliding disc starts to roll ----------------------------------


def test_a_sliding_disc_rolls_at_two_thirds_of_its_speed():
    """cases/dem_rolling.yaml: a disc slides along a flat floor (a frozen disc of radius
    1000 m) at v0 = 1 m/s with no spin. Sliding, vx falls at mu g (measured 2.9423 m/s^2
    against 2.9430; tolerance 0.5 %); friction spins it up (clockwise) until it rolls at
    v0/(1 + I/(m rc^2)) = 0.66608 v0 (the textbook 2/3 with dem_a's lever rc = R -
    delta0/2): the mean over the last 100 steps to t = 0.2 s, 0.66629, within 5e-4. Without a
    stick phase the rolling contact's slip chatters: its mean, 3.2e-4 m/s, is below
    2 mu g dt. A torque of the wrong sign would spin the disc the other way."""
    scene = nj.load("cases/dem_rolling.yaml")
    roll = Rollout(scene, steps=2000, observables={"vx": "vx", "slip": "slip"}, checkpoint=None)
    out = roll(scene.params)
    vx, slip, t = np.asarray(out["vx"]), np.asarray(out["slip"]), roll.times
    mu, g, dt, big_r, m, e_mod, nu = 0.3, 9.81, 1e-4, 0.01, 0.01, 1e7, 0.3
    k = 4 / 3 * e_mod / (2 * (1 - nu**2)) * math.sqrt(big_r * 1000 / (big_r + 1000))
    rc = big_r - (m * g / k) ** (2 / 3) / 2
    sliding = t < 0.1
    rate = -np.polyfit(t[sliding], vx[sliding], 1)[0]
    assert rate == pytest.approx(mu * g, rel=5e-3)
    assert vx[-100:].mean() == pytest.approx(1 / (1 + 0.5 * (big_r / rc) ** 2), abs=5e-4)
    assert abs(slip[-100:].mean()) < 2 * mu * g * dt
    assert slip[0] > 0.99  # it started sliding


# --- a box of falling discs comes to rest --------------------------------------------------


@pytest.fixture(scope="module")
def box():
    """cases/dem_box.yaml to t = 0.6 s: Et and Ek every step, the final positions and R.
    The discs start apart (no ghosts, one per cell), so the rollout's fixed neighbour list
    is sized for the packed state: 16 neighbours, 48 ghosts, 8 per cell."""
    scene = nj.load(BOX)
    dt = float(scene.plan.dt)
    roll = Rollout(
        scene, steps=round(0.6 / dt), observables={"Et": "Et", "Ek": "Ek"}, checkpoint=None
    )
    fields = scene.fields(scene.state)
    inter = scene.program.interactions
    r0 = jnp.asarray(fields["r"])
    roll.neighbours = nb.allocate_sized(inter.spec, r0, scene.state.alive, 16, 48, 8)
    out = roll(scene.params)
    final = scene.fields(roll.final_state(scene.params))
    return (
        np.asarray(out["Et"]),
        np.asarray(out["Ek"]),
        np.asarray(final["r"]),
        np.asarray(final["R"]),
    )


def test_falling_discs_never_gain_energy(box):
    """Et (kinetic + rotational + potential + Hertz elastic) never rises above its lowest
    value so far by more than 1e-4 of the energy dissipated, 0.806 J of 1.176 J (measured
    1.25e-5: Verlet's error on the contacts' oscillation, not a drift)."""
    et, _, _, _ = box
    dissipated = et[0] - et[-1]
    assert dissipated > 0.5 * (et[0] - et.min()) > 0
    rise = np.max(et - np.minimum.accumulate(et))
    assert rise < 1e-4 * dissipated, rise / dissipated


def test_falling_discs_come_to_rest_in_the_box(box):
    """At t = 0.6 s the kinetic energy (with the spins) is below 1e-5 of the energy
    dissipated (measured 3.9e-6; largest speed a few mm/s, down from ~1 m/s at impact),
    falling by more than 100x over the last 0.3 s (measured 440x), and every disc is in the box (its
    overlap with a wall's mirror image below 10 % of its radius)."""
    et, ek, r, radius = box
    dissipated = et[0] - et[-1]
    assert ek[-1] < 1e-5 * dissipated
    assert ek[-1] < 1e-2 * ek[len(ek) // 2]
    assert ek.max() > 0.1 * dissipated  # they did fall
    width = 0.06
    assert np.all(r[:, 0] > 0.9 * radius) and np.all(r[:, 0] < width - 0.9 * radius)
    assert np.all(r[:, 1] > 0.9 * radius)


# --- errors --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "law,error,message",
    [
        ("dem_l(u, w, R, m, E, nu, mu, e)", SFLShapeError, "velocity must be a 2-vector"),
        ("dem_l(v, v, R, m, E, nu, mu, e)", SFLShapeError, "must be a scalar \\(the spin"),
        ("dem_a(v, w, v, m, E, nu, mu, e)", SFLShapeError, "the radius R must be a scalar"),
        ("dem_l(v, w, R, m, E, nu, v, e)", SFLShapeError, "friction coefficient mu must be"),
        ("dem_l(v, w, R, m, E, nu, mu, v)", SFLShapeError, "the restitution e must be"),
        ("dem_energy(R, v, nu)", SFLShapeError, "Young's modulus E must be a scalar"),
        ("dem_l(v, w, R, m, E, nu)", SFLArgumentError, "dem_l takes 7 or 8 or 9 arguments"),
        ("dem_energy(R, E)", SFLArgumentError, "dem_energy takes 3 arguments"),
    ],
)
def test_wrong_arguments_are_sfl_errors(tmp_path, law, error, message):
    x, v, w, p = random_packing(2, np.random.default_rng(0))
    text = scene_text(2).replace("u = dem_energy(R, E, nu)", f"u = {law}")
    with pytest.raises(error, match=message):
        static_scene(tmp_path, x, v, w, p, text=text).check()
