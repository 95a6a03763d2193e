"""The language layer imports nothing of the operators or the engine (DESIGN "Layout")."""

import ast
import subprocess
import sys
from pathlib import Path

SFL = Path(__file__).resolve().parents[2] / "sfl"
FORBIDDEN = ("operators", "nauticle_jax")


def _imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module)
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "import_module":
            out |= {a.value for a in node.args if isinstance(a, ast.Constant)}
    return out


def test_sfl_sources_import_no_operator_or_engine_module():
    bad = {}
    for path in sorted(SFL.glob("*.py")):
        hits = {m for m in _imported_modules(path) if m.split(".")[0] in FORBIDDEN}
        if hits:
            bad[path.name] = sorted(hits)
    assert not bad, f"sfl/ imports from operators/ or nauticle_jax/: {bad}"


def test_importing_sfl_loads_neither_package():
    code = (
        "import sys, sfl; sfl.parse('a + sin(b)'); "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in "
        f"{FORBIDDEN!r}))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=SFL.parent
    )
    assert out.stdout.strip() == "[]"


def test_sfl_evaluate_without_a_vocabulary_says_what_to_do():
    code = "import sfl\ntry:\n    sfl.evaluate('1 + 1')\nexcept LookupError as e:\n    print(e)\n"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=SFL.parent
    )
    assert "import operators" in out.stdout
