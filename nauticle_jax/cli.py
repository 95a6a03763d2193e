"""The ``nauticle`` command line.

Exit codes: 0 success; 2 a mistake in the scene or the command (one clear message, no
traceback); 3 the run diverged (frames so far are kept; resume with ``--resume``);
130 interrupted. Anything else is a bug in nauticle-jax and shows a traceback.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from . import __version__
from .errors import NauticleError

EXIT_INPUT = 2
EXIT_INTERRUPTED = 130


def parse_sets(items: list[str] | None) -> dict[str, str]:
    """``--set NAME=VALUE`` items as {NAME: VALUE} (text; a CaseError names a bad item)."""
    from .errors import CaseError

    out = {}
    for item in items or []:
        if "=" not in item:
            raise CaseError(
                f"--set expects NAME=VALUE, got '{item}'",
                hint="e.g. --set nu=0.01 or --set simulated_time=0.5",
            )
        name, value = item.split("=", 1)
        if not name.strip() or not value.strip():
            raise CaseError(f"--set expects NAME=VALUE, got '{item}'")
        out[name.strip()] = value.strip()
    return out


def positive_int(text: str) -> int:
    """An argparse type: a whole number >= 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


def _load(args):
    from .scene import load

    return load(args.scene, overrides=parse_sets(args.set), precision=args.precision)


class _Progress:
    """A rich progress bar: simulated time, steps per second, ETA; plus a run.log line per frame."""

    def __init__(self, simulated_time: float, log: Path | None, quiet: bool):
        from rich.progress import (
            BarColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.quiet = quiet
        self.log = log.open("a") if log else None
        self.bar = None
        if not quiet:
            self.bar = Progress(
                TextColumn("[bold]t = {task.completed:.4g} / {task.total:.4g}"),
                BarColumn(),
                TextColumn("{task.fields[rate]}"),
                TextColumn("elapsed"),
                TimeElapsedColumn(),
                TextColumn("ETA"),
                TimeRemainingColumn(),
                transient=False,
            )
            self.bar.start()
            self.task = self.bar.add_task("run", total=max(simulated_time, 1e-300), rate="")

    def __call__(self, info) -> None:
        rate = info.steps / info.frame_seconds if info.frame_seconds > 0 else float("nan")
        if self.bar is not None:
            self.bar.update(self.task, completed=info.time, rate=f"{rate:,.0f} steps/s")
        if info.left and self.bar is not None:
            self.bar.console.print(
                f"t = {info.time:.6g}: {info.left} particle(s) left through a "
                f"cutoff boundary ({info.alive} alive)"
            )
        for block, steps in info.unconverged.items():
            line = (
                f"t = {info.time:.6g}: iterate block '{block}' reached max_iterations "
                f"without meeting its condition in {steps} of this frame's {info.steps} steps"
            )
            if self.bar is not None:
                self.bar.console.print(f"[yellow]warning:[/yellow] {line}")
            if self.log is not None:
                self.log.write(f"warning: {line}\n")
        if self.log is not None:
            self.log.write(
                f"frame {info.index:6d}  t = {info.time:.9g}  steps {info.steps:8d}  "
                f"total {info.total_steps:10d}  {rate:12.1f} steps/s  "
                f"{info.elapsed:10.2f} s"
                + (f"  alive {info.alive} (left {info.left})" if info.alive is not None else "")
                + "\n"
            )
            self.log.flush()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()
        if self.log is not None:
            self.log.close()


def cmd_run(args) -> int:
    scene = _load(args)
    scene.check()  # shape and symbol errors before any file is written
    if scene.case.scripts and not args.allow_scripts:
        from .auxiliary import refuse_scripts

        refuse_scripts(scene.case)
    from . import stability

    for text in stability.advice(scene, stability.estimate(scene)):
        print(f"warning: {text} (see nauticle plan)", file=sys.stderr)
    out = Path(args.output) if args.output else Path.cwd() / f"{Path(args.scene).stem}_output"
    out.mkdir(parents=True, exist_ok=True)
    progress = _Progress(scene.plan.simulated_time, out / "run.log", args.quiet)
    started = time.perf_counter()
    try:
        result = scene.run(
            out,
            resume=args.resume,
            vtk=not args.no_vtk,
            progress=progress,
            allow_scripts=args.allow_scripts,
        )
    finally:
        progress.close()
    seconds = time.perf_counter() - started
    n = max(scene.plan.n, 1)
    stepping = result.seconds - result.compile_seconds
    rate = result.steps / stepping if stepping > 0 else float("nan")
    print(
        f"done: {result.frames} frames, {result.steps} steps in {seconds:.2f} s "
        f"({result.compile_seconds:.2f} s compiling; then {rate:,.0f} steps/s, "
        f"{rate * n:,.0f} particle-steps/s); output in {out}"
    )
    for block, steps in result.unconverged.items():
        print(
            f"warning: iterate block '{block}' did not converge in {steps} of the run's steps "
            "(it stopped at max_iterations)"
        )
    counters = result.state.counters
    if "merged" in counters:
        merged, skipped = int(counters["merged"]), int(counters["merge_skipped"])
        print(
            f"mergers: {merged} merges; {skipped} triplets skipped (their radius did not converge)"
        )
    return 0


def cmd_check(args) -> int:
    scene = _load(args)
    scene.check()
    plan = scene.plan
    print(
        f"{args.scene}: OK ({plan.n} particles, {len(plan.equations)} equations, {plan.dt_mode} dt)"
    )
    return 0


def cmd_plan(args) -> int:
    from .describe import describe_plan, describe_stability

    scene = _load(args)
    print(describe_plan(scene))
    print(describe_stability(scene, with_step=args.stability))
    return 0


def cmd_report(args) -> int:
    from . import report

    out = Path(args.out)
    runs = None
    if args.run:
        runs = report.run_scripts(out, args.fast, jobs=args.jobs)
    elif not out.is_dir():
        raise SystemExit(f"error: {out} does not exist (give --run to make the results first)")
    path = report.render(out, runs)
    print(f"report: {path}")
    return 0 if runs is None or all(r["returncode"] in (0, None) for r in runs) else 1


def cmd_flowfield(args) -> int:
    from . import flowfield

    run_dir = Path(args.run_dir)
    ff = flowfield.flowfield(
        run_dir,
        frame=args.frame,
        average_from=args.average_from,
        grid=args.grid,
        radius=args.radius,
        level=args.level,
        min_area=args.min_area,
        min_speed=args.min_speed,
        mask=args.mask,
    )
    out = Path(args.out) if args.out else run_dir
    paths = flowfield.write(ff, out, args.name, title=args.title or run_dir.name)
    s = ff.summary()
    span = (
        f"t = {s['t_first']:g}"
        if s["frames"] == 1
        else (f"{s['frames']} frames averaged, t = {s['t_first']:g} .. {s['t_last']:g}")
    )
    print(
        f"{run_dir}: {span}; grid {s['grid'][0]} x {s['grid'][1]}; max speed "
        f"{s['max_speed_grid']:.4g} (grid), {s['max_speed_particles']:.4g} (particles); "
        f"{s['gyre_count']} gyre(s)"
    )
    for g in ff.gyres:
        print(
            f"  {g['sense']:>17} gyre at ({g['centre'][0]:.4g}, {g['centre'][1]:.4g}), "
            f"psi {g['psi']:+.4g}, {100 * g['area_fraction']:.0f} % of the area, "
            f"max speed {g['max_speed']:.3g}"
        )
    print(f"wrote {paths['json']}, {paths['npz'].name}, {paths['png'].name}")
    return 0


def cmd_functions(args) -> int:
    from operators import default_registry

    from .describe import describe_functions

    print(describe_functions(default_registry()))
    return 0


def cmd_sweep(args) -> int:
    from .sweep import parse_values, sweep

    scene = _load(args)
    scene.check()
    grid = {}
    for item in args.param or []:
        if "=" not in item:
            from .errors import CaseError

            raise CaseError(f"--param expects NAME=START:STOP:COUNT or NAME=a,b,c, got '{item}'")
        name, text = item.split("=", 1)
        grid[name.strip()] = parse_values(name.strip(), text)
    if not grid:
        from .errors import CaseError

        raise CaseError("nauticle sweep needs at least one --param NAME=START:STOP:COUNT")
    result = sweep(scene, grid, outputs=args.output, chunk=args.chunk)
    out = (
        Path(args.output_dir) if args.output_dir else Path.cwd() / f"{Path(args.scene).stem}_sweep"
    )
    paths = result.save(out, plot=not args.no_plot)
    cols, rows = result.table()
    print("  ".join(f"{c:>12}" for c in cols))
    for row in rows:
        print("  ".join(f"{x:>12.6g}" for x in row))
    bad = int(result.diverged.sum())
    print(
        f"done: {len(rows)} runs in {result.seconds:.1f} s ({result.chunks} chunk(s), "
        f"{result.devices} device(s)){f', {bad} diverged' if bad else ''}; "
        f"wrote {', '.join(str(p) for p in paths.values())}"
    )
    return 0


def cmd_fit(args) -> int:
    from .errors import CaseError
    from .fit import fit, read_target

    scene = _load(args)
    scene.check()
    initial = {}
    for item in args.param or []:
        name, _, value = item.partition("=")
        if not name.strip():
            raise CaseError(f"--param expects NAME or NAME=INITIAL, got '{item}'")
        try:
            initial[name.strip()] = float(value) if value.strip() else None
        except ValueError:
            raise CaseError(
                f"--param {name}: the initial value '{value}' is not a number"
            ) from None
    if not initial:
        raise CaseError("nauticle fit needs at least one --param NAME[=INITIAL]")
    target = read_target(args.target, column=args.target_column, dataset=args.target_dataset)
    checkpoint = args.checkpoint if args.checkpoint != "none" else None

    if args.dt is not None:
        print(f"time steps: a fixed dt = {args.dt:g} (the fixed-dt form)", flush=True)
    elif scene.plan.dt_mode == "variable":
        print(
            "time steps: the scene's own, recorded by a run with the starting values "
            f"(dt rule: {args.dt_rule})",
            flush=True,
        )

    def progress(row):
        values = "  ".join(f"{k} = {v:.8g}" for k, v in row["params"].items())
        print(
            f"iter {row['iteration']:4d}  loss {row['loss']:.6e}  |grad| "
            f"{row['grad_norm']:.3e}  {values}",
            flush=True,
        )

    result = fit(
        scene,
        initial,
        target,
        args.observable,
        optimizer=args.optimizer,
        steps=args.steps,
        lr=args.lr,
        tol=args.tol,
        gtol=args.gtol,
        dt=args.dt,
        dt_rule=args.dt_rule,
        rounds=args.rounds,
        checkpoint=checkpoint,
        window=args.window,
        progress=progress,
    )
    out = Path(args.output_dir) if args.output_dir else Path.cwd() / f"{Path(args.scene).stem}_fit"
    paths = result.save(out, plot=not args.no_plot)
    fitted = ", ".join(f"{k} = {v:.8g}" for k, v in result.values.items())
    print(
        f"{'converged' if result.converged else 'not converged'} ({result.message}) after "
        f"{result.iterations} iterations in {result.seconds:.1f} s on {result.time_steps}: "
        f"{fitted}; wrote "
        f"{', '.join(str(p) for p in paths.values())}"
    )
    return 0


def _scene_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", help="scene file (YAML)")
    p.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="override a constant, variable or parameter_space entry (repeatable)",
    )
    p.add_argument(
        "--precision",
        choices=("single", "double"),
        default="double",
        help="float32 or float64 (default: double)",
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``nauticle``."""
    parser = argparse.ArgumentParser(
        prog="nauticle", description="nauticle-jax: run particle scenes written in YAML + SFL."
    )
    parser.add_argument("--version", action="version", version=f"nauticle-jax {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser("run", help="run a scene, writing VTK frames, scene.h5 and series")
    _scene_args(p)
    p.add_argument(
        "-o", "--output", metavar="DIR", help="output folder (default: ./<scene name>_output)"
    )
    p.add_argument(
        "--resume", action="store_true", help="continue the run in DIR from its last checkpoint"
    )
    p.add_argument("--no-vtk", action="store_true", help="write scene.h5 only, no VTK files")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--allow-scripts",
        action="store_true",
        help="run the scene's `script` blocks (shell commands; off by default)",
    )
    p.set_defaults(func=cmd_run)
    p = sub.add_parser(
        "sweep",
        help="run every combination of parameter values as one vmapped "
        "program; write a table and a plot",
    )
    _scene_args(p)
    p.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUES",
        help="a constant to sweep: START:STOP:COUNT, a,b,c or one value (repeatable; "
        "all combinations are run)",
    )
    p.add_argument(
        "--output",
        action="append",
        metavar="EXPR",
        help="an SFL expression to report at the end (repeatable; default: every "
        "variable the equations write)",
    )
    p.add_argument(
        "-o",
        "--output-dir",
        metavar="DIR",
        help="where to write sweep.h5, sweep.csv, sweep.png (default: ./<scene name>_sweep)",
    )
    p.add_argument("--chunk", type=int, help="at most this many runs per vmapped call")
    p.add_argument("--no-plot", action="store_true", help="do not write sweep.png")
    p.set_defaults(func=cmd_sweep)
    p = sub.add_parser("fit", help="fit constants so that an observable follows a time series")
    _scene_args(p)
    p.add_argument(
        "--param",
        action="append",
        metavar="NAME[=INIT]",
        help="a constant to fit, with its starting value (repeatable)",
    )
    p.add_argument(
        "--target",
        required=True,
        metavar="FILE",
        help="the time series: CSV/text (time, value columns) or HDF5",
    )
    p.add_argument("--target-column", metavar="NAME|INDEX", help="value column of a CSV file")
    p.add_argument(
        "--target-dataset",
        metavar="PATH",
        help="dataset in an HDF5 target, e.g. frames/variables/E",
    )
    p.add_argument(
        "--observable",
        required=True,
        metavar="EXPR",
        help="the SFL expression (one value) compared with the target",
    )
    p.add_argument("--optimizer", choices=("adam", "lbfgs"), default="lbfgs")
    p.add_argument("--steps", type=int, default=50, help="at most this many iterations")
    p.add_argument("--lr", type=float, default=0.05, help="Adam's learning rate (log scale)")
    p.add_argument("--tol", type=float, default=1e-6, help="relative loss change to stop at")
    p.add_argument(
        "--gtol",
        type=float,
        default=1e-10,
        help="gradient norm (with respect to the logarithms of positive parameters) to stop at",
    )
    p.add_argument(
        "--dt",
        type=float,
        help="fit the fixed-dt form: the dt equation dropped, every step this long "
        "(default: a scene whose equations assign dt is fitted on its own steps)",
    )
    p.add_argument(
        "--dt-rule",
        choices=("hold", "differentiate"),
        default="hold",
        help="on the scene's own steps: hold its dt rule fixed under differentiation "
        "(default) or differentiate through it (keeping the recorded step counts)",
    )
    p.add_argument(
        "--rounds",
        type=int,
        default=3,
        help="on the scene's own steps: record them again with the fitted values and refit "
        "while they change, this many schedules at most",
    )
    p.add_argument(
        "--window",
        type=int,
        metavar="RECORDS",
        help="stop gradients every RECORDS steps (truncated backpropagation)",
    )
    p.add_argument(
        "--checkpoint",
        choices=("none", "step", "record"),
        default="step",
        help="jax.checkpoint every step (default) or record to bound memory; "
        "none stores every intermediate",
    )
    p.add_argument(
        "-o",
        "--output-dir",
        metavar="DIR",
        help="where to write fit.json, fit_history.csv, fit.png",
    )
    p.add_argument("--no-plot", action="store_true")
    p.set_defaults(func=cmd_fit)
    p = sub.add_parser("check", help="validate a scene without running it")
    _scene_args(p)
    p.set_defaults(func=cmd_check)
    p = sub.add_parser(
        "plan", help="print what the scene needs (fields, neighbours, dt, outputs, stable dt)"
    )
    _scene_args(p)
    p.add_argument(
        "--stability",
        action="store_true",
        help="also run the first steps: the force limit and the growth of a perturbation "
        "(compiles the step)",
    )
    p.set_defaults(func=cmd_plan)
    p = sub.add_parser(
        "flowfield",
        help="a 2-D run's velocities on a grid: vorticity, gyre count and a figure",
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="output folder of `nauticle run`")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--frame", type=int, help="frame index (default: the last)")
    which.add_argument(
        "--average-from", type=float, metavar="T", help="average every frame with time >= T"
    )
    p.add_argument("--grid", type=int, default=60, help="nodes along the longer side (60)")
    p.add_argument(
        "--radius", type=float, help="interpolation kernel radius (default 2.5 spacings)"
    )
    p.add_argument("--level", type=float, default=0.2, help="gyre: |psi| >= level max|psi| (0.2)")
    p.add_argument(
        "--min-area", type=float, default=0.02, help="gyre: smallest wet-area fraction (0.02)"
    )
    p.add_argument("--min-speed", type=float, default=1e-3, help="gyre: slowest peak speed (1e-3)")
    p.add_argument(
        "--mask", metavar="FIELD", help="only particles with FIELD > 0.5 (e.g. fl: the water)"
    )
    p.add_argument("--out", metavar="DIR", help="where to write (default: RUN_DIR)")
    p.add_argument("--name", default="flowfield", help="file stem (default: %(default)s)")
    p.add_argument("--title", help="figure title (default: the folder name)")
    p.set_defaults(func=cmd_flowfield)
    p = sub.add_parser("functions", help="list the SFL vocabulary")
    p.set_defaults(func=cmd_functions)
    p = sub.add_parser(
        "report",
        help="the validation report (error against run time) from the validation results",
    )
    p.add_argument(
        "--out",
        default="docs/validation",
        help="results folder and report.md (default: %(default)s)",
    )
    p.add_argument(
        "--run", action="store_true", help="run the validation scripts first (source checkout)"
    )
    p.add_argument("--fast", action="store_true", help="with --run: the short ladder (for CI)")
    p.add_argument(
        "--jobs",
        type=positive_int,
        default=1,
        help="with --run: scripts run at once (default %(default)s; more share the cores and "
        "inflate each row's wall time)",
    )
    p.set_defaults(func=cmd_report)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``nauticle`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return EXIT_INPUT
    if args.command not in ("functions", "flowfield"):  # the others compile programs
        from .compilation_cache import enable

        enable()
    try:
        return args.func(args)
    except NauticleError as err:
        print(f"error: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print(
            "interrupted: frames written so far are kept; continue with --resume", file=sys.stderr
        )
        return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
