"""The user's own robot through every command: the examples' arms simulate, generate C that
compiles and cross-checks, and verify for any number of links."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import pytest

from fjrm_cg.cli import EXIT_OK, main
from fjrm_cg.io.scenario_file import read_scenario

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "examples"


def _defaults(header: Path) -> str:
    return re.search(r"#define FJRM_DNISMCO_P_DEFAULTS (\{.*\})", header.read_text()).group(1)


@pytest.mark.slow
def test_own_two_link_arm_generates_builds_and_crosschecks(tmp_path, cache_dir, committed_module_dir, monkeypatch):
    f = EXAMPLES / "light_stiff_2link.toml"
    out = tmp_path / "D"
    assert main(["codegen", "--scenario", str(f), "--out", str(out)]) == EXIT_OK
    assert _defaults(out / "fjrm_dnismco.h") != _defaults(committed_module_dir / "fjrm_dnismco.h")
    subprocess.run(["make", "-s", "-C", str(out)], check=True, capture_output=True)
    assert (out / "libfjrm_dnismco.a").is_file() and (out / "fjrm_dnismco_demo").is_file()
    x = tmp_path / "x"
    assert main(["crosscheck", "--scenario", str(f), "--T", "1", "--count", "1000", "--out", str(x),
                 "--cache", str(cache_dir)]) == EXIT_OK
    data = json.loads((x / "crosscheck.json").read_text())
    assert data["passed"] is True and data["scenario"] == "light-stiff-2link"
    assert all(c["max_ulp"] == 0 for c in data["checks"] if not c["name"].startswith("sampled"))
    monkeypatch.chdir(REPO)        # the committed Section 4 module is untouched
    assert main(["codegen", "--check"]) == EXIT_OK


@pytest.mark.slow
@pytest.mark.parametrize("example", ["four_link.toml", "six_link.toml"])
def test_many_link_arm_tracks_and_its_c_crosschecks(example, tmp_path, cache_dir):
    f = EXAMPLES / example
    n = read_scenario(f).n
    sim = tmp_path / "sim"
    assert main(["simulate", "--scenario", str(f), "--out", str(sim), "--no-figures", "--cache", str(cache_dir)]) == EXIT_OK
    m = json.loads((sim / "metrics.json").read_text())
    assert m["status"] == "ok" and m["T"] == 10.0 and m["constraint_held"] is True
    assert len(m["tail_max_abs_e"]) == n and max(m["tail_max_abs_e"]) < 1e-4
    x = tmp_path / "x"
    assert main(["crosscheck", "--scenario", str(f), "--T", "0.3", "--count", "300", "--out", str(x),
                 "--cache", str(cache_dir)]) == EXIT_OK
    data = json.loads((x / "crosscheck.json").read_text())
    assert data["passed"] is True
    assert all(c["max_ulp"] == 0 for c in data["checks"] if not c["name"].startswith("sampled"))


@pytest.mark.slow
def test_verify_three_link_reports_extremes_and_method(tmp_path, cache_dir, capsys):
    out = tmp_path / "v"
    assert main(["verify", "--scenario", str(EXAMPLES / "three_link.toml"), "--out", str(out),
                 "--cache", str(cache_dir)]) == EXIT_OK
    printed = capsys.readouterr().out
    assert "grid of 447^2 = 199809 points" in printed and "IPOPT on the Rayleigh quotient" in printed
    data = json.loads((out / "report.json").read_text())
    assert data["identities_passed"] is True
    ia = data["inertia_actual"]
    assert 0 < ia["lambda_min"] < ia["lambda_max"] and len(ia["q_at_min"]) == 2
    rows = next(iter(data["conditions"].values()))
    assert len(rows) == 17
    uses_lmax = {r["key"] for r in rows if "lambda_max(M)" in r["extremes"]}
    assert {"28.2", "65.2", "71.1"} <= uses_lmax
    md = (out / "report.md").read_text()
    assert "3 links, M depends on the relative angles q2..q3" in md and "| lambda(M) used |" in md
