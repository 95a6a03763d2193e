"""``nauticle report``: one validation report, error against run time, from the validation runs.

The validation scripts (``benchmarks/tgv_accuracy.py`` and every ``benchmarks/validation/*.py``
of a source checkout) each write ``NAME.json`` into an output folder, holding the command that
made it and a ``summary``::

    {"title": "...", "reference": "...", "metric": "...",
     "rows": [{"label": "H/dx = 40", "particles": 4340, "steps": 14933, "wall_s": 220.5,
               "error": 0.14, "compile_s": 2.1 (optional), "checks": {"name": "text"} (optional)}],
     "figure": "NAME.png" (optional)}

:func:`render` turns every summary of a folder into ``report.md``: per scene the reference, the
error metric, a table (particles, steps, wall time, particle-steps per second, error, the
scene's acceptance checks) and a work-precision plot (error against wall time, log-log,
``report_NAME.png``; with a compile-time column when rows give ``compile_s``, and the
particle-steps per second then of the time after compiling). :func:`run_scripts` runs the
scripts first (``nauticle report --run``; ``--fast`` passes ``--fast`` to each: a short
resolution ladder for CI; ``--jobs N`` runs N at once).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def scripts(root: Path = ROOT) -> list[Path]:
    """The validation scripts of a source checkout, in report order."""
    found = [root / "benchmarks" / "tgv_accuracy.py"]
    found += sorted((root / "benchmarks" / "validation").glob("*.py"))
    return [p for p in found if p.is_file() and not p.name.startswith("_")]


def run_scripts(out: Path, fast: bool, root: Path = ROOT, log=print, jobs: int = 1) -> list[dict]:
    """Run every validation script with ``--out out`` (and ``--fast``): name, exit code, time.

    ``jobs`` scripts run at once (subprocesses; the list keeps the report order). With more
    than one they share the cores, so each row's wall time is inflated: the committed report
    is made with ``jobs = 1``.
    """
    if jobs < 1:
        raise ValueError(f"jobs must be at least 1; got {jobs}")
    found = scripts(root)
    if not found:
        raise FileNotFoundError(
            f"no validation scripts under {root / 'benchmarks'}: 'nauticle report --run' needs "
            "a source checkout of nauticle-jax (the report of existing results works anywhere)"
        )
    out.mkdir(parents=True, exist_ok=True)
    suffix = " --fast" if fast else ""

    def run_one(script: Path) -> dict:
        cmd = [sys.executable, str(script), "--out", str(out)] + (["--fast"] if fast else [])
        log(f"running {script.relative_to(root)}{suffix} ...")
        started = time.perf_counter()
        proc = subprocess.run(cmd, cwd=root, capture_output=True, text=True)
        seconds = time.perf_counter() - started
        (out / f"{script.stem}.log").write_text(proc.stdout + proc.stderr)
        state = "ok" if proc.returncode == 0 else f"FAILED (exit {proc.returncode})"
        log(f"  {script.stem}: {state} in {seconds:.0f} s; log in {out / (script.stem + '.log')}")
        return {"script": script.name, "returncode": proc.returncode, "seconds": seconds}

    done: dict[Path, dict] = {}
    runnable = []
    for script in found:
        if fast and '"--fast"' not in script.read_text():
            log(f"skipping {script.relative_to(root)}: it has no fast mode")
            done[script] = {"script": script.name, "returncode": None, "seconds": 0.0}
        else:
            runnable.append(script)
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        for script, result in zip(runnable, pool.map(run_one, runnable)):
            done[script] = result
    return [done[script] for script in found]


def collect(folder: Path) -> list[tuple[str, dict]]:
    """Every (name, result file) in ``folder`` that holds a ``summary``."""
    out = []
    for path in sorted(folder.glob("*.json")):
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if isinstance(data, dict) and isinstance(data.get("summary"), dict):
            out.append((path.stem, data))
    return out


def _fmt(x, digits: int = 3) -> str:
    if x is None:
        return ""
    if isinstance(x, (int,)) and not isinstance(x, bool):
        return f"{x:,}"
    if isinstance(x, float):
        if not math.isfinite(x):
            return str(x)
        return f"{x:.{digits}g}"
    return str(x)


def _cell(text: str) -> str:
    """A Markdown table cell: a '|' in the text is escaped so that it does not end the cell."""
    return str(text).replace("|", "\\|")


def _work_precision(name: str, summary: dict, folder: Path) -> str | None:
    """Error against wall time, log-log; the file name, or None without two positive points."""
    rows = [
        r
        for r in summary["rows"]
        if isinstance(r.get("error"), (int, float))
        and r["error"] > 0
        and r.get("wall_s", 0) > 0
        and math.isfinite(r["error"])
    ]
    if len(rows) < 2:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.6, 3.4))
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(r.get("series", ""), []).append(r)
    for series, rs in groups.items():
        ax.loglog([r["wall_s"] for r in rs], [r["error"] for r in rs], "o-", label=series or None)
        for r in rs:
            ax.annotate(r["label"], (r["wall_s"], r["error"]), fontsize=7)
    ax.set_xlabel("wall time [s]")
    ax.set_ylabel(summary.get("metric", "error"), fontsize=8)
    ax.set_title(summary.get("title", name), fontsize=9)
    if any(groups):
        ax.legend(fontsize=7)
    fig.tight_layout()
    file = f"report_{name}.png"
    fig.savefig(folder / file, dpi=100)
    plt.close(fig)
    return file


def render(folder: Path, runs: list[dict] | None = None) -> Path:
    """Write ``folder/report.md`` from the result files in ``folder``; return its path."""
    found = collect(folder)
    lines = [
        "# nauticle-jax validation report",
        "",
        "Every figure below is read from the result file named under its table, made by the "
        "command it holds. Wall times are of this machine (see each file's `machine`).",
        "",
    ]
    if runs:
        ran = [r for r in runs if r["returncode"] is not None]
        failed = [r for r in ran if r["returncode"] != 0]
        skipped = [r["script"] for r in runs if r["returncode"] is None]
        lines += [
            f"Scripts run: {len(ran)} ({len(failed)} failed"
            + (": " + ", ".join(r["script"] for r in failed) if failed else "")
            + f"), {sum(r['seconds'] for r in ran):.0f} s in all"
            + (f"; without a fast mode, not run: {', '.join(skipped)}" if skipped else "")
            + ".",
            "",
        ]
    if not found:
        lines.append(f"No result files with a summary in {folder}.")
    for name, data in found:
        s = data["summary"]
        lines += [f"## {s.get('title', name)}", ""]
        if s.get("reference"):
            lines += [f"Reference: {s['reference']}", ""]
        lines += [f"Error metric: {s.get('metric', 'error')}", ""]
        checks = sorted({k for r in s["rows"] for k in r.get("checks", {})})
        timed = any(isinstance(r.get("compile_s"), (int, float)) for r in s["rows"])
        head = ["run", "particles", "steps", "wall s"] + (["compile s"] if timed else [])
        head += ["particle-steps/s", "error"] + checks
        lines += ["| " + " | ".join(map(_cell, head)) + " |", "|" + "---|" * len(head)]
        for r in s["rows"]:
            stepping = (r.get("wall_s") or 0) - (r.get("compile_s") or 0)
            rate = (
                r["particles"] * r["steps"] / stepping
                if stepping > 0 and r.get("particles") and r.get("steps")
                else None
            )
            label = r.get("label", "")
            cells = [
                f"{r['series']}: {label}" if r.get("series") else label,
                _fmt(r.get("particles")),
                _fmt(r.get("steps")),
                _fmt(r.get("wall_s")),
            ]
            cells += [_fmt(r.get("compile_s"))] if timed else []
            cells += [_fmt(rate), _fmt(r.get("error"), 4)]
            cells += [str(r.get("checks", {}).get(k, "")) for k in checks]
            lines.append("| " + " | ".join(map(_cell, cells)) + " |")
        lines += ["", f"From `{name}.json`: `{data.get('command', '?')}`", ""]
        plot = _work_precision(name, s, folder)
        if plot:
            lines += [f"![work-precision]({plot})", ""]
        if s.get("figure") and (folder / s["figure"]).is_file():
            lines += [f"![{name}]({s['figure']})", ""]
    path = folder / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
