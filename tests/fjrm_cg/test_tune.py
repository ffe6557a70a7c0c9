"""``fjrm-cg tune`` (issue 22 item 3): gains for the Quanser-like arm of examples/, with its
10 N m motors, at least as good as the hand-tuned ones of the issue."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from fjrm_cg.cli import EXIT_BAD_INPUT, EXIT_OK, main
from fjrm_cg.io.scenario_file import read_scenario
from fjrm_cg.studies.tune import TuneSettings, start_gains
from symbolic import ParameterError, ScenarioParams

REPO = Path(__file__).resolve().parents[2]
QUANSER = REPO / "examples" / "quanser_like.toml"
#: The issue's hand-tuned gains on this plant: tail max |e| per joint [rad] (measured there
#: without a torque limit, with a peak of 48.6 N m).
HAND_TUNED_TAIL = (1.76e-4, 8.97e-5)
LIMIT = 10.0


def test_start_is_scaled_to_the_plant():
    """K2 = 500 Jm and K1 = 50 M_ii(q0): Section 4's own gains (K1 = K2 = 500) to within its
    M_ii, and small ones for the light arm."""
    s4 = start_gains(ScenarioParams.section4())
    assert s4.K2 == (500.0, 500.0)
    assert 250 < min(s4.K1) and max(s4.K1) < 600
    light = start_gains(read_scenario(QUANSER))
    assert light.K2 == pytest.approx((1.0, 0.4))
    assert max(light.K1) < 10 and light.zeta1 == light.zeta2 > 1e-4


def test_settings_are_bounded():
    with pytest.raises(ParameterError, match="--plants = 65"):
        TuneSettings(plants=65)
    with pytest.raises(ParameterError, match="--evaluations = 1"):
        TuneSettings(evaluations=1)


@pytest.mark.slow
def test_tune_beats_the_hand_tuned_gains_within_the_torque_limit(tmp_path, cache_dir):
    out = tmp_path / "tune"
    rc = main(["tune", "--scenario", str(QUANSER), "--evaluations", "14", "--plants", "1", "--out", str(out),
               "--cache", str(cache_dir), "--no-figures", "--quiet"])
    assert rc == EXIT_OK
    record = json.loads((out / "tune.json").read_text())
    assert record["passed"] and record["evaluations"] <= 14
    history = record["history"]
    assert all(b <= a for a, b in zip(history, history[1:]))       # the best so far never worsens
    for s in record["scores"]:
        assert s["status"] == "ok", s
        assert all(e <= h for e, h in zip(s["tail_max_abs_e"], HAND_TUNED_TAIL)), s
        assert max(s["max_abs_tau"]) <= LIMIT            # the applied torque: saturated, never above
    # the written scenario is the tuned one, and a plain simulate of it reproduces the tuner's run
    tuned = read_scenario(out / "tuned.toml")
    assert tuned.torque_limit == (LIMIT, LIMIT)
    sim_out = tmp_path / "sim"
    assert main(["simulate", "--scenario", str(out / "tuned.toml"), "--out", str(sim_out), "--cache",
                 str(cache_dir), "--no-figures", "--quiet"]) == EXIT_OK
    metrics = json.loads((sim_out / "metrics.json").read_text())
    actual = next(s for s in record["scores"] if s["plant"] == "actual")
    # runtime gains and baked ones agree to rounding (constants folded differently)
    np.testing.assert_allclose(metrics["tail_max_abs_e"], actual["tail_max_abs_e"], rtol=1e-6)
    assert "Gain conditions" in (out / "tune.md").read_text()


def test_tune_needs_a_scenario(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["tune", "--out", str(tmp_path / "o")])
    assert info.value.code == EXIT_BAD_INPUT
    assert "--scenario" in capsys.readouterr().err


@pytest.mark.slow
def test_sampled_tune_scores_the_loop_the_c_module_runs(tmp_path, cache_dir):
    """``tune --sampled``: every candidate in the sampled-data loop at Ts; the tuned plant's
    score is what the sampled-data simulator gives at the tuned gains (to rounding: runtime
    against baked parameters), and sensors change the scores (their own libraries)."""
    from fjrm_cg.run.sampled import SampledDataSimulator, controller_params
    from fjrm_cg.run.sensors import SensorModel
    from fjrm_cg.studies.tune import SampledScoring, tune, tuned_run
    from fjrm_cg import build_controller
    sc = read_scenario(QUANSER)
    exact = tune(sc, TuneSettings(plants=0, evaluations=4, workers=1, scoring=SampledScoring()), cache_dir=cache_dir)
    (score,) = exact.scores
    assert score.status == "ok" and isinstance(exact.scoring, SampledScoring), score
    tuned = exact.scenario
    c = build_controller("dnismco", tuned)
    direct = SampledDataSimulator(tuned, c, tuned.Ts, params=controller_params(c, tuned.Ts),
                                  cache_dir=cache_dir).run().metrics
    np.testing.assert_allclose(direct.tail_max_abs_e, score.tail_max_abs_e, rtol=1e-6)
    recorded = tuned_run(exact, cache_dir=cache_dir)            # the figures' run: the same loop
    np.testing.assert_allclose(recorded.metrics.tail_max_abs_e, score.tail_max_abs_e, rtol=1e-12)
    coarse = SampledScoring(sensors=SensorModel(counts_q=(4096, 4096), counts_qm=(4096, 4096)))
    quantised = tune(sc, TuneSettings(plants=0, evaluations=2, workers=1, scoring=coarse), cache_dir=cache_dir)
    assert quantised.start_scores[0].score != exact.start_scores[0].score     # 4,096 counts/rev is seen


def test_sensor_options_need_sampled(tmp_path, capsys):
    assert main(["tune", "--scenario", str(QUANSER), "--counts", "4096", "--out", str(tmp_path / "o")]) == EXIT_BAD_INPUT
    assert "--counts describe the sensors of the sampled-data loop; add --sampled" in capsys.readouterr().err


def test_a_tune_where_every_candidate_fails_keeps_its_record(tmp_path, cache_dir, capsys):
    """issue 36 item 1: Section 4 at dt = Ts = 0.02 s diverges for every candidate; with the
    figures on, tune exited 3 and wrote nothing. Now: exit 1, tune.md, tune.json and tuned.toml
    with each plant's failure, and one warning line for the figures it could not draw."""
    import dataclasses

    from fjrm_cg.cli import EXIT_FAILED
    from fjrm_cg.io.scenario_file import builtin_scenario, scenario_text
    path = tmp_path / "diverging.toml"
    path.write_text(scenario_text(dataclasses.replace(builtin_scenario("section4"), T=0.5, dt=0.02, Ts=0.02)))
    out = tmp_path / "t"
    rc = main(["tune", "--scenario", str(path), "--evaluations", "2", "--plants", "0", "--out", str(out), "--quiet",
               "--cache", str(cache_dir)])
    assert rc == EXIT_FAILED
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no figures" in err, err
    record = json.loads((out / "tune.json").read_text())
    assert record["passed"] is False and all(s["status"] != "ok" for s in record["scores"])
    assert all(s["message"] for s in record["scores"])      # why each plant failed
    assert (out / "tune.md").is_file() and (out / "tuned.toml").is_file()


@pytest.mark.parametrize("name", ["nelder-mead", "cma-es"])
def test_each_search_gets_exactly_its_budget_and_is_seeded(name):
    """issue 30 item 3: the searches compared at equal budgets (scipy's maxfev and cma's
    maxfevals overshoot by up to a population: 21 candidates for 12 before the count), the
    same seed giving the same points, on a quadratic bowl of the tuner's 8 log-factors."""
    from fjrm_cg.studies.tune import SEARCHES, TUNED
    target = np.linspace(-1.0, 1.0, len(TUNED))

    def run(seed):
        calls = []

        def objective(z):
            calls.append(np.array(z))
            return float(np.sum((np.asarray(z) - target) ** 2))
        best = SEARCHES[name].minimize(objective, len(TUNED), 30, seed)
        return best, calls

    best, calls = run(0)
    assert len(calls) == 30 and np.allclose(calls[0], 0.0)        # the start first
    assert np.sum((best - target) ** 2) < np.sum(target ** 2)     # better than the start
    again, calls_again = run(0)
    assert np.array_equal(best, again) and all(np.array_equal(a, b) for a, b in zip(calls, calls_again))


VERTICAL = REPO / "examples" / "vertical_2link.toml"


@pytest.mark.slow
@pytest.mark.parametrize("controller, objective", [("fsf", "tracking-torque"), ("motor_pd", "tracking-torque"),
                                                   ("fsf", "tracking")])
def test_tune_chooses_a_real_arm_baselines_gains(controller, objective, tmp_path, cache_dir):
    """issue 30 item 4: the real-arm baselines go through the same tuner: their section of the
    tuned scenario is what the search chose, the score is tracking + time at the limit +
    chatter (docs/robot.md "Tuning"), and the paper's conditions are not run for them."""
    out = tmp_path / "t"
    rc = main(["tune", "--scenario", str(VERTICAL), "--controller", controller, "--evaluations", "8", "--plants", "1",
               "--objective", objective, "--out", str(out), "--cache", str(cache_dir), "--no-figures", "--quiet"])
    record = json.loads((out / "tune.json").read_text())
    assert rc == (EXIT_OK if record["passed"] else 1)
    assert record["controller"] == controller and record["conditions_passed"] is None
    tuned = read_scenario(out / "tuned.toml")
    assert tuned.controller == controller
    assert dataclasses.asdict(getattr(tuned, controller)) == record["gains"] != record["start"]
    assert record["objective"] == objective
    for s in record["scores"] + record["start_scores"]:
        if s["status"] == "ok":
            torque = s["torque_use"] + s["chatter"] if objective == "tracking-torque" else 0.0
            assert s["score"] == pytest.approx(s["tracking"] + torque, abs=1e-12)
            assert s["chatter"] > 0 and s["torque_use"] >= 0
    assert "do not apply to " + controller in (out / "tune.md").read_text()


def test_tune_refuses_a_paper_baseline(tmp_path, capsys):
    assert main(["tune", "--scenario", str(VERTICAL), "--controller", "lss", "--out", str(tmp_path / "o")]) \
        == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "tune chooses the gains of dnismco, motor_pd, fsf" in err, err
