"""Sweeps: the vmapped program equals one-by-one runs; sharding equals no sharding."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import nauticle_jax as nj
from nauticle_jax.cli import main

SCENE = "cases/kuramoto_q046.yaml"
SHORT = {"simulated_time": 30, "print_interval": 10, "t_avg": 20.05}


@pytest.fixture(scope="module")
def short_scene():
    return nj.load(SCENE, overrides=SHORT)


def test_vmapped_sweep_equals_runs_one_by_one(short_scene):
    grid = {"K": [3.0, 9.0], "ic": [1, 2]}
    result = nj.sweep(short_scene, grid, outputs=["Rbar", "R", "theta"])
    for (k, ic), rbar, theta in zip(result.values, result.outputs["Rbar"], result.outputs["theta"]):
        single = nj.load(SCENE, overrides={**SHORT, "K": k, "ic": ic})
        state = single.run().state
        np.testing.assert_allclose(rbar, float(state.variables["Rbar"]), rtol=1e-12)
        np.testing.assert_allclose(theta, np.asarray(state.fields["theta"]), rtol=1e-12, atol=1e-12)
    assert result.history["R"].shape == (3, 4)  # 3 frames x 4 runs
    assert not result.diverged.any()


def test_chunked_sweep_equals_one_chunk(short_scene):
    grid = {"K": [1.0, 5.0, 9.0]}
    whole = nj.sweep(short_scene, grid, outputs=["Rbar"])
    pieces = nj.sweep(short_scene, grid, outputs=["Rbar"], chunk=2)
    assert pieces.chunks == 2
    np.testing.assert_allclose(whole.outputs["Rbar"], pieces.outputs["Rbar"], rtol=1e-13)


def test_sharded_sweep_equals_unsharded(tmp_path):
    code = f"""
import json, jax, numpy as np, nauticle_jax as nj
assert len(jax.devices()) == 2
scene = nj.load({SCENE!r}, overrides={SHORT!r})
grid = {{"K": [2.0, 6.0, 10.0], "ic": [1, 2]}}
a = nj.sweep(scene, grid, outputs=["Rbar"])
b = nj.sweep(scene, grid, outputs=["Rbar"], devices=jax.devices()[:1])
print(json.dumps({{"sharded": a.outputs["Rbar"].tolist(), "single": b.outputs["Rbar"].tolist(),
                  "devices": a.devices}}))
"""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600
    )
    assert out.returncode == 0, out.stderr[-2000:]
    data = json.loads(out.stdout.strip().splitlines()[-1])
    assert data["devices"] == 2
    np.testing.assert_allclose(data["sharded"], data["single"], rtol=1e-12)


def test_static_constants_cannot_be_swept(short_scene):
    with pytest.raises(nj.StaticParameterError, match="cannot be swept"):
        nj.sweep(short_scene, {"Delta": [0.5, 0.6]})
    with pytest.raises(nj.CaseError, match="did you mean 'K'"):
        nj.sweep(short_scene, {"k": [1.0]})


def test_sweep_command_writes_table_and_plot(tmp_path, capsys):
    code = main(
        [
            "sweep",
            SCENE,
            "--set",
            "simulated_time=20",
            "--set",
            "print_interval=10",
            "--set",
            "t_avg=10.05",
            "--param",
            "K=2:10:3",
            "--param",
            "ic=1,2",
            "--output",
            "Rbar",
            "-o",
            str(tmp_path),
        ]
    )
    assert code == 0
    rows = np.loadtxt(tmp_path / "sweep.csv", delimiter=",", skiprows=1)
    assert rows.shape == (6, 3)
    np.testing.assert_array_equal(rows[:, 0], [2, 2, 6, 6, 10, 10])
    assert (tmp_path / "sweep.png").stat().st_size > 1000
    assert (tmp_path / "sweep.h5").is_file()
    assert "6 runs" in capsys.readouterr().out
