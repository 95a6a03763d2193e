"""The stability advisor (nauticle_jax.stability, ``nauticle plan``, the warning of ``nauticle run``).

Limits against numbers computed by hand from the scene's constants: the acoustic limit
0.25 (R/2)/c of the Taylor-Green scene (c = 20 from its linear equation of state; with a Tait
equation p = B((rho/rho0)^7 - 1), B = rho0 c0^2/7, the sound speed at rest is c0 again), the
diffusion limit 0.125 (R/2)^2/nu, and the growth test against the exact amplification factor
of velocity Verlet for a harmonic oscillator, |lambda| = |1 - q/2 - sqrt((1 - q/2)^2 - 1)| with
q = (omega dt)^2 (4 at omega dt = 2.5; 1 for omega dt < 2).
"""

import math
from pathlib import Path

import pytest

import nauticle_jax as nj
from nauticle_jax import stability
from nauticle_jax.cli import main

TGV = Path(__file__).resolve().parents[2] / "cases" / "taylor_green.yaml"


def tgv(tmp_path, dx="L/20", dt=None, eos=None, nu=None) -> Path:
    text = TGV.read_text().replace("- dx: L/100", f"- dx: {dx}")
    if dt is not None:
        text = text.replace("- dt: 0.0001", f"- dt: {dt}")
        text = "\n".join(line for line in text.splitlines() if "new_dt:" not in line) + "\n"
    if eos is not None:
        text = text.replace("EOS0: p=c^2*(rho-rho0)+1000", f"EOS0: p={eos}")
    if nu is not None:
        text = text.replace("- nu: 0.005", f"- nu: {nu}")
    path = tmp_path / "tgv.yaml"
    path.write_text(text)
    return path


def support(scene) -> float:
    return float(scene.setup.constant_values["csize"])


def by_kind(limits, kind):
    found = [lim for lim in limits if lim.kind == kind]
    assert len(found) == 1, limits
    return found[0]


def test_acoustic_and_diffusion_limits_of_the_taylor_green_scene(tmp_path):
    scene = nj.load(tgv(tmp_path, dt=0.01))
    limits = stability.estimate(scene)
    h = support(scene) / 2
    assert by_kind(limits, "acoustic").dt_max == pytest.approx(0.25 * h / 20, rel=1e-12)
    assert by_kind(limits, "diffusion").dt_max == pytest.approx(0.125 * h * h / 0.005, rel=1e-12)
    (warning,) = stability.advice(scene, limits)
    ratio = 0.01 / (0.25 * h / 20)
    assert f"{ratio:.3g} times the acoustic limit" in warning and "'EOS0'" in warning


def test_tait_equation_of_state_gives_its_sound_speed(tmp_path):
    scene = nj.load(tgv(tmp_path, eos="rho0*c^2/7*((rho/rho0)^7 - 1)"))
    h = support(scene) / 2
    limit = by_kind(stability.estimate(scene), "acoustic")
    assert limit.dt_max == pytest.approx(0.25 * h / 20, rel=1e-9)


def test_diffusion_limit_scales_with_the_coefficient(tmp_path):
    base = by_kind(stability.estimate(nj.load(tgv(tmp_path))), "diffusion").dt_max
    stiff = by_kind(stability.estimate(nj.load(tgv(tmp_path, nu=0.5))), "diffusion").dt_max
    assert stiff == pytest.approx(base / 100, rel=1e-12)


def test_the_validated_scene_gets_no_warning(tmp_path):
    scene = nj.load(tgv(tmp_path, dx="L/50"))
    assert stability.advice(scene, stability.estimate(scene, with_step=True)) == []


OSCILLATOR = """\
simulation:
  case:
    workspace:
      constants:
        - w: {w}
      variables:
        - dt: {dt}
      particle_system:
        domain:
          cell_size: 1
          minimum: 0
          maximum: 4
          boundary: cutoff
        grid:
          gpos: 0
          gsize: 4
          gip_dist: 1
      fields:
        - x: 1 + id/4
        - v: 0
        - a: -w^2*(1 + id/4)
    equations:
      - move: x = verlet_r(x, v, a, dt)
      - force: a = -w^2*x
      - kick: v = verlet_v(v, a, dt)
  parameter_space:
    simulated_time: 1
    print_interval: 1
"""


def verlet_amplification(w_dt: float) -> float:
    half = 1 - w_dt**2 / 2
    if abs(half) <= 1:
        return 1.0
    return abs(half) + math.sqrt(half * half - 1)


@pytest.mark.parametrize("w_dt", [2.5, 3.0])
def test_growth_of_an_unstable_verlet_oscillator_is_its_amplification_factor(tmp_path, w_dt):
    path = tmp_path / "osc.yaml"
    path.write_text(OSCILLATOR.format(w=2.0, dt=w_dt / 2.0))
    limit = stability.growth(nj.load(path), steps=40)
    g = float(limit.detail.split("x")[1].split()[0])
    assert g == pytest.approx(verlet_amplification(w_dt), rel=0.02)
    assert limit.dt_max == pytest.approx(w_dt / 2.0)  # flagged: the scene's own dt


def test_growth_of_a_stable_oscillator_stays_near_one(tmp_path):
    path = tmp_path / "osc.yaml"
    path.write_text(OSCILLATOR.format(w=2.0, dt=0.5))  # omega dt = 1
    limit = stability.growth(nj.load(path), steps=40)
    assert limit.dt_max == math.inf
    assert float(limit.detail.split("x")[1].split()[0]) < 1.1


def test_plan_prints_the_limits_and_run_warns(tmp_path, capsys):
    path = tgv(tmp_path, dt=0.01)
    assert main(["plan", str(path)]) == 0
    out = capsys.readouterr().out
    assert "stability, acoustic: dt <= 0.001042" in out and "WARNING: dt = 0.01" in out
    code = main(["run", str(path), "-o", str(tmp_path / "out"), "-q", "--no-vtk",
                 "--set", "simulated_time=0.01"])  # fmt: skip
    assert code == 0
    err = capsys.readouterr().err
    assert "warning: dt = 0.01 is 9.6 times the acoustic limit" in err
