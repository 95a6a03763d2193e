"""The command line's persistent compilation cache (nauticle_jax.compilation_cache).

Where it goes (``NAUTICLE_JAX_CACHE``, the XDG default, off), that a second command of the
same scene compiles nothing new (every program read back from the cache), and that a cache
directory the user gave JAX itself is left alone.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from nauticle_jax import compilation_cache

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "cases" / "taylor_green_coarse.yaml"


@pytest.mark.parametrize("value", ["off", "0", "no", "false", "", " OFF "])
def test_off_values_switch_the_cache_off(value):
    assert compilation_cache.cache_dir({"NAUTICLE_JAX_CACHE": value}) is None


def test_directory_from_the_environment_or_the_xdg_default(tmp_path):
    env = {"NAUTICLE_JAX_CACHE": str(tmp_path / "c")}
    assert compilation_cache.cache_dir(env) == tmp_path / "c"
    xdg = {"XDG_CACHE_HOME": str(tmp_path)}
    assert compilation_cache.cache_dir(xdg) == tmp_path / "nauticle-jax" / "xla"
    assert compilation_cache.cache_dir({}) == Path.home() / ".cache" / "nauticle-jax" / "xla"


def _nauticle(*args: str, env: dict) -> subprocess.CompletedProcess:
    full = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION")}
    full.update(env)
    return subprocess.run(
        [sys.executable, "-m", "nauticle_jax.cli", *args],
        capture_output=True,
        text=True,
        env=full,
        timeout=300,
    )


def _entries(path: Path) -> set[str]:
    return {p.name for p in path.iterdir()} if path.exists() else set()


def test_a_second_check_compiles_nothing_new(tmp_path):
    cache = tmp_path / "cache"
    first = _nauticle("check", str(SCENE), env={"NAUTICLE_JAX_CACHE": str(cache)})
    assert first.returncode == 0, first.stderr
    after_first = _entries(cache)
    assert len(after_first) > 10  # the scene's loading compiles dozens of programs
    assert compilation_cache.PARSER_FILE in after_first  # the SFL parser's tables
    second = _nauticle("check", str(SCENE), env={"NAUTICLE_JAX_CACHE": str(cache)})
    assert second.returncode == 0, second.stderr
    assert _entries(cache) == after_first


def test_off_writes_nothing_and_a_users_own_jax_cache_is_kept(tmp_path):
    off = _nauticle("check", str(SCENE), env={"NAUTICLE_JAX_CACHE": "off", "HOME": str(tmp_path)})
    assert off.returncode == 0, off.stderr
    assert not (tmp_path / ".cache").exists()
    own = tmp_path / "own"
    res = _nauticle(
        "check",
        str(SCENE),
        env={"NAUTICLE_JAX_CACHE": str(tmp_path / "ours"), "JAX_COMPILATION_CACHE_DIR": str(own)},
    )
    assert res.returncode == 0, res.stderr
    assert not (tmp_path / "ours").exists()  # JAX's own setting (and thresholds) win
