"""Bonded springs: ``spring(v)`` over ``particle_system.springs``.

* cases/spring_chain.yaml: a free-free chain of 8 masses started at rest in its lowest
  normal mode. In 1-D the springs are linear while the particles keep their order, so
  velocity Verlet's discrete solution is known in closed form: u_n(0) cos(k theta) with
  cos(theta) = 1 - (w1 dt)^2/2, v_n = -u_n(0) w1 sqrt(1 - (w1 dt/2)^2) sin(k theta) after k
  steps. Its phase lead over the exact mode, w1 t (w1 dt)^2/24, is the error at T and T/2.
* A random 2-D network (files written to tmp_path): the spring forces sum to zero, so
  momentum is conserved to round-off, with damping.
* The force itself against the formula evaluated in NumPy, per-bond files and a bond across
  a periodic boundary included.
* float32 against float64, and the errors of bad spring input.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import nauticle_jax as nj
from nauticle_jax.errors import CaseError, NauticleError

CHAIN = "cases/spring_chain.yaml"


# --- the chain (cases/spring_chain.yaml) -----------------------------------------------------


@pytest.fixture(scope="module")
def chain():
    return nj.load(CHAIN, precision="double")


def chain_history(scene, n_steps):
    """(u, v) after each of ``n_steps`` steps of dt = T1/n_steps: two ``(n_steps, N)``."""
    w1 = float(scene.evaluate_global("w1", scene.state))
    state = scene.state
    dt = jnp.asarray(2 * np.pi / w1 / n_steps, state.variables["dt"].dtype)
    state = state.replace(variables={**state.variables, "dt": dt})

    def body(s, _):
        s = scene.step(scene.params, s)
        f = scene.fields(s)
        return s, (f["u"], f["v"])

    final, (us, vs) = jax.jit(lambda s: jax.lax.scan(body, s, None, length=n_steps))(state)
    assert float(final.time) == pytest.approx(2 * np.pi / w1, rel=1e-14)
    return np.asarray(us), np.asarray(vs)


def test_chain_starts_in_the_lowest_mode(chain):
    f = chain.fields(chain.state)
    n = np.arange(8)
    u0 = np.asarray(f["u"])
    np.testing.assert_allclose(u0, 0.05 * np.cos(np.pi * (n + 0.5) / 8), rtol=0, atol=1e-15)
    w1 = float(chain.evaluate_global("w1", chain.state))
    assert w1 == pytest.approx(2 * np.sin(np.pi / 16), rel=1e-15)  # K = m = 1
    # an eigenvector of the free-free stiffness: the initial acceleration is -w1^2 u
    np.testing.assert_allclose(np.asarray(f["a"]), -(w1**2) * u0, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(np.asarray(f["v"]), 0)


def test_chain_period_and_half_period_second_order(chain):
    """After T the state is back at the start, after T/2 it is the negated mode.

    Error: the phase-space distance max_n sqrt(du^2 + (dv/w1)^2). Verlet's phase lead at t is
    delta = w1 t (w1 dt)^2/24, so the error is A delta (A = max |u_n(0)|): 4.9e-4 at T with
    dt = T/32; the tolerance is that bound + 1 %. The scheme's closed-form solution is also
    matched to round-off at every step (so the bonded force is exactly the chain's).
    """
    u0 = np.asarray(chain.fields(chain.state)["u"])
    w1 = float(chain.evaluate_global("w1", chain.state))
    amp = np.max(np.abs(u0))
    errors_t, errors_half = [], []
    for n in (32, 64, 128):
        dt = 2 * np.pi / w1 / n
        us, vs = chain_history(chain, n)
        theta = np.arccos(1 - (w1 * dt) ** 2 / 2)
        k = np.arange(1, n + 1)[:, None]
        u_verlet = u0 * np.cos(k * theta)
        v_verlet = -u0 * w1 * np.sqrt(1 - (w1 * dt / 2) ** 2) * np.sin(k * theta)
        assert np.max(np.abs(us - u_verlet)) < 1e-13
        assert np.max(np.abs(vs - v_verlet)) < 1e-13

        e_t = np.max(np.hypot(us[-1] - u0, vs[-1] / w1))
        e_half = np.max(np.hypot(us[n // 2 - 1] + u0, vs[n // 2 - 1] / w1))
        lead = w1 * (2 * np.pi / w1) * (w1 * dt) ** 2 / 24  # phase lead after one period
        assert e_t <= 1.01 * amp * lead
        assert e_half <= 1.01 * amp * lead / 2
        assert e_t >= 0.99 * amp * lead  # the bound is the error, not a loose cap
        # the position alone is second order in the phase: A (1 - cos delta) ~ A delta^2/2
        assert np.max(np.abs(us[-1] - u0)) <= 1.01 * amp * lead**2 / 2
        errors_t.append(e_t)
        errors_half.append(e_half)
    for errors in (errors_t, errors_half):
        ratios = np.array(errors[:-1]) / np.array(errors[1:])
        assert np.all((3.9 < ratios) & (ratios < 4.1)), ratios


def test_chain_float32_matches_float64():
    """scene.run to T in both precisions.

    Tolerance: 64 steps of round-off at the coordinates (|r| <= 7), n eps32 |r|max =
    64 * 1.2e-7 * 7 = 5.3e-5 on u; v is w1 times that (it is the rate of u).
    """
    out = {}
    for precision in ("single", "double"):
        scene = nj.load(CHAIN, precision=precision)
        result = scene.run()
        f = scene.fields(result.state)
        assert f["u"].dtype == (np.float32 if precision == "single" else np.float64)
        out[precision] = (np.asarray(f["u"], np.float64), np.asarray(f["v"], np.float64))
        assert result.steps == 64
    (u32, v32), (u64, v64) = out["single"], out["double"]
    tol = 64 * np.finfo(np.float32).eps * 7
    w1 = 2 * np.sin(np.pi / 16)
    assert np.max(np.abs(u32 - u64)) < tol
    assert np.max(np.abs(v32 - v64)) < w1 * tol
    # and float64 is back at the start (Verlet's phase error only, see above)
    u0 = 0.05 * np.cos(np.pi * (np.arange(8) + 0.5) / 8)
    assert np.max(np.abs(u64 - u0)) < 1e-6


# --- 2-D scenes written to tmp_path ----------------------------------------------------------


def write_table(path, rows, fmt="%.17g"):
    np.savetxt(path, np.asarray(rows), fmt=fmt)
    return path.name


def scene_2d(
    folder,
    points,
    bonds,
    velocities,
    springs,
    *,
    boundary="periodic",
    box=4.0,
    lower=0.0,
    fields=(),
    equations=("move: r = r",),
    name="scene.yaml",
):
    """A 2-D scene in ``folder``: points, bonds and velocities written to files; ``springs``
    maps the other keys to a number (as text) or an array (written to a file)."""
    entries = [f"connectivity: {write_table(folder / 'bonds.txt', bonds, '%d')}"]
    for key, value in springs.items():
        if isinstance(value, str):
            entries.append(f"{key}: {value}")
        else:
            entries.append(f"{key}: {write_table(folder / f'{key}.txt', value)}")
    spring_block = "\n".join(f"          {e}" for e in entries)
    field_block = "\n".join(f"        - {f}" for f in fields)
    eq_block = "\n".join(f"      - {e}" for e in equations)
    text = f"""\
simulation:
  case:
    workspace:
      variables:
        - dt: 0.01
      particle_system:
        domain:
          cell_size: 1|1
          minimum: {lower}|{lower}
          maximum: {lower + box}|{lower + box}
          boundary: {boundary}|{boundary}
        grid:
          gid: 0
          file: {write_table(folder / "points.txt", points)}
        springs:
{spring_block}
      fields:
        - v: 0|0
          file: {write_table(folder / "velocities.txt", velocities)}
{field_block}
    equations:
{eq_block}
  parameter_space:
    simulated_time: 0.01
    print_interval: 0.01
"""
    (folder / name).write_text(text)
    return folder / name


def random_bonds(rng, n, count):
    """``count`` distinct unordered pairs of different ids in [0, n)."""
    pairs = set()
    while len(pairs) < count:
        i, j = rng.choice(n, 2, replace=False)
        if (j, i) not in pairs:
            pairs.add((int(i), int(j)))
    return np.array(sorted(pairs))


def minimum_image(d, box):
    return d - box * np.round(d / box)


def test_spring_force_matches_numpy_with_periodic_bond(tmp_path):
    """f = spring(v) (initial value and equation) against the formula, per bond:
    i gets k (d - L0) e + c ((v_j - v_i).e) e, j the opposite, e = (x_j - x_i)/d with the
    minimum image. Bond 0 crosses the periodic x boundary (plain distance 3.7, image 0.3)."""
    rng = np.random.default_rng(7)
    n, box = 10, 4.0
    x = rng.uniform(0, box, (n, 2))
    x[0], x[1] = (0.15, 1.0), (3.85, 1.2)  # 0.3 apart across x = 0
    bonds = np.vstack([[0, 1], random_bonds(rng, n, 14)])
    bonds = bonds[np.unique(np.sort(bonds, axis=1), axis=0, return_index=True)[1]]
    assert [0, 1] in bonds.tolist()
    b = len(bonds)
    vel = rng.normal(size=(n, 2))
    length = rng.uniform(0.5, 1.5, (b, 1))
    strength = rng.uniform(1, 5, (b, 1))
    damping = rng.uniform(0.1, 2, (b, 1))
    path = scene_2d(
        tmp_path,
        x,
        bonds,
        vel,
        {"initial_length": length, "strength": strength, "damping": damping},
        fields=("f: spring(v)", "g: 0|0"),
        equations=("force: g = spring(v)",),
    )
    scene = nj.load(path, precision="double")

    want = np.zeros((n, 2))
    for (i, j), l0, k, c in zip(bonds, length[:, 0], strength[:, 0], damping[:, 0]):
        rij = minimum_image(x[j] - x[i], box)
        d = np.linalg.norm(rij)
        e = rij / d
        force = k * (d - l0) * e + c * np.dot(vel[j] - vel[i], e) * e
        want[i] += force
        want[j] -= force
    rij0 = minimum_image(x[1] - x[0], box)
    assert np.linalg.norm(rij0) == pytest.approx(np.hypot(0.3, 0.2))

    f = np.asarray(scene.fields(scene.state)["f"])
    assert f.shape == (n, 2)
    np.testing.assert_allclose(f, want, rtol=0, atol=1e-13 * np.abs(want).max())
    g = np.asarray(scene.fields(scene.step(scene.params, scene.state))["g"])
    np.testing.assert_allclose(g, want, rtol=0, atol=1e-13 * np.abs(want).max())

    # without the minimum image bond 0 would be 3.7 long: a visibly different force
    plain = x[1] - x[0]
    wrong = strength[0, 0] * (np.linalg.norm(plain) - length[0, 0]) * plain / np.linalg.norm(plain)
    assert np.abs(wrong - minimum_image(plain, box)).max() > 0.1


def test_default_initial_length_is_the_starting_minimum_image_length(tmp_path):
    """No initial_length: every bond starts at rest, the periodic one too (f = 0 at rest)."""
    rng = np.random.default_rng(3)
    x = rng.uniform(0, 4, (6, 2))
    x[0], x[1] = (3.9, 2.0), (0.1, 2.1)
    bonds = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5], [5, 0]])
    path = scene_2d(
        tmp_path,
        x,
        bonds,
        np.zeros((6, 2)),
        {"strength": "3", "damping": "1"},
        fields=("f: 1|1",),
        equations=("force: f = spring(v)",),
    )
    scene = nj.load(path, precision="double")
    f = scene.fields(scene.step(scene.params, scene.state))["f"]
    np.testing.assert_allclose(np.asarray(f), 0, atol=1e-14)


def test_spring_in_an_initial_value_only(tmp_path):
    x = np.array([[1.0, 1.0], [2.5, 1.0]])
    path = scene_2d(
        tmp_path,
        x,
        np.array([[0, 1]]),
        np.zeros((2, 2)),
        {"initial_length": "1", "strength": "2", "damping": "0"},
        fields=("f: spring(v)",),
    )
    scene = nj.load(path, precision="double")
    want = np.array([[1.0, 0.0], [-1.0, 0.0]])  # k (d - L0) e = 2 * 0.5 on the first end
    np.testing.assert_allclose(np.asarray(scene.fields(scene.state)["f"]), want, atol=1e-14)


def test_random_network_conserves_momentum_with_damping(tmp_path):
    """200 velocity Verlet steps of a damped random network with unequal masses: sum m v
    stays at its start to 1e-12 (the forces of each bond cancel) while the kinetic energy
    changes (damping and springs act)."""
    rng = np.random.default_rng(11)
    n = 12
    x = rng.uniform(-3, 3, (n, 2))
    bonds = random_bonds(rng, n, 24)
    b = len(bonds)
    vel = rng.normal(scale=0.5, size=(n, 2))
    path = scene_2d(
        tmp_path,
        x,
        bonds,
        vel,
        {
            "initial_length": rng.uniform(0.5, 3, (b, 1)),
            "strength": rng.uniform(1, 4, (b, 1)),
            "damping": "0.5",
        },
        boundary="cutoff",
        box=100.0,
        lower=-50.0,
        fields=("m: 1 + id/4", "a: spring(v)/m"),
        equations=(
            "move: r = verlet_r(r, v, a, dt)",
            "force: a = spring(v)/m",
            "kick: v = verlet_v(v, a, dt)",
        ),
    )
    scene = nj.load(path, precision="double", overrides={"simulated_time": 2, "print_interval": 2})
    f0 = scene.fields(scene.state)
    m = np.asarray(f0["m"])[:, None]
    p0 = np.sum(m * np.asarray(f0["v"]), axis=0)
    forces = m * np.asarray(f0["a"])
    assert np.abs(forces).max() > 1  # the network starts stretched
    assert np.abs(forces.sum(axis=0)).max() < 1e-14 * np.abs(forces).sum()

    result = scene.run()
    assert result.steps == 200
    assert result.state.alive is None or bool(np.all(result.state.alive))
    f = scene.fields(result.state)
    v = np.asarray(f["v"])
    p = np.sum(m * v, axis=0)
    assert np.abs(p - p0).max() < 1e-12
    kinetic = lambda u: 0.5 * np.sum(m * u**2)  # noqa: E731
    assert abs(kinetic(v) - kinetic(vel)) > 0.1 * kinetic(vel)


# --- bad input --------------------------------------------------------------------------------


def chain_copy(tmp_path, bonds=None, springs=None, equations=None):
    """cases/spring_chain.yaml in tmp_path with its points, and optionally a replaced bonds
    file, springs section (YAML text) or force equation."""
    text = open(CHAIN).read()
    (tmp_path / "spring_chain_points.txt").write_text(open("cases/spring_chain_points.txt").read())
    (tmp_path / "spring_chain_bonds.txt").write_text(
        open("cases/spring_chain_bonds.txt").read() if bonds is None else bonds
    )
    if springs is not None:
        start = text.index("        springs:\n")
        end = text.index("      fields:\n")
        text = text[:start] + springs + text[end:]
    if equations is not None:
        text = text.replace("spring(v)/m", equations)
    (tmp_path / "spring_chain.yaml").write_text(text)
    return tmp_path / "spring_chain.yaml"


def load_error(path) -> str:
    with pytest.raises(NauticleError) as info:
        nj.load(path)
    assert isinstance(info.value, CaseError), type(info.value)
    return str(info.value)


def test_copied_chain_loads(tmp_path):
    nj.load(chain_copy(tmp_path))  # the helper itself is sound


def test_connectivity_id_out_of_range(tmp_path):
    message = load_error(chain_copy(tmp_path, bonds="0 1\n1 2\n2 8\n"))
    assert "bond 2 of 'spring_chain_bonds.txt' joins 2 and 8" in message
    assert "[0, 8)" in message


def test_negative_connectivity_id(tmp_path):
    message = load_error(chain_copy(tmp_path, bonds="0 1\n-1 2\n"))
    assert "bond 1" in message and "joins -1 and 2" in message


def test_bond_joining_a_particle_to_itself(tmp_path):
    message = load_error(chain_copy(tmp_path, bonds="0 1\n3 3\n"))
    assert "bond 1 of 'spring_chain_bonds.txt' joins 3 and 3" in message
    assert "different" in message


def test_strength_file_with_wrong_row_count(tmp_path):
    (tmp_path / "k.txt").write_text("1\n1\n1\n")
    springs = (
        "        springs:\n"
        "          connectivity: spring_chain_bonds.txt\n"
        "          strength: k.txt\n"
        "          damping: 0\n"
    )
    message = load_error(chain_copy(tmp_path, springs=springs))
    assert "strength file 'k.txt' has 3 rows" in message
    assert "the connectivity has 7 bonds" in message


def test_spring_without_springs_section(tmp_path):
    message = load_error(chain_copy(tmp_path, springs=""))
    assert "spring acts on bonded pairs, but the scene declares none" in message
    assert "particle_system.springs" in message  # the hint


def test_springs_without_connectivity(tmp_path):
    springs = "        springs:\n          strength: 1\n          damping: 0\n"
    message = load_error(chain_copy(tmp_path, springs=springs))
    assert "springs need 'connectivity'" in message
    assert "particle_system.springs" in message  # the YAML path


def test_springs_without_strength(tmp_path):
    springs = (
        "        springs:\n          connectivity: spring_chain_bonds.txt\n          damping: 0\n"
    )
    message = load_error(chain_copy(tmp_path, springs=springs))
    assert "springs need 'strength'" in message


def test_springs_values_may_be_expressions_of_constants(tmp_path):
    """strength: 2*K uses the constant K (evaluated before the run); the chain's initial
    acceleration -w1^2 u then doubles."""
    springs = (
        "        springs:\n"
        "          connectivity: spring_chain_bonds.txt\n"
        "          initial_length: 2 - 1\n"
        "          strength: 2*K\n"
        "          damping: 0*K\n"
    )
    scene = nj.load(chain_copy(tmp_path, springs=springs), precision="double")
    f = scene.fields(scene.state)
    w1 = float(scene.evaluate_global("w1", scene.state))  # still sqrt(K/m) based
    np.testing.assert_allclose(
        np.asarray(f["a"]), -2 * w1**2 * np.asarray(f["u"]), rtol=1e-12, atol=1e-16
    )


def test_springs_value_neither_number_expression_nor_file(tmp_path):
    springs = (
        "        springs:\n"
        "          connectivity: spring_chain_bonds.txt\n"
        "          strength: k values.txt\n"
        "          damping: 0\n"
    )
    message = load_error(chain_copy(tmp_path, springs=springs))
    assert "'k values.txt' is neither a number, an expression of constants nor an" in message
    assert "particle_system.springs.strength" in message


def test_spring_evaluated_in_a_scene_without_bonds():
    from sfl.errors import SFLError

    scene = nj.load("cases/kepler_two_body.yaml")
    with pytest.raises(SFLError, match="acts on bonded pairs, but the scene declares none"):
        scene.evaluate_global("spring(v)", scene.state)


def test_a_bond_ends_with_its_particle_even_when_a_new_one_takes_the_slot(tmp_path):
    """Particle 1 leaves through a sink and an emitted particle takes its slot: the bond
    (0, 1) belonged to the old particle and pulls no more (bonds follow ids, not slots)."""
    x = np.array([[1.0, 1.0], [2.5, 1.0], [1.0, 3.0]])
    path = scene_2d(
        tmp_path,
        x,
        np.array([[0, 1], [0, 2]]),
        np.zeros((3, 2)),
        {"initial_length": "1", "strength": "2", "damping": "0"},
        fields=("f: 0|0",),
        equations=("force: f = spring(v)",),
    )
    text = path.read_text().replace(
        "  parameter_space:\n",
        "  sink:\n    condition: eq(id, 1)\n"
        "  emitter:\n    condition: eq(numparticles, 2)\n"
        "    grid: {gid: 0, gpos: 2|0.5, gsize: 1|1, gip_dist: 1|1}\n"
        "  parameter_space:\n",
    )
    path.write_text(text)
    scene = nj.load(path, precision="double")
    state = scene.step(scene.params, scene.state)
    f = scene.fields(state)
    ids = np.asarray(f["id"])
    assert int(np.asarray(state.alive).sum()) == 3 and ids[1] == 3  # a new particle in slot 1
    # only the bond (0, 2): length 2, rest length 1, k = 2 -> force 2 along +y on particle 0
    np.testing.assert_allclose(np.asarray(f["f"])[0], [0.0, 2.0], atol=1e-14)
    np.testing.assert_allclose(np.asarray(f["f"])[1], [0.0, 0.0], atol=1e-14)


def test_vtk_frames_draw_the_living_bonds_as_lines(tmp_path):
    """Each VTK frame holds the bonds as line cells with their data (features §6.1); a bond
    whose particle left is no longer drawn, and the lines index the living particles."""
    import meshio

    scene = nj.load(CHAIN, overrides={"simulated_time": "T1/8", "print_interval": "T1/8"})
    scene.run(tmp_path / "chain")
    mesh = meshio.read(str(tmp_path / "chain" / "step_0001.vtk"))
    lines = next(c.data for c in mesh.cells if c.type == "line")
    np.testing.assert_array_equal(lines, np.stack([np.arange(7), np.arange(1, 8)], axis=1))
    block = [c.type for c in mesh.cells].index("line")
    np.testing.assert_array_equal(mesh.cell_data["strength"][block], np.ones(7))
    np.testing.assert_array_equal(mesh.cell_data["initial_length"][block], np.ones(7))
    np.testing.assert_array_equal(mesh.cell_data["line_id"][block], np.arange(7))

    text = (
        open(CHAIN)
        .read()
        .replace("  parameter_space:\n", "  sink:\n    condition: eq(id, 0)\n  parameter_space:\n")
    )
    (tmp_path / "spring_chain_points.txt").write_text(open("cases/spring_chain_points.txt").read())
    (tmp_path / "spring_chain_bonds.txt").write_text(open("cases/spring_chain_bonds.txt").read())
    path = tmp_path / "sunk.yaml"
    path.write_text(text)
    sunk = nj.load(path, overrides={"simulated_time": "T1/8", "print_interval": "T1/8"})
    sunk.run(tmp_path / "sunk")
    mesh = meshio.read(str(tmp_path / "sunk" / "step_0001.vtk"))
    assert len(mesh.points) == 7  # particle 0 is gone
    lines = next(c.data for c in mesh.cells if c.type == "line")
    # bonds 1-2 ... 6-7 remain; living particles 1..7 are vertices 0..6
    np.testing.assert_array_equal(lines, np.stack([np.arange(6), np.arange(1, 7)], axis=1))
