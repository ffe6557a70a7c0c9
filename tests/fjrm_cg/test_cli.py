"""The ``fjrm-cg`` command line."""

from __future__ import annotations

import csv
import json

import pytest

from fjrm_cg.cli import EXIT_BAD_INPUT, EXIT_OK, EXIT_RUN_FAILED, main


def _header(n):
    cols = ["t"]
    for stem in ("q", "q_d", "e", "dq", "dq_d", "qm", "dqm", "tau"):
        cols += [f"{stem}{i}" for i in range(1, n + 1)]
    return cols


@pytest.mark.slow
@pytest.mark.parametrize("links", [2, 3])
def test_simulate_writes_all_outputs(tmp_path, cache_dir, links):
    out = tmp_path / "run"
    rc = main(["simulate", "--T", "0.5", "--links", str(links), "--out", str(out), "--cache", str(cache_dir)])
    assert rc == EXIT_OK
    with open(out / "trajectory.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == _header(links)
    assert len(rows) == 1 + 501
    assert float(rows[1][0]) == 0.0 and float(rows[-1][0]) == pytest.approx(0.5)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["constraint_held"] is True
    for key in ("max_abs_e", "tail_max_abs_e", "tail_rms_e", "tail_rms_de", "max_abs_tau"):
        assert len(metrics[key]) == links
    assert metrics["steps"] == 5000 and metrics["dt"] == 1e-4 and metrics["wall_s"] > 0
    figures = sorted(p.name for p in out.glob("*.png"))
    expected = [f"fig{k:02d}.png" for k in range(3, 11)] + ["torque_split.png"]    # where the torque goes
    if links == 3:
        expected += [f"fig{k:02d}_joint3.png" for k in (3, 5, 7, 9)]     # the quantities' joint-1 figures
    assert figures == sorted(expected)
    assert all((out / f).stat().st_size > 10_000 for f in figures)


@pytest.mark.slow
def test_failed_run_writes_no_success(tmp_path, cache_dir, capsys):
    out = tmp_path / "run"
    rc = main(["simulate", "--T", "1", "--dt", "1e-3", "--out", str(out), "--cache", str(cache_dir)])
    assert rc == EXIT_RUN_FAILED
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "failed"
    assert metrics["kind"] == "constraint" and metrics["joint"] in (1, 2) and metrics["time"] > 0
    assert "tail_max_abs_e" not in metrics and "constraint_held" not in metrics
    # the rows up to the stop, to diagnose it (issue 30 item 6), and no claim of a whole run
    rows = (out / "trajectory.csv").read_text().splitlines()
    assert float(rows[-1].split(",")[0]) <= metrics["time"] < 1.0
    assert "run failed" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["simulate", "--controller", "pid"], "controller 'pid' is unknown; allowed: dnismco"),
    (["simulate", "--links", "5"], "links = 5: must be 2 or 3"),
])
def test_bad_arguments_are_named(argv, message, capsys):
    assert main(argv) == EXIT_BAD_INPUT
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("flag", ["--T", "--dt"])
def test_non_positive_times_rejected(flag, capsys):
    with pytest.raises(SystemExit) as info:
        main(["simulate", flag, "-1"])
    assert info.value.code == 2
    assert f"argument {flag}" in capsys.readouterr().err


def test_progress_prints_only_for_long_runs(capsys, monkeypatch):
    import sys
    from fjrm_cg.run import progress
    clock = iter([0.0, 0.5, 3.0, 3.2, 4.5])
    monkeypatch.setattr(progress.time, "perf_counter", lambda: next(clock))
    p = progress.LineReporter(sys.stderr).clock("simulate x")          # start at 0.0
    p(1.0, 10.0)                              # 0.5 s: quiet
    p(5.0, 10.0)                              # 3.0 s: prints
    p(6.0, 10.0)                              # 3.2 s: within a second of the last line
    p(8.0, 10.0)                              # 4.5 s: prints
    err = capsys.readouterr().err.splitlines()
    assert err == ["simulate x: t = 5.000 s of 10 s ( 50%), 3.0 s elapsed",
                   "simulate x: t = 8.000 s of 10 s ( 80%), 4.5 s elapsed"]


def test_json_outputs_are_strict(tmp_path):
    from fjrm_cg.io.outputs import write_json_atomic
    path = write_json_atomic(tmp_path / "x.json", {"a": float("nan"), "b": [1.0, float("inf")], "c": (2,)})
    assert json.loads(path.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict {c}")) == \
        {"a": None, "b": [1.0, None], "c": [2]}


@pytest.mark.parametrize("command", [[], ["scenario"], ["simulate"], ["codegen"], ["crosscheck"], ["deploy-study"],
                                     ["reproduce"], ["sweep"], ["verify"]])
@pytest.mark.parametrize("flag", ["--help", "-h"])
def test_every_help_works(command, flag, capsys):
    with pytest.raises(SystemExit) as info:
        main([*command, flag])
    assert info.value.code == 0
    assert "usage: fjrm-cg" in capsys.readouterr().out


@pytest.mark.slow
@pytest.mark.parametrize("quiet", [False, True])
def test_long_commands_report_progress_unless_quiet(quiet, tmp_path, cache_dir, capsys):
    args = ["sweep", "--n", "2", "--seed", "1", "--T", "0.05", "--out", str(tmp_path / "s"), "--cache", str(cache_dir)]
    assert main(args + (["--quiet"] if quiet else [])) == EXIT_OK
    err = capsys.readouterr().err
    if quiet:
        assert err == ""
    else:   # stderr is not a terminal here: plain lines, runs done/total
        assert "fjrm-cg: sweep runs: 2 to run" in err and "sweep runs: 2/2 done" in err


@pytest.mark.parametrize("argv, expected", [
    (["simulate", "--T", "-1"], "argument --T: '-1' must be a finite number > 0"),
    (["simulate", "--T", "nan"], "argument --T: 'nan' must be a finite number > 0"),
    (["simulate", "--bogus"], "unrecognized arguments: --bogus"),
    (["simulate", "--links", "1"], "--links: links = 1: must be 2 or 3"),
    (["simulate", "--controller", "dnismko"], "--controller: controller 'dnismko' is unknown"),
    (["simulate", "--T", "0.00015"], "--T: T = 0.00015: must be a whole number of steps"),
], ids=["negative", "nan", "unknown-option", "links", "controller", "whole-steps"])
def test_a_bad_command_line_is_one_line_exit_2(argv, expected, tmp_path, capsys):
    """Not argparse's usage block: one line naming the option (docs/reliability.md)."""
    try:
        status = main([*argv, "--out", str(tmp_path / "o")])
    except SystemExit as exc:       # argparse's own errors leave through parser.exit
        status = exc.code
    assert status == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err and "usage:" not in err, err


@pytest.mark.parametrize("argv, option", [
    (["crosscheck", "--count", "1000000000"], "--count"),
    (["sweep", "--n", "1000000000", "--seed", "0"], "--n"),
    (["sweep", "--n", "1e9", "--seed", "0"], "--n"),
    (["claims", "--plants", "1000000000"], "--plants"),
    (["deploy-study", "--Ts", *["1e-4"] * 101], "--Ts"),
])
def test_a_count_beyond_its_bound_is_one_line_exit_2(argv, option, tmp_path, capsys):
    """Every count has an upper bound from memory and time (issue 24 item 6: crosscheck
    --count 1e9 grew by 22 MB/s; sweep --n 1e9 would run for days)."""
    try:
        rc = main([*argv, "--out", str(tmp_path / "o"), "--quiet"])
    except SystemExit as exc:         # argparse's bound, before anything is opened
        rc = exc.code
    assert rc == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and option in err and ("100,000" in err or "10,000" in err or "at most 100" in err), err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("value, words", [
    ("1e-300", "expected a comma list of at most 8 sample times in [1e-06, 10] s"),     # a traceback once
    (",".join(["1e-4"] * 1000), "1000 values"),                                         # ran for over 120 s
    ("1e-7", "T / Ts at most 10,000,000 samples"),                                      # grew 81 MB/s
    ("abc", "'abc': not a number"), ("inf", "'inf'"), ("11", "'11'"),
])
def test_float_ts_is_bounded_and_checked_first(value, words, tmp_path, capsys):
    """issue 32 item 3: crosscheck --real float --float-ts refuses, before building anything, a
    list longer than MAX_FLOAT_TS and a sample time giving more than MAX_FLOAT_LOOP_SAMPLES."""
    rc = main(["crosscheck", "--real", "float", "--float-ts", value, "--out", str(tmp_path / "o"), "--quiet"])
    assert rc == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--float-ts" in err and words in err, err
    assert not (tmp_path / "o" / "build").exists()


def test_float_ts_defaults_to_the_scenarios_ts_and_three_times_it():
    """issue 30 item 6: the float loops ran at a hard-coded 1e-4 / 3e-4 s whatever the scenario's Ts."""
    import dataclasses

    from fjrm_cg.cli.crosscheck import float_ts_list
    from symbolic import ScenarioParams
    sc = dataclasses.replace(ScenarioParams.section4(), Ts=1e-3)
    assert float_ts_list(None, sc) == [1e-3, 3e-3]
    assert float_ts_list(None, ScenarioParams.section4()) == [1e-4, 3e-4]
    assert float_ts_list("2e-4, 5e-4", sc) == [2e-4, 5e-4]
