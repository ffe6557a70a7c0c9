"""The docs' benchmark tables are rendered from recorded runs, never typed (issue 13)."""

from __future__ import annotations

import json
import re

import pytest

from benchmarks.record import RESULTS_DIR, Recorder, read_results
from benchmarks.tables import RENDERERS, TablesError, doc_files, render_text, stale_blocks, update_docs

_USED = re.compile(r"<!-- bench:([a-z0-9_.]+) -->")


def test_every_marked_block_matches_its_recorded_run():
    assert stale_blocks() == []


def test_every_renderer_is_used_and_every_benchmark_recorded():
    used = {key for path in doc_files() for key in _USED.findall(path.read_text())}
    assert used == set(RENDERERS)
    for benchmark in {r.benchmark for r in RENDERERS.values()}:
        meta, lines = read_results(benchmark)
        assert lines, benchmark
        assert meta["command"].startswith(f"python benchmarks/bench_{benchmark}.py"), meta
        assert {"date", "cpu", "cores", "commit"} <= set(meta)


def test_recorded_goals_are_met():
    """The recorded runs meet the issues' goals (the tables show the same records)."""
    _, (step,) = read_results("step_latency")
    assert step["goals_met"] and step["casadi_python_ns"] / step["baked_ns"] >= step["baked_goal_ratio"], step
    assert step["casadi_python_ns"] / step["step_prepared_ns"] >= step["runtime_goal_ratio"], step
    _, runs = read_results("reproduce")
    assert runs and all(r["target_met"] and r["crosscheck_passed"] for r in runs), runs
    _, (sweep,) = read_results("sweep")
    assert sweep["goal_met"] and sweep["identical"], sweep
    _, (startup,) = read_results("startup")
    assert startup["goal_met"] and startup["help_heavy_modules"] == [], startup
    assert startup["help_s"] <= startup["goal_help_s"] and startup["scenario_check_s"] <= startup["goal_scenario_check_s"]
    _, (tune,) = read_results("tune")
    assert tune["target_met"] and tune["gains_good"] and tune["wall_s"] <= tune["target_s"], tune
    assert all(e <= h for tails in tune["tails"] for e, h in zip(tails, tune["hand_tuned_tail"])), tune
    _, (rbd,) = read_results("rbd")
    assert rbd["goal_met"] and all(rbd["goals"].values()) and len(rbd["goals"]) == 5, rbd["goals"]
    ns = rbd["ns"]
    assert ns["ours_M"] <= ns["pin_crba"] and ns["ours_h"] <= ns["pin_nle"] and ns["ours_fd"] <= ns["pin_aba"], ns
    assert ns["ours_mhg"] <= ns["pin_crba"] + ns["pin_nle"] + ns["pin_gravity"], ns
    assert max(rbd["agreement"].values()) <= 1e-12, rbd["agreement"]
    _, (arm,) = read_results("arm_loop")
    assert arm["goal_met"] and arm["loops"]["panda"]["run_s"] <= arm["run_goal_s"], arm["loops"]["panda"]
    _, rows = read_results("certify")
    assert {r["scenario"] for r in rows} >= {"section4", "three_link", "four_link", "six_link", "panda"}, rows
    # every verdict proven, the searched values inside, the width goal where it applies (n <= 3)
    assert all(r["goal_met"] for r in rows) and any(r["width_goal"] is not None for r in rows), rows
    _, emulated = read_results("emulate")
    goal = [r for r in emulated if r.get("goal_row")]
    assert len(goal) == 1 and goal[0]["cycles"][0] / goal[0]["mhz"] <= goal[0]["goal_us"], goal
    assert goal[0]["max_ulp"] == 0 and goal[0]["statuses_equal"], goal


def test_recorded_scaling_supports_the_prose():
    """docs/performance.md "Scaling": nothing above n^3; generation + gcc grows fastest, then the
    RK4 step's instructions, and the C step more slowly than both."""
    _, lines = read_results("scaling")
    (fit,) = [x["growth_exponent"] for x in lines if "growth_exponent" in x]
    assert max(fit.values()) < 3.0, fit
    assert fit["simulator_compile_s"] > fit["rk4_step_instructions"] > fit["c_step_instructions"], fit
    assert fit["rk4_step_instructions"] > fit["c_step_ns"], fit
    assert max(x["n"] for x in lines if "n" in x) >= 6


def _doc(tmp_path, text):
    (tmp_path / "docs").mkdir()
    (tmp_path / "README.md").write_text(text)
    return tmp_path


def test_a_typed_number_is_found_and_rewritten(tmp_path):
    rendered = render_text("x <!-- bench:step_latency.prepared --><!-- /bench:step_latency.prepared --> y")
    typed = re.sub(r"-->[0-9]+ ns", "-->1 ns", rendered)      # the figure typed over, its CPU kept
    assert typed != rendered
    root = _doc(tmp_path, typed)
    assert stale_blocks(root) == ["README.md: bench:step_latency.prepared"]
    assert update_docs(root) == [root / "README.md"]
    assert (root / "README.md").read_text() == rendered
    assert stale_blocks(root) == []


def test_unknown_marker_and_missing_results_are_named(tmp_path):
    root = _doc(tmp_path, "<!-- bench:nosuch --><!-- /bench:nosuch -->")
    with pytest.raises(TablesError, match="bench:nosuch: no such table"):
        stale_blocks(root)
    empty = tmp_path / "results"
    empty.mkdir()
    with pytest.raises(TablesError, match="no results file sweep.jsonl.*bench_sweep.py --record"):
        render_text("<!-- bench:sweep --><!-- /bench:sweep -->", empty)


def test_results_lacking_a_field_are_reported(tmp_path):
    meta, (line,) = read_results("sweep")
    del line["runs_per_s"]
    (tmp_path / "sweep.jsonl").write_text("\n".join(json.dumps(x) for x in
                                                    [{"benchmark": "sweep", "meta": meta}, line]) + "\n")
    with pytest.raises(TablesError, match="sweep.jsonl lacks 'runs_per_s'"):
        render_text("<!-- bench:sweep --><!-- /bench:sweep -->", tmp_path)


def test_recorder_writes_provenance_then_lines(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("benchmarks.record.RESULTS_DIR", tmp_path)
    rec = Recorder("demo", record=True, argv=["benchmarks/bench_demo.py", "--n", "3", "--record"])
    rec.emit({"x": 1.5})
    path = rec.close()
    assert json.loads(capsys.readouterr().out) == {"benchmark": "demo", "x": 1.5}
    meta, lines = read_results("demo", tmp_path)
    assert meta["command"] == "python benchmarks/bench_demo.py --n 3"
    assert lines == [{"benchmark": "demo", "x": 1.5}]
    assert path == tmp_path / "demo.jsonl" and not list(tmp_path.glob(".*tmp"))
    assert RESULTS_DIR.name == "results"


@pytest.mark.parametrize("text", [
    "<!-- bench:sweep --> a typed 9.9 runs/s with no closing marker",
    "<!-- bench:sweep -->x<!-- /bench:sweep-->",
    "<!--bench:sweep-->x<!--/bench:sweep-->",
    "<!-- bench:Sweep -->x<!-- /bench:Sweep -->",
    "<!-- /bench:sweep --> a closing marker alone",
], ids=["unclosed", "closing-without-space", "no-spaces", "upper-case", "closing-alone"])
def test_a_malformed_marker_is_an_error_naming_file_and_line(tmp_path, text):
    root = _doc(tmp_path, "intro\n\n" + text + "\n")
    with pytest.raises(TablesError, match=r"README.md:3: .*not half of a block"):
        stale_blocks(root)


@pytest.mark.parametrize("content, message", [
    ('{"benchmark": "sweep", "meta": {}}\n{"benchmark": "sweep", "n": 4', r"sweep.jsonl:2: not JSON"),
    ('{"benchmark": "sweep", "meta": {}}\n[1]\n', r"sweep.jsonl:2: not a JSON object"),
    ('{"benchmark": "sweep", "meta": {}}\n', r"sweep.jsonl: holds no measurement"),
    ('{"benchmark": "sweep", "n": 1}\n{"benchmark": "sweep", "n": 1}\n', r"first line must be the run's provenance"),
], ids=["truncated", "not-an-object", "provenance-only", "no-provenance"])
def test_a_damaged_results_file_is_named(tmp_path, content, message):
    (tmp_path / "sweep.jsonl").write_text(content)
    with pytest.raises(TablesError, match=message):
        render_text("<!-- bench:sweep --><!-- /bench:sweep -->", tmp_path)


def test_a_field_of_the_wrong_type_is_reported(tmp_path):
    meta, (line,) = read_results("sweep")
    line["runs_per_s"] = "fast"
    (tmp_path / "sweep.jsonl").write_text("\n".join(json.dumps(x) for x in
                                                    [{"benchmark": "sweep", "meta": meta}, line]) + "\n")
    with pytest.raises(TablesError, match="field of the wrong type or value"):
        render_text("<!-- bench:sweep --><!-- /bench:sweep -->", tmp_path)


def test_update_writes_nothing_when_one_file_fails(tmp_path):
    root = _doc(tmp_path, "<!-- bench:sweep -->typed<!-- /bench:sweep -->\n")
    (root / "docs" / "z.md").write_text("<!-- bench:nosuch --><!-- /bench:nosuch -->\n")
    with pytest.raises(TablesError, match="no such table"):
        update_docs(root)
    assert (root / "README.md").read_text() == "<!-- bench:sweep -->typed<!-- /bench:sweep -->\n"
    assert sorted(p.name for p in root.rglob("*")) == ["README.md", "docs", "z.md"]


def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    from benchmarks.tables import main
    root = _doc(tmp_path, "<!-- bench:nosuch -->")
    assert main(["--check", "--root", str(root)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "README.md:1" in err, err
    (root / "README.md").write_text("<!-- bench:sweep -->typed<!-- /bench:sweep -->")
    assert main(["--check", "--root", str(root)]) == 1
    assert main(["--root", str(root)]) == 0 and main(["--check", "--root", str(root)]) == 0
