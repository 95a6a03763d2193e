"""Wind-driven currents in shallow lakes (SWE-SPH): cases/swe_lake.yaml and its variants.

The dissertation's sections 5.2-5.3 (eq. 5.4-5.9, table 5.1, figures 5.3-5.4) and
../shared/reference/validation.md section 5. Every case runs the one scene with ``--set``
overrides; each run's folder (scene.h5) goes under ``--work`` (outside git), and
:mod:`nauticle_jax.flowfield` (the ``nauticle flowfield`` command) grids its flow:

* ``rest``: lake 1b (bed sloping 2 -> 3 m) without wind: the lake at rest must stay at rest
  (well balanced); the largest particle speed over the run;
* ``channel``: a narrow closed channel (Lx = 2 km, 8 particles across, flat 2 m bed) under the
  constant wind: the surface set-up slope (least squares of b + z against x over all
  particles, averaged over the frames of the last ``--average`` seconds) against
  tau/(rho g h) = k_v |w|^2 / (g h) (validation.md section 5); the set-up across y must be
  zero;
* ``1a``, ``1b``, ``1c``: the square lakes, 2 km x 2 km, run to ``--hours`` and the velocity
  time-averaged over the last ``--average`` seconds (the dissertation: 25 h, last 2 h); gyres
  counted by the flowfield rule (connected regions of one sign of the streamfunction with
  |psi| >= 0.2 max|psi|, >= 2 % of the area, peak speed >= 1e-3 m/s); 1a must have none
  (max speed below 5e-3 m/s), 1b one, 1c two of opposite senses;
* ``ellipse``: cases/swe_ellipse.yaml (R1 = 1.4 km, R2 = 2.5 km, wind along the major axis,
  frozen shore particles), the same run length and average, gridded over the water
  particles only (``--mask fl``): two gyres of opposite senses.

Reference: for 1a, 1b, 1c the same equations are solved by finite differences
(benchmarks/validation/lake_fd.py: C grid, 50 m, the same bed, wind ramp, Manning term and
free-slip walls) with an eddy viscosity of 1 m^2/s (nearly inviscid) and with the shear
viscosity of the SPH's artificial diffusion, alpha c H/16; 1b and 1c must reach at least half
of the latter's largest mean speed (at eta = 2 they reached a fifth: issue 13, the header of
cases/swe_lake.yaml). Skipped with ``--fast`` or ``--no-reference``.

Steady state: the volume-weighted mean kinetic energy per frame is recorded; the script
reports its relative change between the last two averaging windows.
Mass: the volumes m are never assigned (sum m and every m bitwise equal at start and end).

Writes ``<out>/lakes.json`` (numbers, commands, machine, a ``summary`` for ``nauticle
report``), ``lakes.csv`` and the figures ``lakes_<case>.png`` (flowfield: bed + arrows,
vorticity + streamlines + gyre centres) and ``lakes_channel.png`` (the set-up profile);
``--name NAME`` puts NAME in place of ``lakes`` in every file name.

    python benchmarks/validation/lakes.py [--dx 50] [--hours 25] [--out docs/validation]
    python benchmarks/validation/lakes.py --fast     # CI: rest, channel, 1a; coarse, short

The exit status is 1 when any case fails its acceptance checks (listed in the JSON).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import lake_fd  # noqa: E402  (benchmarks/validation/lake_fd.py: the finite-difference reference)
from common import machine  # noqa: E402

import nauticle_jax as nj  # noqa: E402
from nauticle_jax import flowfield  # noqa: E402

SCENE = ROOT / "cases" / "swe_lake.yaml"
ELLIPSE = ROOT / "cases" / "swe_ellipse.yaml"
G, W = 9.81, 14.14
KV = 1.2e-6 + 2.25e-6 * (1 - 5.6 / W) ** 2  # eq. 5.7, |w| >= 5.6 m/s
TAU_RHO = KV * W**2  # tau/rho [m^2/s^2]
LAKES = {"1a": {"ab": 0, "bb": 1}, "1b": {"ab": 1, "bb": 1}, "1c": {"ab": 1, "bb": 2}}
FD_DX = 50.0  # the finite-difference reference's grid spacing [m] (grid-converged: 100 m gives
# the same speeds within 1 %)


def scene_constant(name: str, path: Path = SCENE) -> float:
    """A plain numeric constant of the scene file (e.g. eta, S0, alpha)."""
    import yaml

    case = yaml.safe_load(path.read_text())["simulation"]["case"]["workspace"]["constants"]
    return float({k: v for entry in case for k, v in entry.items()}[name])


def shear_viscosity(dx: float, depth: float = 2.5) -> float:
    """The kinematic shear viscosity of the scene's artificial diffusion (eq. 5.8) in the
    continuum limit: alpha c H/16 in 2-D (alpha c H/8 for the sum over all pairs, halved in a
    shear flow by the approaching-pairs switch of sph_A; measured on the lattice: 0.060 alpha c
    H at eta = 2), with c = sqrt(g depth) at the mean depth and H = eta dx/sqrt(S0)."""
    eta, s0, alpha = (scene_constant(k) for k in ("eta", "S0", "alpha"))
    return alpha * np.sqrt(G * depth) * eta * dx / np.sqrt(s0) / 16.0


def fd_reference(case: str, hours: float, average: float, nu: float) -> dict:
    """The finite-difference solution of the same lake (lake_fd.solve) on a 50 m grid."""
    t0 = time.perf_counter()
    ref = lake_fd.solve(case, FD_DX, hours, nu, average=average)
    return {
        "dx": FD_DX,
        "nu": nu,
        "max_mean_speed": ref["max_mean_speed"],
        "ke_change": ref["ke_change"],
        "wall_s": time.perf_counter() - t0,
    }


def scene_command(overrides: dict, scene: Path = SCENE) -> str:
    """The ``nauticle run`` command line of a case."""
    sets = " ".join(f"--set {k}={v}" for k, v in overrides.items())
    return f"nauticle run {scene.relative_to(ROOT)} {sets} --no-vtk"


def run_case(name: str, overrides: dict, work: Path, scene_path: Path = SCENE) -> dict:
    """Run the scene with ``overrides`` into ``work/name``: timings, steps, speeds, mass."""
    folder = work / name
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    scene = nj.load(scene_path, overrides=overrides, precision="double")
    loaded = time.perf_counter() - t0
    m0 = np.asarray(scene.fields(scene.state)["m"]).copy()
    result = scene.run(folder, vtk=False)
    fields = scene.fields(result.state)
    m1 = np.asarray(fields["m"])
    diag = np.atleast_2d(np.loadtxt(folder / "diagnostics.txt"))  # t, max|v|, passes, 2H/cell
    return {
        "case": name,
        "overrides": {k: str(v) for k, v in overrides.items()},
        "command": scene_command(overrides, scene_path),
        "particles": scene.plan.n,
        "steps": result.steps,
        "dt": float(scene.state.variables["dt"]) if "dt" in scene.state.variables else None,
        "t": float(result.state.time),
        "load_s": loaded,
        "run_s": result.seconds,
        "unconverged": int(sum(result.unconverged.values())),
        "depth_passes_max": int(np.max(diag[:, 2])),
        "radius_over_cell_max": float(np.max(diag[:, 3])),
        "max_speed_frames": [float(s) for s in diag[:, 1]],
        "mass_exact": bool(np.array_equal(m0, m1)),
        "volume": float(np.sum(m1)),
        "folder": str(folder),
    }


def kinetic_energy(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """Frame times and the volume-weighted mean of |v|^2/2 per frame."""
    import h5py

    with h5py.File(folder / "scene.h5", "r") as f:
        t = np.asarray(f["frames/time"][...])
        v = np.asarray(f["frames/fields/v"][...])
        m = np.asarray(f["frames/fields/m"][...])
    return t, np.sum(m * 0.5 * np.sum(v**2, axis=2), axis=1) / np.sum(m, axis=1)


def steady_change(folder: Path, window: float) -> float:
    """Relative change of the mean kinetic energy between the last two windows."""
    t, ke = kinetic_energy(folder)
    last = t >= t[-1] - window + 1e-6
    before = (t >= t[-1] - 2 * window + 1e-6) & ~last
    a, b = float(np.mean(ke[before])), float(np.mean(ke[last]))
    return abs(b - a) / max(b, 1e-300)


def channel_slope(folder: Path, window: float) -> dict:
    """Set-up slope of b + z along x (and across y) averaged over the last ``window`` s."""
    import h5py

    with h5py.File(folder / "scene.h5", "r") as f:
        t = np.asarray(f["frames/time"][...])
        r = np.asarray(f["frames/fields/r"][...])
        b = np.asarray(f["frames/fields/b"][...])
        z = np.asarray(f["frames/fields/z"][...])
    chosen = np.nonzero(t >= t[-1] - window + 1e-6)[0]
    sx, sy, hm = [], [], []
    for k in chosen:
        eta = b[k] + z[k]
        design = np.column_stack([np.ones(len(eta)), r[k, :, 0], r[k, :, 1]])
        coef = np.linalg.lstsq(design, eta, rcond=None)[0]
        sx.append(coef[1])
        sy.append(coef[2])
        hm.append(np.mean(b[k]))
    h = float(np.mean(hm))
    expected = TAU_RHO / (G * h)
    slope = float(np.mean(sx))
    k = chosen[-1]
    return {
        "slope": slope,
        "slope_frames": [float(s) for s in sx],
        "slope_y": float(np.mean(sy)),
        "expected": expected,
        "relative_error": slope / expected - 1,
        "h_mean": h,
        "profile": {"x": r[k, :, 0].tolist(), "eta": (b[k] + z[k]).tolist()},
    }


def plot_channel(ch: dict, lx: float, path: Path) -> None:
    """The last frame's surface b + z along the channel against the set-up line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.asarray(ch["profile"]["x"])
    eta = np.asarray(ch["profile"]["eta"])
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot(x, 100 * eta, ".", ms=3, label="SPH particles, last frame")
    xs = np.linspace(0, lx, 2)
    ax.plot(xs, 100 * ch["expected"] * (xs - lx / 2), "k", lw=1, label="tau/(rho g h) (x - L/2)")
    ax.set(
        xlabel="x [m]",
        ylabel="surface b + z [cm]",
        title=f"wind set-up: slope {ch['slope']:.4g} vs {ch['expected']:.4g} "
        f"({100 * ch['relative_error']:+.2f} %)",
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def summary(rows: list[dict], channel: dict | None, name: str = "lakes") -> dict:
    """The ``nauticle report`` summary: the channel's slope error; the lakes' gyres, speeds."""
    out = []
    if channel is not None:
        out.append(
            {
                "label": "channel",
                "particles": channel["particles"],
                "steps": channel["steps"],
                "wall_s": channel["run_s"],
                "error": abs(channel["setup"]["relative_error"]),
                "checks": {
                    "set-up slope / expected - 1": f"{channel['setup']['relative_error']:+.4f}"
                },
            }
        )
    for r in rows:
        if "flow" not in r:
            continue
        out.append(
            {
                "label": r["case"] if r["case"] == "ellipse" else f"lake {r['case']}",
                "particles": r["particles"],
                "steps": r["steps"],
                "wall_s": r["run_s"],
                "error": None,
                "checks": {
                    "gyres": str(r["flow"]["gyre_count"]),
                    "max mean speed [m/s]": f"{r['flow']['max_speed_grid']:.4f}",
                }
                | (
                    {
                        "finite differences [m/s]": f"{r['reference'][-1]['max_mean_speed']:.4f}"
                        f" (nu {r['reference'][-1]['nu']:.1f} m^2/s)"
                    }
                    if "reference" in r
                    else {}
                ),
            }
        )
    cases = [r["case"] for r in rows]
    shown = (
        "1c" if "1c" in cases else next((c for c in cases if c not in ("rest", "channel")), None)
    )
    title = "Wind-driven currents in shallow lakes (SWE-SPH; dissertation figures 5.3-5.5)"
    return {
        "title": title if name == "lakes" else f"{title}: {name}",
        "reference": "set-up slope tau/(rho g h) of a closed channel (validation.md section 5); "
        "gyre counts 0/1/2 of lakes 1a/1b/1c (dissertation section 5.3)",
        "metric": "|relative error| of the channel's set-up slope",
        "rows": out,
        "figure": None if shown is None else f"{name}_{shown}.png",
    }


def acceptance(r: dict) -> dict[str, bool]:
    """The acceptance checks of one case (all cases: mass exact, the depth iteration
    converged, kernel radius within the cell; then per case, see the module docstring)."""
    checks = {
        "mass exact": r["mass_exact"],
        "depth iteration converged": r["unconverged"] == 0,
        "kernel radius <= cell": r["radius_over_cell_max"] <= 1.0,
    }
    case = r["case"]
    senses = sorted(g["sense"] for g in r.get("flow", {}).get("gyres", []))
    if case == "rest":
        checks["max speed < 1e-7 m/s"] = max(r["max_speed_frames"]) < 1e-7
    elif case == "channel":
        checks["set-up slope within 5 %"] = abs(r["setup"]["relative_error"]) < 0.05
    elif case == "1a":
        checks["no gyre, max speed < 5e-3 m/s"] = (
            not senses and max(r["max_speed_frames"][-9:]) < 5e-3
        )
    elif case == "1b":
        checks["one gyre"] = len(senses) == 1
    elif case in ("1c", "ellipse"):
        checks["two counter-rotating gyres"] = senses == ["clockwise", "counter-clockwise"]
    if case in ("1b", "1c") and "reference" in r:
        checks["max mean speed >= 0.5 x the finite-difference reference's"] = (
            r["flow"]["max_speed_grid"] >= 0.5 * r["reference"][-1]["max_mean_speed"]
        )
    return checks


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=50.0, help="lake particle spacing [m]")
    ap.add_argument("--hours", type=float, default=25.0, help="lake simulated time [h]")
    ap.add_argument("--average", type=float, default=7200.0, help="averaging window [s]")
    ap.add_argument("--cases", nargs="+", default=["rest", "channel", "1a", "1b", "1c", "ellipse"])
    ap.add_argument("--ellipse-dx", type=float, default=200.0, help="elliptic lake spacing [m]")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument("--work", type=Path, default=Path("/tmp/nauticle_lakes"))
    ap.add_argument(
        "--name", default="lakes", help="result files NAME.json, NAME.csv, NAME_<case>.png"
    )
    ap.add_argument("--fast", action="store_true", help="coarse and short, for CI (< 60 s)")
    ap.add_argument(
        "--no-reference", action="store_true", help="skip the finite-difference reference runs"
    )
    args = ap.parse_args()
    if args.fast:
        args.dx, args.hours, args.cases = 200.0, 10.0, ["rest", "channel", "1a"]
    lake_t = args.hours * 3600
    frame = 900.0
    channel_dx = 2 * args.dx / 4 if not args.fast else 100.0
    specs = {
        "rest": {"dx": args.dx, "ab": 1, "bb": 1, "wy": 0, "simulated_time": 6 * 3600},
        "channel": {
            "dx": channel_dx,
            "Ly": 8 * channel_dx,
            "ab": 0,
            "wx": W,  # along the channel
            "wy": 0,
            "simulated_time": 6 * 3600 if not args.fast else 4 * 3600,
        },
        **{k: {"dx": args.dx, **v, "simulated_time": lake_t} for k, v in LAKES.items()},
        "ellipse": {"dx": args.ellipse_dx, "simulated_time": lake_t},
    }
    rows = []
    channel = None
    for name in args.cases:
        over = {**specs[name], "print_interval": frame}
        path = ELLIPSE if name == "ellipse" else SCENE
        print(f"running {name}: {scene_command(over, path)}", flush=True)
        r = run_case(name, over, args.work, path)
        folder = Path(r["folder"])
        if name == "channel":
            r["setup"] = channel_slope(folder, args.average)
            args.out.mkdir(parents=True, exist_ok=True)
            plot_channel(r["setup"], 2000.0, args.out / f"{args.name}_channel.png")
            channel = r
        elif name != "rest":
            mask = "fl" if name == "ellipse" else None
            ff = flowfield.flowfield(folder, average_from=r["t"] - args.average, mask=mask)
            args.out.mkdir(parents=True, exist_ok=True)
            flowfield.plot(ff, args.out / f"{args.name}_{name}.png", title=f"lake {name}")
            r["flow"] = ff.summary()
            r["flowfield_command"] = (
                f"nauticle flowfield {folder} --average-from {r['t'] - args.average:g}"
                + (" --mask fl" if mask else "")
            )
            r["steady_change"] = steady_change(folder, args.average)
            if name in LAKES and not args.fast and not args.no_reference:
                # nearly inviscid, and with the SPH diffusion's shear viscosity
                r["reference"] = [
                    fd_reference(name, args.hours, args.average, nu)
                    for nu in (1.0, shear_viscosity(args.dx))
                ]
        r["acceptance"] = acceptance(r)
        rows.append(r)
        extra = ""
        if "flow" in r:
            extra = (
                f" gyres {r['flow']['gyre_count']} "
                f"{[g['sense'] for g in r['flow']['gyres']]} max mean speed "
                f"{r['flow']['max_speed_grid']:.4f} m/s (particles {r['flow']['max_speed_particles']:.4f}),"
                f" KE change over the last windows {r['steady_change']:.2e}"
            )
        if "reference" in r:
            extra += "; finite differences: " + ", ".join(
                f"nu {q['nu']:.1f} m^2/s {q['max_mean_speed']:.4f} m/s" for q in r["reference"]
            )
        if "setup" in r:
            s = r["setup"]
            extra = (
                f" set-up slope {s['slope']:.5e} vs {s['expected']:.5e} "
                f"({100 * s['relative_error']:+.2f} %), across {s['slope_y']:.1e}"
            )
        print(
            f"  {name}: {r['particles']} particles, {r['steps']} steps, run {r['run_s']:.1f} s, "
            f"max speed (last frame) {r['max_speed_frames'][-1]:.3e} m/s, passes <= "
            f"{r['depth_passes_max']}, unconverged {r['unconverged']}, mass exact "
            f"{r['mass_exact']};{extra}",
            flush=True,
        )
        failed = [k for k, ok in r["acceptance"].items() if not ok]
        print(f"  {name}: {'FAILED ' + ', '.join(failed) if failed else 'all checks pass'}")
    args.out.mkdir(parents=True, exist_ok=True)
    command = "python " + " ".join(
        [str(Path(sys.argv[0]).resolve().relative_to(ROOT))] + sys.argv[1:]
    )
    for r in rows:
        r.pop("folder")
        if "setup" in r:
            r["setup"].pop("profile")
    payload = {
        "command": command,
        "machine": machine(),
        "tau_over_rho": TAU_RHO,
        "kv": KV,
        "runs": rows,
        "summary": summary(rows, channel, args.name),
    }
    (args.out / f"{args.name}.json").write_text(json.dumps(payload, indent=2) + "\n")
    keys = ["case", "particles", "steps", "t", "run_s", "unconverged", "mass_exact", "command"]
    with open(args.out / f"{args.name}.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(keys + ["gyres", "max_mean_speed", "setup_error", "fd_max_mean_speed"])
        for r in rows:
            w.writerow(
                [r[k] for k in keys]
                + [
                    r.get("flow", {}).get("gyre_count", ""),
                    r.get("flow", {}).get("max_speed_grid", ""),
                    r.get("setup", {}).get("relative_error", ""),
                    r["reference"][-1]["max_mean_speed"] if "reference" in r else "",
                ]
            )
    print(f"saved {args.out}/{args.name}.json, .csv, .png")
    if not all(all(r["acceptance"].values()) for r in rows):
        sys.exit(1)


if __name__ == "__main__":
    main()
