"""Where the wind's work and torque go in a square-lake run (cases/swe_lake.yaml): a diagnostic.

Runs a copy of the scene whose momentum equation is split into four printed fields, the
pressure term ``ap`` (-g times the surface-gradient sums), the Manning friction ``af``, the
wind ``aw`` and the artificial diffusion ``ad`` (their sum is the scene's ``a``; the trajectory
is the scene's), then reports

* the power of each term per unit water volume, sum m v.a / sum m, per 2-h window: in a
  steady state the wind's input is taken out by the friction and the diffusion;
* the circulation of each term's time-mean (gridded over the last ``--average`` seconds, as
  ``nauticle flowfield`` does) around square loops centred on the lake: the wind's torque
  on the water and what opposes it. The pressure term is the gradient of a scalar in the
  continuum, g grad(b + z), and has no circulation; the circulation it has here is the
  discretisation's: the particles' central pair forces carry a shear stress when their
  arrangement is anisotropic (the "crystallic" layout of dissertation section 5.3).

    python benchmarks/validation/lake_budget.py [--dx 100] [--hours 25] [--set NAME=VALUE ...]
"""

from __future__ import annotations

import argparse
import json
import re
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "cases" / "swe_lake.yaml"


def split_scene(text: str) -> str:
    """The scene text with the acceleration split into printed ap, af, aw, ad."""
    line = next(ln for ln in text.splitlines() if ln.strip().startswith("- acceleration:"))
    rhs = line.split("a = ", 1)[1]
    # the scene's acceleration: pressure - friction + wind + diffusion, in this order
    m = re.match(
        r"(?P<p>-g\*.*?) - (?P<f>nman\^2\*g\*magnitude\(v\)\*v/b\^\(4/3\)) \+ "
        r"(?P<w>kv\*W\*min\(T/tramp, 1\)\*\(wx\|wy\)/b) \+ (?P<d>.*)$",
        rhs,
    )
    if m is None:
        raise SystemExit(f"cannot split the acceleration: {rhs}")
    indent = line[: len(line) - len(line.lstrip())]
    new = "\n".join(
        [
            f"{indent}- a_p: ap = {m['p']}",
            f"{indent}- a_f: af = -{m['f']}",
            f"{indent}- a_w: aw = {m['w']}",
            f"{indent}- a_d: ad = {m['d']}",
            f"{indent}- acceleration: a = ap + af + aw + ad",
        ]
    )
    text = text.replace(line, new)
    field = next(ln for ln in text.splitlines() if ln.strip() == "- a: 0|0")
    pad = field[: len(field) - len(field.lstrip())]
    extra = "".join(f"\n{pad}- {n}: 0|0" for n in ("ap", "af", "aw", "ad"))
    return text.replace(
        field + "\n" + pad + "  print: false", field + "\n" + pad + "  print: false" + extra
    )


def budget(folder: Path, average: float = 7200.0, lx: float = 2000.0) -> dict:
    import h5py

    from nauticle_jax import flowfield as ffm

    with h5py.File(folder / "scene.h5", "r") as f:
        fields = f["frames/fields"]
        t = np.asarray(f["frames/time"][...])
        data = {n: np.asarray(fields[n][...]) for n in ("r", "v", "m", "ap", "af", "aw", "ad")}
    m, v = data["m"], data["v"]
    power = {
        n: np.sum(m * np.sum(v * data[n], axis=2), axis=1) / m.sum(1)
        for n in ("aw", "af", "ap", "ad")
    }
    ke = np.sum(m * 0.5 * np.sum(v**2, axis=2), axis=1) / m.sum(1)
    windows = []
    for end in np.arange(t[-1], 0, -average)[::-1]:
        sel = (t > end - average + 1e-6) & (t <= end + 1e-6)
        windows.append(
            {"t_end_h": end / 3600, "ke": float(ke[sel].mean())}
            | {f"P_{n}": float(power[n][sel].mean()) for n in power}
        )
    sel = np.nonzero(t >= t[-1] - average + 1e-6)[0]
    n = 40
    step = lx / n
    x = (np.arange(n) + 0.5) * step
    spacing = float(np.sqrt(lx * lx / data["r"].shape[1]))
    names = ("v", "aw", "af", "ap", "ad")
    mean = {k: 0.0 for k in names}
    for k in sel:
        vals = np.concatenate([data[nm][k] for nm in names], axis=1)
        g, _ = ffm.interpolate(data["r"][k], vals, x, x, 2.5 * spacing, spacing)
        for i, nm in enumerate(names):
            mean[nm] = mean[nm] + g[..., 2 * i : 2 * i + 2] / len(sel)

    def circulation(a: np.ndarray, i0: int, i1: int) -> float:
        s = (
            a[i0, i0:i1, 0].sum()
            + a[i0:i1, i1, 1].sum()
            - a[i1, i0 + 1 : i1 + 1, 0].sum()
            - a[i0 + 1 : i1 + 1, i0, 1].sum()
        )
        return float(s * step)

    loops = []
    for hw in (6, 10, 14, 17):
        i0, i1 = n // 2 - hw, n // 2 + hw
        loops.append(
            {"half_width": hw * step} | {nm: circulation(mean[nm], i0, i1) for nm in names}
        )
    return {"windows": windows, "loops": loops}


def main() -> None:
    import nauticle_jax as nj

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=100.0)
    ap.add_argument("--hours", type=float, default=25.0)
    ap.add_argument("--case", default="1b", choices=["1a", "1b", "1c"])
    ap.add_argument("--average", type=float, default=7200.0)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--work", type=Path, default=Path("/tmp/nauticle_lake_budget"))
    args = ap.parse_args()
    ab, bb = {"1a": (0, 1), "1b": (1, 1), "1c": (1, 2)}[args.case]
    over = {"dx": args.dx, "ab": ab, "bb": bb, "simulated_time": args.hours * 3600}
    over |= {"print_interval": 900.0}
    for item in args.set:
        k, v = item.split("=", 1)
        over[k] = v
    args.work.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", suffix=".yaml", dir=args.work, delete=False) as fh:
        fh.write(split_scene(SCENE.read_text()))
    scene = nj.load(fh.name, overrides=over, precision="double")
    folder = args.work / f"{args.case}_dx{args.dx:g}"
    scene.run(folder, vtk=False)
    out = budget(folder, args.average, float(over.get("Lx", 2000.0)))
    print(json.dumps({"overrides": {k: str(v) for k, v in over.items()}} | out, indent=1))


if __name__ == "__main__":
    main()
