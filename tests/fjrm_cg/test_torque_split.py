"""Where the torque goes (fjrm_cg/report/torque_split.py, issue 30 item 2): DNISMCO's torque (25) split
into its law's terms, which sum to it; metrics.json and the figure of simulate."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fjrm_cg import build_controller
from fjrm_cg.cli import EXIT_OK, main
from fjrm_cg.studies.crosscheck import random_points
from symbolic import ScenarioParams

#: The terms are the same products summed in another order than (25): a few ulp of the
#: largest term, relative to the torque.
SUM_RTOL = 1e-12


@pytest.mark.parametrize("name", ["dnismco", "lss", "nnc", "nn_tsmd", "snnc"])
def test_the_terms_sum_to_the_commanded_torque(name):
    """At 200 seeded operating points (t, y, xi) of each DNISMCO-family law: the seven terms
    add up to the output (25) with (49) in it."""
    sc = ScenarioParams.section4()
    c = build_controller(name, sc)
    assert c.torque_split is not None and c.torque_split.name_out() == [
        "feedback", "integral", "barrier", "feedforward", "nn", "do", "filters"]
    for t, y, xs, _ in random_points(c, sc, 200, seed=3202):
        xi = xs[:c.nx]
        total = sum(np.asarray(v, dtype=float).ravel() for v in c.torque_split(t, y, xi))
        tau = np.asarray(c.output(t, y, xi), dtype=float).ravel()
        assert np.abs(total - tau).max() <= SUM_RTOL * max(1.0, np.abs(tau).max())


def test_simulate_writes_the_split(tmp_path, cache_dir, capsys):
    """simulate: metrics.json's torque_split (peak and RMS per term and joint), its figure, and a
    line per joint naming the largest terms."""
    out = tmp_path / "s"
    assert main(["simulate", "--T", "0.2", "--cache", str(cache_dir), "--out", str(out), "--quiet"]) == EXIT_OK
    split = json.loads((out / "metrics.json").read_text())["torque_split"]
    assert len(split["peak"]["feedback"]) == 2 and (out / "torque_split.png").is_file()
    assert all(split["peak"][k][j] >= split["rms"][k][j] >= 0 for k in split["terms"] for j in range(2))
    assert capsys.readouterr().out.count("torque terms, peak:") == 2
