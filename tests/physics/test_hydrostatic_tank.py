"""A tank at rest stays at rest: the dam-break scene's walls, pressure and gauges (issue 12).

``cases/dam_break.yaml`` with ``A = Lt`` fills the whole tank (1.61 m x H = 0.3 m) at rest,
with the hydrostatic initial density. Exact: p = rho0 g (H - y), v = 0, the free surface at
y = H. Gates, at H/dx = 10 for 0.5 s (about 2.7 acoustic periods of the column, 1,500 steps):
the four wall sensors (probe() at the downstream wall face, 3-80 mm) within 4 % of rho0 g H of
the exact pressure at every frame (measured: 2.8 % at 3 mm, 2.1 % at 80 mm; 1 % at H/dx = 20);
the largest fluid speed below 2 % of sqrt(g H) at every frame (measured: 0.97 % after 0.1 s,
the settling of the lattice's surface layer) and decaying (the last frame's below the first's;
measured 0.40 %); the four water-level gauges (highest fluid particle + dx/2) within one
particle spacing of H (measured: 0.01 dx). Float64 and float32 agree to 1e-5 in all of these.
"""

from pathlib import Path

import numpy as np
import pytest

import nauticle_jax as nj

SCENE = Path(__file__).resolve().parents[2] / "cases" / "dam_break.yaml"
G, H, RHO0 = 9.81, 0.3, 1000.0
SENSOR_Y = (0.003, 0.015, 0.03, 0.08)
NH = 10


@pytest.fixture(scope="module", params=["double", "single"])
def tank(request):
    scene = nj.load(
        SCENE,
        overrides={"A": "Lt", "nH": NH, "simulated_time": 0.5, "print_interval": 0.1},
        precision=request.param,
    )
    speeds = []

    def on_frame(info):
        f = scene.fields(info.state)
        fluid = np.asarray(f["fl"]) > 0.5
        speeds.append(float(np.max(np.linalg.norm(np.asarray(f["v"])[fluid], axis=1))))

    result = scene.run(None, vtk=False, hdf5=False, progress=on_frame)
    levels = np.vstack([np.asarray(r) for frame in result.series for r in frame[0]])
    sensors = np.vstack([np.asarray(r) for frame in result.series for r in frame[1]])
    return levels, sensors, np.array(speeds)


def test_wall_pressure_is_hydrostatic(tank):
    _, sensors, _ = tank
    exact = np.array([RHO0 * G * (H - y) for y in SENSOR_Y])
    error = np.abs(sensors[:, 1:5] - exact) / (RHO0 * G * H)
    assert error.max() < 0.04, error.max(axis=0)


def test_no_spurious_velocity(tank):
    _, _, speeds = tank
    scale = np.sqrt(G * H)
    assert speeds.max() < 0.02 * scale, speeds
    assert speeds[-1] < speeds[0], speeds


def test_surface_gauges_find_the_flat_surface(tank):
    levels, _, _ = tank
    dx = H / NH
    assert np.abs(levels[:, 1:5] - H).max() < dx
    # the surge-front output: the rightmost fluid particle + dx/2 is the downstream wall face
    assert np.abs(levels[:, 5] - 1.61).max() < dx
