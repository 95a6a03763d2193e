"""The standard SPH corrections as SFL scene patterns (docs/corrections.md), checked on a block.

Every scene is a 2-D block of 20 x 12 particles (spacing dx = 0.01, Wendland C2 support
R = 3.1 dx) inside a larger cutoff domain, so the block has a free surface on all four sides.
The lattice is jittered by up to 0.2 dx per axis (NumPy seed 2024) and read through
``particle_system.grid.file``; an isolated particle and an isolated pair (moment matrix
singular) sit beside it. Each scene runs one jitted step of a pattern whose equations are
those of docs/corrections.md (``test_the_patterns_are_the_documented_ones``); scenes whose
cases differ in constants only are compiled once and run with other ``params``.

Tolerances: round-off is 1e-12 (float64) or 5e-5 (float32) relative to the scale of the
quantity. The checks that make a test fail when a correction is dropped compare with the
uncorrected operator at the free surface, whose error there is 10-100 %.
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import nauticle_jax
from operators.kernels import kernel_by_name

DOC = Path(__file__).resolve().parents[2] / "docs" / "corrections.md"
DX, NX, NY, RATIO, KERNEL = 0.01, 20, 12, 3.1, "Wp52220"
RHO0, C, G, DELTA = 1000.0, 20.0, 9.81, 0.1
N_BLOCK = NX * NY
SEED, JITTER = 2024, 0.2
ISOLATED = np.array([[0.35, 0.05], [0.35, 0.15], [0.37, 0.15]])  # a lone particle and a pair
PRECISIONS = ["double", "single"]
ROUND = {"double": 1e-12, "single": 5e-5}
DET_MIN = 1e-2

# --- the patterns: the same lines are in docs/corrections.md -----------------------------------
SHEPARD = """
      - shepard: A_s = sph_S(A, m, rho, Wp52220, R)/sph_S(1, m, rho, Wp52220, R)
"""
MOMENT = """
      - moment: M = sph_G00(r, m, rho, Wp52220, R)
      - guard: L = inverse(if(gt(abs(determinant(M)), det_min), M, identity(2)))
"""
GRADIENT = """
      - grad: gradA = transpose(L)*sph_G00(A, m, rho, Wp52220, R)
      - grad_vector: gradu = sph_G00(u, m, rho, Wp52220, R)*L
"""
DELTA_SPH = """
      - delta_mc: D_mc = delta*h*c*sph_L0(rho, m, rho, Wp52220, R)
      - grad_rho: grad_rho = transpose(L)*sph_G00(rho, m, rho, Wp52220, R)
      - delta_an: D_an = delta*h*c*(sph_L0(rho, m, rho, Wp52220, R) - sph_D10(grad_rho, m, rho, Wp52220, R))
      - delta_fo: D_fo = delta*h*c*sph_L0(rho + rho0*g*elem(r,1,0)/c^2, m, rho, Wp52220, R)
"""
XSPH = """
      - xsph: dv_x = exsph*sph_X(v, m, rho, Wp52220, R)
      - move: r = euler(r, v + dv_x, dt)
"""
SHIFTING = """
      - vmax: vmax = fmax(magnitude(v))
      - divr: divr = sph_D00(r, m, rho, Wp52220, R)
      - normal: n = -transpose(L)*sph_G(1, m, rho, Wp52220, R)
      - unit: n = n/max(magnitude(n), 1e-9/R)
      - shift_sum: dr0 = sph_G(1, m, 2*rho, Wp52220, R) + sph_T(dx, -0.25, m/rho, 1, Wp52220, R)
      - shift0: dr0 = -CFL*vmax/c*R^2*dr0
      - shift: dr = if(lt(divr, AT), dr0 - (transpose(n)*dr0)*n, dr0)
      - shift_ramp: dr_ramp = limit(2*(divr - AT), 0, 1)*dr0
      - move: r = r + dr
"""
PATTERNS = [SHEPARD, MOMENT, GRADIENT, DELTA_SPH, XSPH, SHIFTING]

SCENE = """
simulation:
  case:
    workspace:
      constants:
        - dx: {dx}
        - R: {ratio}*dx
        - h: R/2
        - rho0: {rho0}
        - c: {c}
        - g: {g}
        - delta: {delta}
        - det_min: {det_min}
        - exsph: 0.5
        - CFL: 1.5
        - AT: 1.5
        - a0: 0
        - ax: 0
        - ay: 0
        - aw: 0
      variables:
        - dt: 1e-4
        - vmax: 0
      particle_system:
        domain:
          cell_size: R|R
          minimum: -3|-3
          maximum: 16|10
          boundary: cutoff|cutoff
        grid: {{gid: 0, file: points.txt}}
      fields:
        - x: elem(r,0,0)
        - y: elem(r,1,0)
        - m: rho0*dx^2
{fields}
    equations:
{equations}
"""


def block(jitter=JITTER):
    """The block's points (row k: lattice node (k // NY, k % NY)), then the isolated ones."""
    i, j = np.meshgrid(np.arange(NX), np.arange(NY), indexing="ij")
    pts = (np.stack([i.ravel(), j.ravel()], 1) + 0.5) * DX
    pts = pts + np.random.default_rng(SEED).uniform(-jitter, jitter, pts.shape) * DX
    return np.concatenate([pts, ISOLATED])


def layer():
    """Lattice distance (in nodes) of every block particle from the nearest edge row: 0 at the
    free surface, >= 4 where the support (3.1 dx, plus jitter) is complete."""
    i, j = np.meshgrid(np.arange(NX), np.arange(NY), indexing="ij")
    return np.minimum(np.minimum(i, NX - 1 - i), np.minimum(j, NY - 1 - j)).ravel()


def edge_normal():
    """The outward normal of the block at each particle of the outer row (a corner: the
    diagonal); zero elsewhere. ``(N_BLOCK, 2)``."""
    i, j = np.meshgrid(np.arange(NX), np.arange(NY), indexing="ij")
    n = np.stack([(i == NX - 1) * 1.0 - (i == 0), (j == NY - 1) * 1.0 - (j == 0)], -1)
    n = n.reshape(-1, 2)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.where(norm > 0, norm, 1.0)


def run_pattern(folder, fields, equations, precision, points=None, cases=({},)):
    """Write the scene, load it, run one jitted step for each case (constants to replace in
    ``params``, no recompilation): a list of (fields before, fields after), float64 NumPy."""
    folder.mkdir(parents=True, exist_ok=True)
    points = block() if points is None else points
    np.savetxt(folder / "points.txt", points, fmt="%.17g")
    text = SCENE.format(
        dx=DX,
        ratio=RATIO,
        rho0=RHO0,
        c=C,
        g=G,
        delta=DELTA,
        det_min=DET_MIN,
        fields="\n".join(f"        - {line}" for line in fields),
        equations="".join(eq.strip("\n") + "\n" for eq in equations),
    )
    (folder / "scene.yaml").write_text(text)
    scene = nauticle_jax.load(folder / "scene.yaml", precision=precision)
    step = jax.jit(scene.step)
    out = []
    for case in cases:
        params = dict(scene.params)
        params.update({k: jnp.asarray(v, params[k].dtype) for k, v in case.items()})
        state = scene.init(params)
        after = step(params, state)

        def numpy(s, params=params):
            return {k: np.asarray(v, np.float64) for k, v in scene.fields(s, params).items()}

        out.append((numpy(state), numpy(after)))
        np.testing.assert_allclose(out[-1][0]["r"], points, atol=1e-5 * DX)  # file order kept
    return out


def relmax(err, scale):
    return float(np.max(np.abs(err)) / scale)


def pairs(r):
    """All-pairs geometry in NumPy (independent of the engine): r_ji, d, W, grad_i W_ij."""
    kernel = kernel_by_name(KERNEL)
    R = RATIO * DX
    r_ji = r[None, :, :] - r[:, None, :]
    d = np.linalg.norm(r_ji, axis=-1)
    inside = (d > 1e-6) & (d < R)
    W = np.where(inside, np.asarray(kernel.value(jnp.asarray(d), R)), 0.0)
    dW = np.where(inside, np.asarray(kernel.derivative(jnp.asarray(d), R)), 0.0)
    grad_w = -(dW / np.where(inside, d, 1.0))[..., None] * r_ji  # grad_i W_ij = W' (x_i-x_j)/d
    return r_ji, d, inside, W, grad_w


# --- Shepard and the renormalised gradient (eqs. 2.48, 2.49) ------------------------------------
RENORM_FIELDS = [
    "rho: rho0*(1 + aw*sin(40*x)*cos(30*y))",
    "A: a0 + ax*x + ay*y",
    "u: 1 + 20*x - 30*y|-1 + 40*x + 50*y",
    "A_s: 0",
    "A_plain: 0",
    "M: 0;0|0;0",
    "L: 0;0|0;0",
    "gradA: 0|0",
    "g_plain: 0|0",
    "gradu: 0;0|0;0",
]
DIAGNOSTICS = """
      - plain: A_plain = sph_S(A, m, rho, Wp52220, R)
      - plain_grad: g_plain = sph_G00(A, m, rho, Wp52220, R)
"""
B_LIN = np.array([30.0, -50.0])


@pytest.fixture(scope="module", params=PRECISIONS)
def renormalised(request, tmp_path_factory):
    folder = tmp_path_factory.mktemp(f"renorm_{request.param}")
    const, lin, uniform = run_pattern(
        folder,
        RENORM_FIELDS,
        [SHEPARD, MOMENT, GRADIENT, DIAGNOSTICS],
        request.param,
        cases=(
            {"a0": 3.7, "aw": 0.3},  # unequal volumes: the identities hold all the same
            {"a0": 2.0, "ax": B_LIN[0], "ay": B_LIN[1], "aw": 0.3},
            {"a0": 3.7},  # equal volumes: the kernel deficiency alone
        ),
    )
    return request.param, const[1], lin[1], uniform[1]


def test_shepard_restores_a_constant_at_every_particle(renormalised):
    precision, const, lin, uniform = renormalised
    for f in (const, uniform):
        assert np.all(np.isfinite(f["A_s"]))
        # interior, surface, corners and the isolated particles (self term: never 0/0)
        assert relmax(f["A_s"] - 3.7, 3.7) < ROUND[precision]
    # the uncorrected interpolant misses 12-53 % of the constant on the outer row (the jitter
    # alone gives up to 10 % inside)
    deficit = 1 - uniform["A_plain"][:N_BLOCK] / 3.7
    assert np.min(deficit[layer() == 0]) > 0.05
    assert np.median(deficit[layer() == 0]) > 0.25
    assert np.max(np.abs(deficit[layer() >= 4])) < 0.15
    # zeroth order only: a linear field is off by the first moment, ~0.3 |b| dx at the surface
    err = np.abs(lin["A_s"] - lin["A"])[:N_BLOCK] / (np.linalg.norm(B_LIN) * DX)
    assert np.median(err[layer() == 0]) > 0.2


def test_renormalised_gradient_is_exact_for_linear_fields(renormalised):
    precision, _, lin, _ = renormalised
    tol = ROUND[precision]
    det = np.linalg.det(lin["M"])
    assert np.all(det[:N_BLOCK] > 3 * DET_MIN)  # corners included: no particle falls back
    assert np.all(np.abs(det[N_BLOCK:]) < DET_MIN)  # the isolated ones do
    err = np.linalg.norm(lin["gradA"][:N_BLOCK] - B_LIN, axis=1) / np.linalg.norm(B_LIN)
    assert err.max() < tol  # every block particle, surface and corners included
    B = np.array([[20.0, -30.0], [40.0, 50.0]])  # (grad u)_ab = du_a/dx_b
    assert relmax(lin["gradu"][:N_BLOCK] - B, 50.0) < tol
    # M is symmetric (grad W is parallel to r_ji), so M^-T = M^-1: transpose(L) is a no-op
    M = lin["M"]
    assert relmax(M - np.swapaxes(M, 1, 2), 1.0) < tol
    # the fallback where M is singular: the plain gradient, finite
    assert np.all(np.isfinite(lin["gradA"])) and np.all(np.isfinite(lin["gradu"]))
    np.testing.assert_allclose(lin["gradA"][N_BLOCK:], lin["g_plain"][N_BLOCK:], rtol=tol)


def test_plain_gradient_is_visibly_wrong_at_the_surface(renormalised):
    _, _, lin, _ = renormalised
    err = np.linalg.norm(lin["g_plain"][:N_BLOCK] - B_LIN, axis=1) / np.linalg.norm(B_LIN)
    surface = layer() == 0
    assert np.min(err[surface]) > 0.1  # every particle of the outer row: 10 % or more
    assert np.median(err[surface]) > 0.3
    np.testing.assert_allclose(  # and it is M^T b, the relation the renormalisation inverts
        lin["g_plain"], np.einsum("nab,a->nb", lin["M"], B_LIN), rtol=1e-4, atol=1e-3
    )


# --- delta-SPH density diffusion (eqs. 2.56-2.57) -----------------------------------------------
DELTA_FIELDS = [
    "rho: rho0*(1 + a0 + ax*x + ay*y + aw*sin(40*x)*cos(30*y))",
    "M: 0;0|0;0",
    "L: 0;0|0;0",
    "grad_rho: 0|0",
    "D_mc: 0",
    "D_an: 0",
    "D_fo: 0",
]
ARBITRARY = {"ax": 0.5, "ay": -0.3, "aw": 0.02}
LINEAR = {"ax": 0.5, "ay": -0.3}
HYDROSTATIC = {"a0": G * NY * DX / C**2, "ay": -G / C**2}  # rho0 (1 + g (H - y)/c^2)


@pytest.fixture(scope="module", params=PRECISIONS)
def delta_sph(request, tmp_path_factory):
    folder = tmp_path_factory.mktemp(f"delta_{request.param}")
    runs = run_pattern(
        folder,
        DELTA_FIELDS,
        [MOMENT, DELTA_SPH],
        request.param,
        cases=(ARBITRARY, LINEAR, HYDROSTATIC),
    )
    return request.param, {k: after for k, (_, after) in zip(("arb", "lin", "hyd"), runs)}


@pytest.mark.parametrize("form", ["D_mc", "D_an", "D_fo"])
def test_delta_sph_pair_forms_are_conservative(delta_sph, form):
    precision, runs = delta_sph
    f = runs["arb"]
    VD = f["m"] / f["rho"] * f[form]
    assert np.max(np.abs(VD)) > 0  # a non-trivial density field
    # sum_i V_i D_i = 0: each pair term is antisymmetric in i <-> j
    assert abs(np.sum(VD)) < ROUND[precision] * np.sum(np.abs(VD))


def test_antuono_vanishes_on_a_linear_density_and_molteni_colagrossi_does_not(delta_sph):
    precision, runs = delta_sph
    f = runs["lin"]
    surface = layer() == 0
    mc = np.abs(f["D_mc"][:N_BLOCK])
    scale = np.median(mc[surface])
    assert np.min(mc[surface]) > 0.05 * scale > 0  # MC diffuses a linear field at the surface
    # Antuono: zero at every block particle (each pair term cancels once grad rho is exact)
    tol = {"double": 1e-10, "single": 1e-3}[precision]  # measured 2e-13, 1e-4
    assert relmax(f["D_an"][:N_BLOCK], scale) < tol


def test_fourtakas_vanishes_on_the_hydrostatic_density(delta_sph):
    precision, runs = delta_sph
    f = runs["hyd"]
    rows = np.isin(np.arange(N_BLOCK) % NY, (0, NY - 1))  # the top and bottom rows
    mc = np.abs(f["D_mc"][:N_BLOCK])
    scale = np.median(mc[rows])
    assert np.min(mc[rows]) > 0.05 * scale > 0  # MC diffuses the hydrostatic column there
    # measured 3e-12 and 1e-3: float32 stores rho ~ 1000 to 6e-5, the change per dx is 0.25
    tol = {"double": 1e-10, "single": 1e-2}[precision]
    assert relmax(f["D_fo"], scale) < tol  # everywhere, surface included
    assert relmax(f["D_an"][:N_BLOCK], scale) < tol  # a linear field for Antuono as well


def test_delta_sph_operators_are_equations_2_56_and_2_57(delta_sph):
    """The identities behind the pattern, against a NumPy all-pairs oracle of the printed
    equations: sph_L0(rho) = sum_j 2 (rho_j - rho_i) r_ji.grad W_ij/|r_ji|^2 V_j and
    -sph_D10(G) = -sum_j (G_i + G_j).grad W_ij V_j, with grad W = grad_i W_ij."""
    precision, runs = delta_sph
    f = runs["arb"]
    r = f["r"]
    r_ji, d, inside, _, grad_w = pairs(r)
    V = f["m"] / f["rho"]
    rho = f["rho"]
    h = RATIO * DX / 2
    d2 = np.where(inside, d**2, 1.0)
    psi_mc = 2 * (rho[None, :] - rho[:, None])[..., None] * r_ji / d2[..., None]
    M = np.einsum("ija,ijb,j->iab", r_ji, grad_w, V)
    ok = np.abs(np.linalg.det(M)) > DET_MIN
    L = np.linalg.inv(np.where(ok[:, None, None], M, np.eye(2)))
    grad_rho = np.einsum(
        "iba,ib->ia", L, np.einsum("ij,ijb,j->ib", rho[None] - rho[:, None], grad_w, V)
    )
    psi_an = psi_mc - (grad_rho[:, None, :] + grad_rho[None, :, :])
    D_mc = DELTA * h * C * np.einsum("ija,ija,j->i", psi_mc, grad_w, V)
    D_an = DELTA * h * C * np.einsum("ija,ija,j->i", psi_an, grad_w, V)
    tol = {"double": 1e-10, "single": 1e-3}[precision]
    assert relmax(f["M"] - M, 1.0) < tol
    assert relmax(f["grad_rho"] - grad_rho, np.abs(grad_rho).max()) < tol
    assert relmax(f["D_mc"] - D_mc, np.abs(D_mc).max()) < tol
    assert relmax(f["D_an"] - D_an, np.abs(D_an).max()) < tol


# --- XSPH (eq. 2.50) ----------------------------------------------------------------------------
@pytest.fixture(scope="module", params=PRECISIONS)
def xsph(request, tmp_path_factory):
    folder = tmp_path_factory.mktemp(f"xsph_{request.param}")
    fields = [
        "rho: rho0*(1 + aw*sin(50*x))",
        "v: sin(40*x) + 10*y|cos(30*y) - 5*x",
        "dv_x: 0|0",
    ]
    runs = run_pattern(folder, fields, [XSPH], request.param, cases=({}, {"aw": 0.3}))
    return request.param, runs


def test_xsph_correction_conserves_momentum_for_equal_masses_and_densities(xsph):
    precision, ((before, after), (_, unequal)) = xsph
    P = np.sum(after["m"][:, None] * after["dv_x"], axis=0)
    scale = np.sum(after["m"][:, None] * np.abs(after["dv_x"]), axis=0)
    assert np.all(scale > 0)
    assert np.all(np.abs(P) < ROUND[precision] * scale)
    # unequal densities: m_i V_j W_ij is not symmetric, the correction carries momentum
    P = np.sum(unequal["m"][:, None] * unequal["dv_x"], axis=0)
    scale = np.sum(unequal["m"][:, None] * np.abs(unequal["dv_x"]), axis=0)
    assert np.max(np.abs(P) / scale) > 1e-3
    # the pattern moves the particles with v + dv_x (velocities untouched)
    dt = 1e-4
    moved = before["r"] + (before["v"] + after["dv_x"]) * dt
    assert relmax(after["r"] - moved, DX) < 100 * ROUND[precision]
    np.testing.assert_array_equal(after["v"], before["v"])
    # against a NumPy oracle of eq. 2.50's sum
    _, _, _, W, _ = pairs(before["r"])
    V = before["m"] / before["rho"]
    v = before["v"]
    oracle = 0.5 * np.einsum("ija,ij,j->ia", v[None] - v[:, None], W, V)
    assert relmax(after["dv_x"] - oracle, np.abs(oracle).max()) < 1e3 * ROUND[precision]


# --- particle shifting (eqs. 2.51-2.54) ---------------------------------------------------------
SHIFT_FIELDS = [
    "rho: rho0",
    "v: 1|0",
    "divr: 0",
    "M: 0;0|0;0",
    "L: 0;0|0;0",
    "n: 0|0",
    "dr0: 0|0",
    "dr: 0|0",
    "dr_ramp: 0|0",
]


@pytest.fixture(scope="module", params=PRECISIONS)
def shifting(request, tmp_path_factory):
    folder = tmp_path_factory.mktemp(f"shift_{request.param}")
    runs = {}
    for name, jitter in (("regular", 0.0), ("jittered", JITTER)):
        runs[name] = run_pattern(
            folder / name, SHIFT_FIELDS, [MOMENT, SHIFTING], request.param, block(jitter)
        )[0]
    return request.param, runs


def test_shifting_vanishes_on_a_regular_interior_and_spares_the_free_surface(shifting):
    precision, runs = shifting
    before, f = runs["regular"]
    tol = ROUND[precision]
    dr0, dr, n = f["dr0"][:N_BLOCK], f["dr"][:N_BLOCK], f["n"][:N_BLOCK]
    assert np.all(np.isfinite(f["dr"])) and np.all(np.isfinite(f["dr_ramp"]))
    big = np.linalg.norm(dr0, axis=1).max()
    assert 0.05 * DX < big < DX  # a sizeable push at the surface: Ma = 0.05
    interior = layer() >= 4
    assert relmax(dr0[interior], big) < tol  # symmetric lattice: the sums cancel
    assert relmax(dr[interior], big) < tol
    # div r: ~d = 2 inside (the lattice moment), below A_T = 1.5 on the outer row
    assert np.all(np.abs(f["divr"][:N_BLOCK][interior] - 2) < 0.15)
    surface = layer() == 0
    assert np.all(f["divr"][:N_BLOCK][surface] < 1.5)
    # unlimited, eq. 2.52 pushes the surface particles outward (the volume would grow)
    normal = edge_normal()
    outward = np.sum(dr0 * normal, axis=1)
    assert np.all(outward[surface] > 0.5 * np.linalg.norm(dr0[surface], axis=1))
    # the computed normal is the outward one, and the limited shift has no normal component
    assert np.all(np.sum(n * normal, axis=1)[surface] > 0.9)
    assert relmax(np.sum(dr * n, axis=1)[f["divr"][:N_BLOCK] < 1.5], big) < tol
    # eq. 2.54 as a ramp: no shift below A_T, full shift from A_T + 0.5 on
    A_s = np.clip(2 * (f["divr"] - 1.5), 0, 1)
    assert relmax(f["dr_ramp"] - A_s[:, None] * f["dr0"], big) < tol
    assert np.all(f["dr_ramp"][:N_BLOCK][surface] == 0)
    # the pattern moves the particles by dr
    assert relmax(f["r"] - (before["r"] + f["dr"]), DX) < 10 * tol


def test_shifting_on_a_jittered_block(shifting):
    precision, runs = shifting
    before, f = runs["jittered"]
    tol = ROUND[precision]
    assert np.all(np.isfinite(f["dr"])) and np.all(np.isfinite(f["dr_ramp"]))
    assert np.all(np.isfinite(f["r"]))
    dr0 = f["dr0"][:N_BLOCK]
    big = np.linalg.norm(dr0, axis=1).max()
    surface = layer() == 0
    flagged = f["divr"][:N_BLOCK] < 1.5
    assert np.all(flagged[surface]) and not np.any(flagged[layer() >= 4])
    normal = edge_normal()
    assert np.mean(np.sum(dr0 * normal, axis=1)[surface]) > 0.1 * big  # outward on average
    assert relmax(np.sum(f["dr"][:N_BLOCK] * f["n"][:N_BLOCK], axis=1)[flagged], big) < tol
    # tangential motion survives at the surface: the limiter is not a plain zero
    assert np.median(np.linalg.norm(f["dr"][:N_BLOCK][surface], axis=1)) > 1e-3 * big
    # eq. 2.52 against a NumPy oracle (equal densities: m_j/(rho_i + rho_j) = V_j/2)
    r = before["r"]
    _, _, _, W, grad_w = pairs(r)
    kernel = kernel_by_name(KERNEL)
    w_dx = float(kernel.value(jnp.asarray(DX), RATIO * DX))
    m, rho = before["m"], before["rho"]
    weight = (1 + 0.2 * (W / w_dx) ** 4) * m[None, :] / (rho[:, None] + rho[None, :])
    R = RATIO * DX
    oracle = -1.5 * (1.0 / C) * R**2 * np.einsum("ij,ija->ia", weight, grad_w)
    assert relmax(f["dr0"] - oracle, big) < 1e3 * tol
    divr = np.einsum("ija,ija,j->i", r[None] - r[:, None], grad_w, m / rho)
    assert relmax(f["divr"] - divr, 2.0) < 1e3 * tol


# --- the document -------------------------------------------------------------------------------
def test_the_patterns_are_the_documented_ones():
    doc = DOC.read_text()
    for pattern in PATTERNS:
        for line in pattern.strip("\n").splitlines():
            equation = line.strip().removeprefix("- ")
            assert equation.split(": ", 1)[1] in doc, equation
