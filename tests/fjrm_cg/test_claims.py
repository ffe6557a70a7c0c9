"""Claims that survive a change of horizon (issue 11): the verdicts per window of a longer run
and over uncertain plants, decided by the same claim code as claims.md."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fjrm_cg.cli import EXIT_BAD_INPUT, main
from fjrm_cg.studies.claims import window_metrics


@pytest.fixture(scope="module")
def study(tmp_path_factory, cache_dir):
    out = tmp_path_factory.mktemp("claims") / "C"
    rc = main(["claims", "--T", "20", "--windows", "5-10,15-20", "--plants", "2", "--out", str(out), "--quiet",
               "--cache", str(cache_dir)])
    assert rc == 0
    return json.loads((out / "claims_windows.json").read_text())


@pytest.mark.slow
def test_every_claim_has_a_verdict_per_window_and_a_plant_count(study):
    assert len(study["columns"]) == 3 and study["n_plants"] == 2
    for c in study["claims"]:
        assert len(c["verdicts"]) == 3 and len(c["measured"]) == 3
        assert c["plants_decided"] in (0, 2)
        assert c["robustness"] in ("robust", "depends on the window", "depends on the plant", "not measurable")


@pytest.mark.slow
def test_the_iss_headline_depends_on_the_window(study):
    """The 13x of the paper's window shrinks later: the slow ISS mode (-0.58 1/s) decays."""
    c = next(c for c in study["claims"] if c["claim"] == "ISS gives lower steady-state position errors than LSS")
    ratios = [float(m.split("(ratio ")[1].split(",")[0]) for m in c["measured"]]
    assert ratios[0] < 0.1 and ratios[2] > 3 * ratios[0]


@pytest.mark.slow
def test_window_metrics_of_the_paper_window_match_the_run_metrics(section4_run):
    from fjrm_cg.run.metrics import run_metrics
    w = window_metrics(section4_run, 5.0, 10.0)
    r = run_metrics(section4_run)
    np.testing.assert_allclose(w["tail_rms_e"], r["tail_rms_e"], rtol=0.05)     # 1 ms rows vs every step
    assert w["settle_time"] == r["settle_time"]


def test_bad_windows_are_refused(tmp_path):
    assert main(["claims", "--windows", "10-5", "--out", str(tmp_path / "x")]) == EXIT_BAD_INPUT
    assert main(["claims", "--windows", "a-b", "--out", str(tmp_path / "y")]) == EXIT_BAD_INPUT
