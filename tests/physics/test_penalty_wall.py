"""Penalty-force walls (dissertation eq. 2.59, docs/walls.md): single particles, no SPH.

The wall pattern, for a plane through P with unit normal n pointing into the fluid, is the
acceleration ``if(gt(d, 0), s*d - k*transpose(n)*v, 0)*n`` with the penetration depth
``d = dw - transpose(n)*(r - P)`` (dw: the standoff). Several planes are a sum of such terms.
The scenes below are built from that text, integrated with semi-implicit Euler as the SPH
scenes are (v += a dt, then r += v dt):

* (a) dropped onto a damped floor (k = 2 sqrt(s), critical), particles of three stiffnesses
  come to rest at the static penetration d = g/s (per unit mass); in a corner of two planes
  with tilted gravity, at d_i = |g.n_i|/s on each. The rest state is the scheme's exact fixed
  point, so the tolerance is round-off: 1e-10 relative in float64; 5e-4 in float32, whose
  position stops moving within k ulp(y)/(2 s dt) of the rest depth (~1e-4 of it here).
* (b) free slip: on a horizontal floor the tangential velocity is bitwise unchanged at every
  step (the force has no x component); on an inclined plane through an arbitrary point the
  tangential component t.v is kept to round-off (1e-13 in float64) while the normal velocity
  is damped away (below 1e-6 of its impact value).
* (c) an undamped bounce (k = 0) conserves energy: the rebound apex equals the drop height
  to O(dt^2) (semi-implicit Euler is the leapfrog with staggered velocities, and the
  piecewise-linear force is continuous at contact). The error of one bounce depends on where
  the contact starts and ends between two steps, so it is erratic in dt; averaged over 32 drop
  heights it is not. With s = 1e4 (omega dt = 0.04 at dt = 4e-4) the mean apex error is
  1.3e-4 of the drop height (bound 0.1 (omega dt)^2), the largest 3.6e-4 (bound
  0.3 (omega dt)^2), and the mean falls 4.2x at each halving of dt (bound 3.5-5).
"""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

import nauticle_jax as nj

G = 9.81
DW = 0.01  # standoff: the wall force starts when a particle is closer than this to a plane


def num(x) -> str:
    """A number as SFL text (full precision)."""
    return repr(float(x))


def wall_term(i: int) -> str:
    """The acceleration of plane i (constants n<i>, P<i>): eq. 2.59, normal only."""
    d = f"(dw - transpose(n{i})*(r - P{i}))"
    return f"if(gt({d}, 0), s*{d} - k*transpose(n{i})*v, 0)*n{i}"


def scene(tmp_path, points, velocity, planes, *, gvec, stiffness, damping, dt, t_end, name):
    """A scene of free particles at ``points`` under gravity and the penalty walls ``planes``.

    ``planes`` is a list of (normal, point); ``stiffness`` and ``damping`` are SFL text (may
    use ``id``): per-particle fields s and k. Outputs r and v at every step.
    """
    pts = tmp_path / f"{name}_points.txt"
    np.savetxt(pts, np.asarray(points, float))
    consts = [f"- dw: {DW}", f"- gvec: {gvec[0]}|{gvec[1]}"]
    for i, (n, p) in enumerate(planes):
        n = np.asarray(n, float) / np.linalg.norm(n)
        consts += [f"- n{i}: {num(n[0])}|{num(n[1])}", f"- P{i}: {num(p[0])}|{num(p[1])}"]
    accel = " + ".join(["gvec"] + [wall_term(i) for i in range(len(planes))])
    text = f"""\
    simulation:
      case:
        workspace:
          constants:
            CONSTS
          variables:
            - dt: {dt!r}
            - T: 0
          particle_system:
            domain:
              cell_size: 1|1
              minimum: -20|-20
              maximum: 20|20
              boundary: cutoff|cutoff
            grid:
              gid: 0
              file: {pts.name}
          fields:
            - s: {stiffness}
            - k: {damping}
            - v: {velocity}
            - a: 0|0
        equations:
          - acc: a = {accel}
          - vel: v = euler(v, a, dt)
          - pos: r = euler(r, v, dt)
          - clock: T = T + dt
      parameter_space:
        simulated_time: {t_end!r}
        print_interval: {t_end!r}
      output:
        file: r.txt
        time: T
        data: r
        condition: true
      output:
        file: v.txt
        time: T
        data: v
        condition: true
    """
    text = textwrap.dedent(text).replace("CONSTS", "\n        ".join(consts))
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    return path


def run(path, precision):
    """(t, r, v) at every step: (steps,), (steps, N, 2), (steps, N, 2)."""
    sc = nj.load(path, precision=precision)
    res = sc.run(vtk=False, hdf5=False)
    r = np.concatenate([f[0] for f in res.series])
    v = np.concatenate([f[1] for f in res.series])
    n = (r.shape[1] - 1) // 2
    return r[:, 0], r[:, 1:].reshape(-1, n, 2), v[:, 1:].reshape(-1, n, 2)


# (dtype, relative tolerance of the rest penetration, absolute tolerance of the rest velocity).
# float32 stops short of the fixed point: once |v| dt is below half an ulp of y the position
# no longer changes and the spring force s d - g is balanced by the damping k v instead, so
# |d - g/s| < k ulp(y) / (2 s dt), ~1e-4 of d here (ulp(0.01) = 9.3e-10).
DTYPES = {"double": (np.float64, 1e-10, 1e-9), "single": (np.float32, 5e-4, 2e-5)}


@pytest.mark.parametrize("precision", ["double", "single"])
def test_damped_drop_rests_at_the_static_penetration(tmp_path, precision):
    """Three stiffnesses s = 1e4, 2e4, 4e4 (1/s^2): rest at d = g/s = 9.81e-4 ... 2.45e-4."""
    path = scene(
        tmp_path,
        [[0.0, 0.05], [1.0, 0.08], [2.0, 0.12]],
        "0|0",
        [((0, 1), (0, 0))],
        gvec=(0, -G),
        stiffness="1e4*2^id",
        damping="2*sqrt(s)",
        dt=1e-4,
        t_end=0.6,
        name="drop",
    )
    _, r, v = run(path, precision)
    dtype, tol, vtol = DTYPES[precision]
    assert r.dtype == dtype
    s = 1e4 * 2.0 ** np.arange(3)
    depth = DW - r[-1, :, 1]
    np.testing.assert_allclose(depth, G / s, rtol=tol)
    assert np.all(np.abs(v[-1]) < vtol)
    # the particles did fall through the standoff first (the floor was touched)
    assert np.all(r[:, :, 1].min(axis=0) < DW)


@pytest.mark.parametrize("precision", ["double", "single"])
def test_corner_of_two_planes_with_tilted_gravity(tmp_path, precision):
    """Floor y = 0 and end wall x = 0 summed; gravity (-3, -9.81): d_x = 3/s, d_y = 9.81/s."""
    path = scene(
        tmp_path,
        [[0.3, 0.05], [0.6, 0.02]],
        "0|0",
        [((0, 1), (0, 0)), ((1, 0), (0, 0))],
        gvec=(-3.0, -G),
        stiffness="1e4*(1 + id)",
        damping="2*sqrt(s)",
        dt=1e-4,
        t_end=1.5,
        name="corner",
    )
    _, r, v = run(path, precision)
    _, tol, vtol = DTYPES[precision]
    s = 1e4 * np.array([1.0, 2.0])
    np.testing.assert_allclose(DW - r[-1, :, 0], 3.0 / s, rtol=tol)
    np.testing.assert_allclose(DW - r[-1, :, 1], G / s, rtol=tol)
    assert np.all(np.abs(v[-1]) < vtol)


@pytest.mark.parametrize("precision", ["double", "single"])
def test_free_slip_on_the_floor_keeps_the_tangential_velocity_exactly(tmp_path, precision):
    """Particles sliding at vx = 0.5, 1, 1.5 land on the damped floor: vx never changes."""
    path = scene(
        tmp_path,
        [[-3.0, 0.03], [0.0, 0.03], [3.0, 0.03]],
        "0.5*(1 + id)|-0.2",
        [((0, 1), (0, 0))],
        gvec=(0, -G),
        stiffness="2e4",
        damping="2*sqrt(s)",
        dt=1e-4,
        t_end=0.5,
        name="slide",
    )
    _, r, v = run(path, precision)
    dtype, tol, vtol = DTYPES[precision]
    vx = np.asarray(0.5 * (1 + np.arange(3)), dtype)
    np.testing.assert_array_equal(v[:, :, 0], np.broadcast_to(vx, v[:, :, 0].shape))
    assert np.all(np.abs(v[-1, :, 1]) < vtol)  # the normal motion is damped away
    np.testing.assert_allclose(DW - r[-1, :, 1], G / 2e4, rtol=tol)


def test_free_slip_on_an_inclined_plane(tmp_path):
    """A plane at 30 degrees through (0.3, 0.2), no gravity: t.v is kept, n.v is damped out."""
    theta = np.pi / 6
    n = np.array([-np.sin(theta), np.cos(theta)])
    t = np.array([np.cos(theta), np.sin(theta)])
    p = np.array([0.3, 0.2])
    starts = [p + x * t + (DW + 0.02) * n for x in (-2.0, 0.0, 2.0)]
    vt, vn = 0.7 - np.arange(3) / 2, 0.4  # by id: 0.7, 0.2, -0.3 along t; vn into the wall
    vel = "|".join(f"(0.7 - id/2)*{num(t[i])} - {vn}*{num(n[i])}" for i in (0, 1))
    path = scene(
        tmp_path,
        starts,
        vel,
        [(n, p)],
        gvec=(0, 0),
        stiffness="1e4",
        damping="2*sqrt(s)",
        dt=1e-4,
        t_end=0.5,
        name="incline",
    )
    _, r, v = run(path, "double")
    np.testing.assert_allclose(v @ t, np.broadcast_to(vt, v.shape[:2]), rtol=0, atol=1e-13)
    assert np.all(np.abs(v[-1] @ n) < 1e-6 * vn)  # the normal motion is damped away
    height = (r - p) @ n
    assert np.all(height.min(axis=0) < DW)  # every particle reached the wall
    assert np.all(height[-1] > DW - 1e-3) and np.all(height[-1] < DW + 1e-9)  # rests at it


HEIGHTS = np.linspace(0.04, 0.06, 32)  # drop heights: 32 phases of the contact on the step grid


def apex_errors(tmp_path, dt, precision="double"):
    """|apex - y0| / (y0 - dw) of one undamped bounce on a floor of s = 1e4, per drop height.

    The error of one bounce depends on where the contact's start and end fall between two
    steps (the force has a kink there), so it is not a smooth function of dt; over 32 drop
    heights those phases are sampled and the mean error is.
    """
    path = scene(
        tmp_path,
        np.stack([0.5 * np.arange(len(HEIGHTS)) - 8, HEIGHTS], axis=1),
        "0|0",
        [((0, 1), (0, 0))],
        gvec=(0, -G),
        stiffness="1e4",
        damping="0",
        dt=dt,
        t_end=0.3,
        name=f"bounce_{dt:g}_{precision}",
    )
    _, r, v = run(path, precision)
    y, vy = r[:, :, 1], v[:, :, 1]
    assert np.all(y.min(axis=0) < DW)  # every particle hit the floor
    errors = []
    for j, y0 in enumerate(HEIGHTS):
        up = int(np.argmax(vy[:, j] > 0))  # the first step moving up: the rebound
        top = up + int(np.argmax(vy[up:, j] <= 0)) - 1  # the last step still moving up
        assert 0 < up < top < len(y) - 1  # the apex is inside the run
        errors.append(abs(y[top, j] - y0) / (y0 - DW))
    return np.array(errors)


def test_undamped_bounce_conserves_energy_to_second_order(tmp_path):
    """omega dt = 0.04, 0.02, 0.01: the mean apex error falls ~4x per halving of dt."""
    errors = [apex_errors(tmp_path, dt) for dt in (4e-4, 2e-4, 1e-4)]
    omega_dt = 100 * 4e-4
    assert errors[0].max() < 0.3 * omega_dt**2  # 3.6e-4 measured
    assert errors[0].mean() < 0.1 * omega_dt**2  # 1.3e-4 measured
    means = [e.mean() for e in errors]
    for coarse, fine in zip(means, means[1:]):
        assert 3.5 < coarse / fine < 5.0, means  # 4.18, 4.23 measured


def test_undamped_bounce_float32_matches_float64(tmp_path):
    e64 = apex_errors(tmp_path, 2e-4, "double")
    e32 = apex_errors(tmp_path, 2e-4, "single")
    np.testing.assert_allclose(e32, e64, rtol=0, atol=5e-5)
