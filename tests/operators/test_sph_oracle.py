"""Every SPH operator against a brute-force NumPy implementation of features §1.9.

Random particles in a periodic box (read with grid `file:`), random per-particle fields
(field `file:`), random per-particle smoothing lengths (h_ij = (h_i + h_j)/2). The oracle
loops over all pairs with the minimum image; the engine uses its neighbour list. Agreement
is to round-off (rtol 1e-10, float64).
"""

import numpy as np
import pytest

from nauticle_jax.case import case_from_text
from nauticle_jax.scene import Scene
from operators import REGISTRY
from operators.kernels import kernel_by_name

KERNEL = "Wp52220"
N_SIDE = 12


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    rng = np.random.default_rng(7)
    folder = tmp_path_factory.mktemp("oracle")
    g = (np.arange(N_SIDE) + 0.5) / N_SIDE
    x = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    x = (x + rng.uniform(-0.3, 0.3, x.shape) / N_SIDE) % 1.0
    n = len(x)
    data = {
        "s": rng.uniform(-1, 1, (n, 1)),
        "u": rng.uniform(-1, 1, (n, 2)),
        "M": rng.uniform(-1, 1, (n, 4)),
        "m": rng.uniform(0.5, 1.5, (n, 1)),
        "rho": rng.uniform(0.8, 1.2, (n, 1)),
        "h": rng.uniform(0.18, 0.22, (n, 1)),
        "B": rng.uniform(0.05, 0.15, (n, 1)),
        "sp": rng.uniform(0.1, 1.0, (n, 1)),
    }
    np.savetxt(folder / "points.txt", x)
    shapes = {
        "s": "0",
        "u": "0|0",
        "M": "0;0|0;0",
        "m": "0",
        "rho": "0",
        "h": "0",
        "B": "0",
        "sp": "0",
    }
    lines = []
    for name, values in data.items():
        np.savetxt(folder / f"{name}.txt", values)
        lines.append(f"        - {name}: {shapes[name]}\n          file: {name}.txt")
    text = (
        """
simulation:
  case:
    workspace:
      particle_system:
        domain: {cell_size: 0.25|0.25, minimum: 0|0, maximum: 4|4, boundary: periodic|periodic}
        grid: {file: points.txt}
      fields:
"""
        + "\n".join(lines)
        + f"""
        - out: 0
    equations:
      - use: out = sph_S(1, m, rho, {KERNEL}, h)
"""
    )
    scene = Scene(case_from_text(text, file=folder / "scene.yaml"))
    values = {k: (v[:, 0] if v.shape[1] == 1 else v) for k, v in data.items()}
    values["M"] = data["M"].reshape(n, 2, 2)
    return scene, x, values


def pairs(x, h):
    """All (i, j) with 1e-6 < d < h_ij under the minimum image: r_ji, d, h_ij."""
    out = []
    for i in range(len(x)):
        r = x - x[i]
        r -= np.round(r)
        d = np.linalg.norm(r, axis=1)
        hij = 0.5 * (h[i] + h)
        for j in np.nonzero((d > 1e-6) & (d < hij))[0]:
            out.append((i, j, r[j], d[j], hij[j]))
    return out


def reference(name, x, f):
    """The operator `name` applied to the oracle fields, from the formulas of features §1.9."""
    k = kernel_by_name(KERNEL)

    def W(d, R):
        return float(k.value(np.asarray(d), np.asarray(R)))

    def dW(d, R):
        return float(k.derivative(np.asarray(d), np.asarray(R)))

    s, u, M, m, rho, B, sp = (f[n] for n in ("s", "u", "M", "m", "rho", "B", "sp"))
    n = len(x)
    A = {"sph_L0": u, "sph_L2": u, "sph_L1": s, "sph_X": u, "sph_S": s, "sph_I": u, "sph_T": s}.get(
        name
    )
    out = None
    for i, j, r, d, hij in pairs(x, f["h"]):
        Fp = dW(d, hij) / d
        Vj = m[j] / rho[j]
        if name.startswith("sph_G") or name.startswith("sph_D"):
            variant = name[5:] or "plain"
            field = s if name.startswith("sph_G") else u
            a_i, a_j = field[i], field[j]
            if variant == "00":
                X, w = a_j - a_i, Vj
            elif variant == "01":
                X, w = a_j - a_i, m[j] / rho[i]
            elif variant == "10":
                X, w = a_j + a_i, Vj
            elif variant == "11":
                X, w = a_i / rho[i] ** 2 + a_j / rho[j] ** 2, m[j] * rho[i]
            else:
                X, w = a_j, Vj
            term = (
                -(np.outer(X, r) if np.ndim(X) else X * r) * w * Fp
                if name.startswith("sph_G")
                else -(X @ r) * w * Fp
            )
        elif name in ("sph_S", "sph_X"):
            term = (A[j] if name == "sph_S" else A[j] - A[i]) * Vj * W(d, hij)
        elif name == "sph_I":
            term = np.outer(u[j] - u[i], u[j] - u[i]) * Vj * W(d, hij)
        elif name == "sph_L0":
            term = (u[i] - u[j]) * 2 * Vj * Fp
        elif name == "sph_L1":
            term = 0.5 * (B[i] + B[j]) * 2 * (s[i] - s[j]) * Vj * Fp
        elif name == "sph_L2":
            term = u[j] * 2 * Vj * Fp
        elif name == "sph_T":
            if s[i] > 0 and s[j] > 0:
                R = 0.01 * (s[i] / rho[i] ** 2 + s[j] / rho[j] ** 2)
            else:
                Ri = abs(s[i]) / rho[i] ** 2 if s[i] < 0 else 0.0
                Rj = abs(s[j]) / rho[j] ** 2 if s[j] < 0 else 0.0
                R = 0.2 * (Ri + Rj)
            fac = (W(d, hij) / W(0.5 * (B[i] + B[j]), hij)) ** 4
            term = -R * r * m[j] * rho[i] * Fp * fac
        elif name in ("sph_A", "sph_A0", "sph_A1", "sph_A2"):
            ui, uj = u[i].copy(), u[j].copy()
            if name == "sph_A1":
                slope = (u[j][0] - u[i][0]) / r[0] if r[0] != 0 else 0.0
                ratio = slope / sp[i] if sp[i] != 0 else 0.0
                lim = min(max(ratio, 0.0), 1.0) * sp[i]
                ui, uj = ui + lim * r / 2, uj - lim * r / 2
            elif name == "sph_A2":  # minmod of the pair's slope and each side's own slope
                slope = (u[j][0] - u[i][0]) / r[0] if r[0] != 0 else 0.0

                def minmod(a, b):
                    return np.sign(a) * min(abs(a), abs(b)) if a * b > 0 else 0.0

                ui = ui + minmod(sp[i], slope) * r / 2
                uj = uj - minmod(sp[j], slope) * r / 2
            dot = (uj - ui) @ r
            term = -r * dot * Vj * Fp / d**2 if dot < 0 else 0 * r
        else:
            raise KeyError(name)
        if out is None:
            shape = np.shape(term)
            out = np.zeros((n,) + shape)
        out[i] += term
    if name == "sph_S":
        out += s * m / rho * np.array([W(0.0, hi) for hi in f["h"]])
    return out


EXPRESSIONS = {
    "sph_S": "sph_S(s, m, rho, K, h)",
    "sph_X": "sph_X(u, m, rho, K, h)",
    "sph_I": "sph_I(u, m, rho, K, h)",
    **{g: f"{g}(s, m, rho, K, h)" for g in ("sph_G00", "sph_G01", "sph_G10", "sph_G11", "sph_G")},
    **{d: f"{d}(u, m, rho, K, h)" for d in ("sph_D00", "sph_D01", "sph_D10", "sph_D11", "sph_D")},
    "sph_L0": "sph_L0(u, m, rho, K, h)",
    "sph_L1": "sph_L1(B, s, m, rho, K, h)",
    "sph_L2": "sph_L2(u, m, rho, K, h)",
    "sph_T": "sph_T(B, s, m, rho, K, h)",
    "sph_A": "sph_A(u, m, rho, K, h)",
    "sph_A0": "sph_A0(u, m, rho, K, h)",
    "sph_A1": "sph_A1(sp, u, m, rho, K, h)",
    "sph_A2": "sph_A2(sp, u, m, rho, K, h)",
}


def test_every_neighbour_operator_has_an_oracle():
    assert set(EXPRESSIONS) == {n for n, s in REGISTRY.functions.items() if s.category == "sph"}


@pytest.mark.parametrize("name", sorted(EXPRESSIONS))
def test_operator_matches_brute_force(setup, name):
    scene, x, fields = setup
    got = np.asarray(scene.evaluate_global(EXPRESSIONS[name].replace("K", KERNEL), scene.state))
    want = reference(name, x, fields)
    assert np.max(np.abs(want)) > 0
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10 * np.max(np.abs(want)))


def test_divergence_of_a_matrix_is_a_vector(setup):
    scene, x, f = setup
    got = np.asarray(scene.evaluate_global(f"sph_D00(M, m, rho, {KERNEL}, h)", scene.state))
    k = kernel_by_name(KERNEL)
    want = np.zeros((len(x), 2))
    for i, j, r, d, hij in pairs(x, f["h"]):
        Fp = float(k.derivative(np.asarray(d), np.asarray(hij))) / d
        want[i] += -((f["M"][j] - f["M"][i]) @ r) * f["m"][j] / f["rho"][j] * Fp
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)


def test_the_pair_symmetric_muscl_viscosity_conserves_momentum(setup):
    # sum_i V_i a_i: sph_A2's pair terms are equal and opposite (each side limited by its own
    # slope), sph_A1's are not (both sides limited by B_i)
    scene, _, _ = setup
    total = {
        op: np.asarray(
            scene.evaluate_global(f"fsum(m/rho*{op}(sp, u, m, rho, {KERNEL}, h))", scene.state)
        )
        for op in ("sph_A1", "sph_A2")
    }
    scale = np.max(
        np.abs(
            np.asarray(
                scene.evaluate_global(f"m/rho*sph_A2(sp, u, m, rho, {KERNEL}, h)", scene.state)
            )
        )
    )
    assert np.max(np.abs(total["sph_A2"])) < 1e-12 * scale * N_SIDE**2
    assert np.max(np.abs(total["sph_A1"])) > 1e-3 * scale
