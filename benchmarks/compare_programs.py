"""Are two commits' compiled Taylor-Green frames the same program?

Compiles the frame of ``cases/taylor_green.yaml`` (the frame function the run loop uses)
with the code of ``--base`` (a temporary git worktree) and of this tree, strips what does not
change the computation (source locations, stack frames, instruction names) and compares the
optimised XLA programs line by line (as multisets). Identical programs run at the same speed
by construction, which settles "is it slower?" without timing noise. Saves
benchmarks/results/compare_programs.json.

    python benchmarks/compare_programs.py --base 45437b1 [--n 50] [--precision single double]
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import save, short_rev, worktree

ROOT = Path(__file__).resolve().parents[1]

COMPILE = """
import sys
import jax, jax.numpy as jnp
import nauticle_jax as nj
from nauticle_jax.frames import FrameRunner, fixed_steps
scene_file, n, precision, out = sys.argv[1:5]
scene = nj.load(scene_file, precision=precision, overrides={"dx": f"L/{n}"})
frame = FrameRunner(scene.program)
if scene.plan.dt_mode == "fixed":
    dts = jnp.asarray(fixed_steps(0.0, 0.01, scene.plan.dt), scene.program.dtype)
    lowered = jax.jit(frame._frame_fixed).lower(scene.params, scene.state, dts,
                                                 jnp.ones(dts.shape, bool), 0.01)
else:  # the validated scene's dt follows a CFL rule: a while-loop frame
    lowered = jax.jit(frame._frame_variable).lower(scene.params, scene.state, 0.01,
                                                    jnp.zeros(256))
open(out, "w").write(lowered.compile().as_text())
"""


def program(tree: Path, n: int, precision: str) -> collections.Counter:
    """The optimised XLA program of the frame with ``tree``'s code, as a multiset of lines."""
    with tempfile.NamedTemporaryFile(suffix=".hlo", delete=False) as fh:
        out = fh.name
    scene = str(ROOT / "cases" / "taylor_green.yaml")
    env = dict(os.environ, PYTHONPATH=str(tree))
    subprocess.run(
        [sys.executable, "-c", COMPILE, scene, str(n), precision, out],
        cwd=tree,
        env=env,
        check=True,
        capture_output=True,
    )
    text = Path(out).read_text()
    Path(out).unlink()
    lines = text.splitlines()  # drop the header and the stack-frame tables before the code
    start = next(i for i, line in enumerate(lines) if line.startswith(("%", "ENTRY")))
    text = "\n".join(lines[start:])
    text = re.sub(r",?\s*metadata=\{[^}]*\}", "", text)
    text = re.sub(r",?\s*stack_frame_id=\d+", "", text)
    text = re.sub(r"%[A-Za-z_.0-9-]+", "%x", text)  # instruction names
    return collections.Counter(line.strip() for line in text.splitlines() if line.strip())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="HEAD~1")
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--precision", nargs="+", default=["single", "double"])
    args = ap.parse_args()
    base_rev, head_rev = short_rev(args.base), short_rev("HEAD")
    rows = []
    with worktree(base_rev) as base:
        for precision in args.precision:
            a, b = program(base, args.n, precision), program(ROOT, args.n, precision)
            differing = sum(((a - b) + (b - a)).values())
            rows.append(
                {
                    "precision": precision,
                    "L/dx": args.n,
                    "base_lines": sum(a.values()),
                    "head_lines": sum(b.values()),
                    "differing_lines": differing,
                }
            )
            verdict = "identical" if differing == 0 else f"{differing} lines differ"
            print(
                f"L/dx={args.n} {precision:>6}: base {base_rev} {sum(a.values())} lines, "
                f"head {head_rev} + working tree {sum(b.values())} lines: {verdict}"
            )
    print(f"saved {save('compare_programs', {'base': base_rev, 'head': head_rev, 'rows': rows})}")


if __name__ == "__main__":
    main()
