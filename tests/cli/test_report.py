"""``nauticle report``: the Markdown report and its work-precision plots from result files.

The report is made from the summaries in a folder; this test writes two summaries by hand (so
every number in the report is known), renders them through the command line and reads the
table back. Running the validation scripts themselves (``--run --fast``) is a step of CI
(``.ci/run``), not a test: each script is a run of minutes.
"""

import json

from nauticle_jax import report
from nauticle_jax.cli import main

SUMMARY = {
    "title": "A convergence study",
    "reference": "an exact solution",
    "metric": "L1 error",
    "rows": [
        {"series": "float64", "label": "n = 10", "particles": 100, "steps": 50, "wall_s": 2.0,
         "error": 0.04, "checks": {"order 2": "ok"}},
        {"series": "float64", "label": "n = 20", "particles": 400, "steps": 100, "wall_s": 8.0,
         "error": 0.01, "checks": {"order 2": "ok"}},
    ],
}  # fmt: skip


def test_report_tables_every_summary_and_plots_error_against_time(tmp_path, capsys):
    (tmp_path / "study.json").write_text(
        json.dumps({"command": "python make.py --n 10 20", "summary": SUMMARY})
    )
    (tmp_path / "other.json").write_text(json.dumps({"no": "summary"}))  # ignored
    assert main(["report", "--out", str(tmp_path)]) == 0
    text = (tmp_path / "report.md").read_text()
    assert "## A convergence study" in text and "Reference: an exact solution" in text
    assert "| float64: n = 20 | 400 | 100 | 8 | 5e+03 | 0.01 | ok |" in text
    assert "`python make.py --n 10 20`" in text
    assert (tmp_path / "report_study.png").stat().st_size > 1000
    assert "other" not in text
    assert str(tmp_path / "report.md") in capsys.readouterr().out


def test_report_of_a_missing_folder_is_a_clear_error(tmp_path):
    try:
        main(["report", "--out", str(tmp_path / "nothing")])
    except SystemExit as exc:
        assert "does not exist" in str(exc) and "--run" in str(exc)
    else:
        raise AssertionError("expected an error")


def test_the_validation_scripts_are_found_in_the_checkout():
    names = [p.name for p in report.scripts()]
    assert names[0] == "tgv_accuracy.py" and "dam_break.py" in names


def test_compile_time_column_and_the_rate_after_compiling(tmp_path):
    timed = json.loads(json.dumps(SUMMARY))
    timed["rows"][1]["compile_s"] = 3.0  # 400 particles * 100 steps / (8 - 3) s = 8e+03
    (tmp_path / "timed.json").write_text(json.dumps({"command": "x", "summary": timed}))
    assert main(["report", "--out", str(tmp_path)]) == 0
    text = (tmp_path / "report.md").read_text()
    assert "| run | particles | steps | wall s | compile s | particle-steps/s |" in text
    assert "| float64: n = 20 | 400 | 100 | 8 | 3 | 8e+03 | 0.01 | ok |" in text
    assert "| float64: n = 10 | 100 | 50 | 2 |  | 2.5e+03 | 0.04 | ok |" in text


def test_a_bar_in_a_check_name_or_value_is_escaped(tmp_path):
    barred = json.loads(json.dumps(SUMMARY))
    for row in barred["rows"]:
        row["checks"] = {"max |P|": "1e-14 | ok"}
    (tmp_path / "barred.json").write_text(json.dumps({"command": "x", "summary": barred}))
    assert main(["report", "--out", str(tmp_path)]) == 0
    text = (tmp_path / "report.md").read_text()
    assert "| max \\|P\\| |" in text and "| 1e-14 \\| ok |" in text


def test_scripts_run_in_parallel_keep_the_report_order_and_their_exit_codes(tmp_path):
    root = tmp_path / "checkout"
    (root / "benchmarks" / "validation").mkdir(parents=True)
    body = (
        "import sys, time\n"
        "args = sys.argv[1:]  # --out DIR [--fast]\n"
        "time.sleep({sleep})\n"
        "open(args[1] + '/{name}.txt', 'w').write(' '.join(args[2:]))\n"
        "sys.exit({code})\n"
    )
    scenes = {"tgv_accuracy": (0.4, 0), "a_slow": (2.0, 3), "b_quick": (0.0, 0)}
    for name, (sleep, code) in scenes.items():
        folder = root / "benchmarks" / ("" if name == "tgv_accuracy" else "validation")
        text = body.format(sleep=sleep, name=name, code=code) + '# "--fast"\n'
        (folder / f"{name}.py").write_text(text)
    (root / "benchmarks" / "validation" / "c_no_fast.py").write_text("raise SystemExit(9)\n")
    out = tmp_path / "out"
    lines: list[str] = []
    done = report.run_scripts(out, fast=True, root=root, log=lines.append, jobs=2)
    assert [d["script"] for d in done] == [
        "tgv_accuracy.py",
        "a_slow.py",
        "b_quick.py",
        "c_no_fast.py",
    ]
    assert [d["returncode"] for d in done] == [0, 3, 0, None]  # c_no_fast has no fast mode
    assert (out / "b_quick.txt").read_text() == "--fast"
    assert any("a_slow: FAILED (exit 3)" in line for line in lines)
    # two at a time: b_quick started while a_slow still ran, so it ended first
    ends = [line.split(":")[0].strip() for line in lines if " in " in line and "log in" in line]
    assert ends.index("b_quick") < ends.index("a_slow")


def test_jobs_below_one_is_a_usage_error(capsys):
    try:
        main(["report", "--run", "--jobs", "0"])
    except SystemExit as exc:
        assert exc.code == 2
    else:
        raise AssertionError("expected a usage error")
    assert "expected a whole number >= 1, got '0'" in capsys.readouterr().err
