"""Verification: identities (and their failure on wrong laws), gain conditions, feasibility,
linear analysis, the TOML parameter file and the verify command."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from fjrm_cg.cli import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, EXIT_RUN_FAILED, main
from fjrm_cg.studies.verify import MUTATIONS, load_gains_toml
from symbolic import DnismcoGains, LawMutation, ParameterError, ScenarioParams, build_dnismco
from symbolic import paper_gain_sets
from verification.conditions import CONDITIONS, evaluate_conditions, inertia_extremes
from verification.feasibility import gains_from_solution, nearest_feasible
from verification.linear import filter_analysis, iss_analysis, linearised_closed_loop
from verification import lyapunov
from verification.lyapunov import IDENTITY_TOL, check_do_error, check_dV1, check_full_law, check_ideal_law
from verification.lyapunov_chain import (check_do_energy, check_filter_errors, check_nn_update,
                                         sigma_modification_forms)
from verification.numpy_oracle import section4_M

CHECKS = {
    "dV1": lambda sc, m: check_dV1(sc, build_dnismco(sc.nominal, sc.gains, sc.reference, mutation=m), samples=60),
    "ideal": lambda sc, m: check_ideal_law(sc, mutation=m, samples=60),
    "do": lambda sc, m: check_do_error(sc, build_dnismco(sc.nominal, sc.gains, sc.reference, mutation=m), samples=60),
    "full": lambda sc, m: check_full_law(sc, build_dnismco(sc.nominal, sc.gains, sc.reference, mutation=m), samples=60),
    "nn": lambda sc, m: check_nn_update(sc, build_dnismco(sc.nominal, sc.gains, sc.reference, mutation=m), samples=60),
    "do_energy": lambda sc, m: check_do_energy(sc, build_dnismco(sc.nominal, sc.gains, sc.reference, mutation=m),
                                               samples=60),
    "fof1": lambda sc, m: check_filter_errors(sc, build_dnismco(sc.nominal, sc.gains, sc.reference, mutation=m),
                                              samples=60)[0],
    "fof2": lambda sc, m: check_filter_errors(sc, build_dnismco(sc.nominal, sc.gains, sc.reference, mutation=m),
                                              samples=60)[1],
}

#: Which wrong law each identity must catch.
MUST_FAIL = {
    "dV1": ["Psi dropped from (49)"],
    "ideal": ["K1 sign flipped in (49)", "Psi dropped from (49)", "integral gain 1.5 k2 in (49)"],
    "do": ["G_NN dropped from the DO (47)"],
    "full": ["K1 sign flipped in (49)", "Psi dropped from (49)", "integral gain 1.5 k2 in (49)"],
    "nn": ["NN learning signals of (41)-(42) with the wrong sign"],
    "do_energy": ["G_NN dropped from the DO (47)"],
    "fof1": ["FOF1 (33) with 2 zeta1"],
    "fof2": ["FOF1 (33) with 2 zeta1"],
}


def test_full_law_check_alone_misses_a_wrong_filter(section4):
    """Why the filter checks exist (issue 11): the full-law identity reads the filter estimates
    from the controller, so a filter with 2 zeta1 passes it; the FOF checks catch it."""
    assert CHECKS["full"](section4, MUTATIONS["FOF1 (33) with 2 zeta1"]).passed
    assert not CHECKS["fof1"](section4, MUTATIONS["FOF1 (33) with 2 zeta1"]).passed


def test_printed_steps_fail_and_corrected_forms_hold(section4):
    printed, corrected = sigma_modification_forms()
    assert not printed.passed and printed.residual < 0 and corrected.passed and corrected.residual >= 0
    c = build_dnismco(section4.nominal, section4.gains, section4.reference)
    assert not check_do_energy(section4, c, printed_sign=True, samples=60).passed
    g = section4.gains.__class__(**{**section4.gains.__dict__, "Ko": (400.0, 600.0)})
    sc = section4.__class__(**{**section4.__dict__, "gains": g})
    assert not check_do_energy(sc, build_dnismco(sc.nominal, g, sc.reference), samples=60).passed


@pytest.mark.slow
def test_lyapunov_frontier_and_bound(section4, cache_dir):
    from fjrm_cg.studies.lyapunov_study import implied_bound, lyapunov_runs
    run, = lyapunov_runs(section4, names=("dnismco",), cache_dir=cache_dir)
    V3, dV3 = run.terms["V3"], run.dV3
    for th, N in run.frontier:          # N is the smallest constant that covers the run
        assert np.all(dV3 <= -th * V3 + N + 1e-9 * abs(N)) and np.isclose(np.max(dV3 + th * V3), N)
    for (_, bound), ka in zip(run.implied, [section4.gains.ka] * len(run.implied)):
        assert all(b >= m for b, m in zip(bound, run.measured_tail))     # a bound, if a loose one
        assert all(b <= k for b, k in zip(bound, ka))
    assert implied_bound(0.0, 1e-12, 1.0, 0.0, (0.1,))[0] < 1e-6        # a small V3 gives a small bound


@pytest.mark.parametrize("check", sorted(CHECKS))
def test_identity_holds_for_dnismco(section4, check, monkeypatch):
    """Rounding only: below 1e-12 in the interior (|e| <= 0.9 ka); with the points next to the
    barrier the terms of (23) and its derivatives grow as powers of 1/(1 - |e|/ka) <= 1e6 and
    cancel in (26) (the ideal law: 1.3e-12 at these 60 points, 4e-12 at the command's 200), so
    there the bound is IDENTITY_TOL / 100."""
    r = CHECKS[check](section4, None)
    assert r.passed, r
    assert r.residual < IDENTITY_TOL / 100
    monkeypatch.setattr(lyapunov, "NEAR_BARRIER_SHARE", 0.0)
    assert CHECKS[check](section4, None).residual < 1e-12


@pytest.mark.parametrize("check, wrong", [(c, w) for c, ws in MUST_FAIL.items() for w in ws])
def test_identity_fails_for_wrong_law(section4, check, wrong):
    r = CHECKS[check](section4, MUTATIONS[wrong])
    assert not r.passed, r
    assert r.residual > 100 * r.tolerance


def test_inertia_extremes_are_global(section4):
    ext = inertia_extremes(section4.actual)
    grid = np.array([np.linalg.eigvalsh(section4_M(section4.actual, np.array([0.0, q2])))
                     for q2 in np.linspace(-np.pi, np.pi, 2001)])
    assert ext.lambda_min == pytest.approx(grid[:, 0].min(), rel=1e-12)
    assert ext.lambda_max == pytest.approx(grid[:, 1].max(), rel=1e-12)
    assert ext.grid_check <= 0.0


def test_conditions_for_the_five_sets(section4):
    sets = paper_gain_sets()
    assert len(sets) == 5
    for s in sets:
        rows = evaluate_conditions(s.gains, section4.actual, s.label)
        assert [r.key for r in rows] == [c.key for c in CONDITIONS]
        assert {r.key for r in rows if r.passed is None} == {"31", "82.3"}
    rows = {r.key: r for r in evaluate_conditions(DnismcoGains.section4(), section4.actual, "s4")}
    assert rows["28.1"].passed and rows["28.1"].margin == pytest.approx(25.0)
    assert rows["71.2"].passed is False and rows["71.2"].margin == pytest.approx(1e-4 / 2 - 1 / 100)
    assert rows["65.1"].lhs == pytest.approx(500 - 1 - 35 - 1) and rows["65.1"].rhs == pytest.approx(50)
    assert rows["65.3"].passed is False and rows["65.3"].uncertain


@pytest.mark.slow
def test_no_gain_set_meets_all_conditions_but_dropping_71_1_does(section4):
    full = nearest_feasible(section4.actual, section4.gains)
    assert not full.feasible
    relaxed = nearest_feasible(section4.actual, section4.gains, exclude=("71.1",))
    assert relaxed.feasible and relaxed.gains is not None
    rows = evaluate_conditions(gains_from_solution(DnismcoGains.section4(), relaxed.gains), section4.actual,
                               "relaxed")
    assert all(r.passed is not False for r in rows if r.key != "71.1")
    ext = inertia_extremes(section4.actual)
    assert 2 * ext.lambda_min - ext.lambda_max < 0      # the analytic reason 71.1 conflicts


def test_linear_analysis(section4, section4_run, dnismco):
    iss = iss_analysis(35.0, 20.0)
    np.testing.assert_allclose(sorted(r.real for r in iss.roots), sorted(np.roots([1, 35, 20]).real), rtol=1e-12)
    do = [f for f in filter_analysis(1e-4, 1e-4, 500.0) if f.name.startswith("DO")][0]
    assert do.bandwidth == pytest.approx(500.0, rel=1e-2)
    assert do.gain_at_disturbance == pytest.approx(500 / abs(200j + 500), rel=1e-12)
    X = np.hstack([section4_run.y, section4_run.xi])
    pts = linearised_closed_loop(section4, dnismco, section4_run.t[[0, 5000]], X[[0, 5000]])
    for p, sys in pts:
        assert p.n_states == 84 and p.unstable == 0 and p.max_real < 0
        assert sys.ninputs == 2 and sys.noutputs == 2


def _write_toml(path, **change):
    g = DnismcoGains.section4()
    fields = {"K1": list(g.K1), "K2": list(g.K2), "k1": g.k1, "k2": g.k2, "ka": list(g.ka), "b": g.b,
              "nodes": g.nodes, "gamma_C": g.gamma_C, "gamma_G": g.gamma_G, "eta_C": g.eta_C,
              "eta_G": g.eta_G, "Lambda": list(g.Lambda), "Ko": list(g.Ko), "zeta1": g.zeta1, "zeta2": g.zeta2}
    fields.update(change)
    lines = []
    for k, v in fields.items():
        if v is None:
            continue
        lines.append(f"{k} = {json.dumps(v)}")
    path.write_text("\n".join(lines) + "\n")
    return path


def test_toml_gains_round_trip(tmp_path):
    g = load_gains_toml(_write_toml(tmp_path / "g.toml", K1=450.0))
    assert g.K1 == (450.0, 450.0)
    assert load_gains_toml(_write_toml(tmp_path / "h.toml")) == DnismcoGains.section4()


@pytest.mark.parametrize("change, message", [
    ({"kappa": 3.0}, "unknown key(s) kappa"),
    ({"zeta2": None}, "missing key(s) zeta2"),
    ({"k2": -20.0}, "g.toml: k2 = -20.0: must be > 0"),
    ({"Ko": [500.0, 0.0]}, r"g.toml: Ko[1] (joint 2) = 0.0: must be > 0"),
])
def test_toml_errors_name_the_field(tmp_path, change, message):
    with pytest.raises(ParameterError) as info:
        load_gains_toml(_write_toml(tmp_path / "g.toml", **change))
    assert message in str(info.value)


@pytest.mark.slow
def test_verify_cli_with_user_params_and_strict(tmp_path, cache_dir, capsys, monkeypatch):
    from fjrm_cg.studies import verify as study
    monkeypatch.setattr(study, "EXACT_MAX_LINKS", 0)     # the exact records are test_exact.py's (20 s)
    params = _write_toml(tmp_path / "mine.toml")
    out = tmp_path / "verify"
    rc = main(["verify", "--params", str(params), "--out", str(out), "--strict", "--cache", str(cache_dir)])
    assert rc == EXIT_FAILED            # identities pass, conditions are violated, --strict
    data = json.loads((out / "report.json").read_text())
    assert data["identities_passed"] is True and data["conditions_passed"] is False
    assert len(data["mutation_table"]) == 15 and data["uncaught_mutations"] == []    # every wrong law caught
    assert list(data["conditions"]) == ["user (mine.toml)"]
    assert data["feasibility"]["feasible"] is False
    for name in ("report.md", "bode_filters_do.png", "poles.png", "inertia_eigenvalues.png"):
        assert (out / name).stat().st_size > 1000
    text = (out / "report.md").read_text()
    assert "dA = (A) + K1 s" in text and "No gain set satisfies all conditions" in text
    printed = capsys.readouterr().out
    assert "PASS  dV2/dt under DNISMCO" in printed
    # the console lists every condition its summary counts, the not evaluable ones included
    for row in data["conditions"]["user (mine.toml)"]:
        assert f" {row['key']:5s} " in printed, row["key"]
    assert "n/a      31    not evaluable: Q_max/(2 p1) <= k1 - k2/2" in printed


def test_verify_cli_bad_toml(tmp_path, capsys):
    bad = _write_toml(tmp_path / "bad.toml", nodes=None)
    assert main(["verify", "--params", str(bad), "--out", str(tmp_path / "o")]) == EXIT_BAD_INPUT
    assert "missing key(s) nodes" in capsys.readouterr().err


def test_mutation_default_is_the_paper_law():
    assert LawMutation().is_identity and not LawMutation(psi_scale=0.0).is_identity
    assert ScenarioParams.section4().gains == DnismcoGains.section4()


@pytest.mark.slow
def test_duplicate_conditions_are_found_and_reported_once(section4, tmp_path, cache_dir):
    from verification.conditions import duplicate_of
    assert duplicate_of() == {"65.4": "28.1", "82.1": "28.1", "82.2": "80"}
    rows = {r.key: r for r in evaluate_conditions(DnismcoGains.section4(), section4.actual, "s4")}
    assert rows["82.1"].duplicate_of == "28.1" and rows["28.1"].duplicate_of is None
    assert rows["65.4"].duplicate_how.startswith("the same expression") and rows["28.1"].duplicate_how is None


@pytest.mark.slow
def test_design_with_71_1_dropped_meets_every_other_condition(tmp_path):
    rc = main(["verify", "--design", "--drop", "71.1", "--out", str(tmp_path / "d"), "--quiet"])
    assert rc == 0
    d = json.loads((tmp_path / "d" / "design.json").read_text())
    assert d["design"]["exists"] and d["design"]["smallest_margin"] > 0
    for row in d["conditions"]:
        if row["key"] != "71.1" and row["passed"] is not None:
            assert row["passed"], row
    assert d["tracking"]["designed"]["status"] == "ok"


@pytest.mark.slow
def test_design_exits_1_when_its_gains_break_the_constraint(tmp_path):
    """issue 22: on the light Quanser-like arm the designer's gains (71.1 dropped) meet the
    conditions it imposes but break the output constraint in simulation: exit 1, not 0."""
    from pathlib import Path
    scenario = Path(__file__).resolve().parents[2] / "examples" / "quanser_like.toml"
    rc = main(["verify", "--scenario", str(scenario), "--design", "--drop", "71.1", "--out", str(tmp_path / "d"),
               "--quiet"])
    assert rc == EXIT_FAILED
    d = json.loads((tmp_path / "d" / "design.json").read_text())
    assert d["tracking"]["designed"]["status"] == "constraint", d["tracking"]


@pytest.mark.slow
def test_design_says_when_no_set_exists(tmp_path, capsys):
    rc = main(["verify", "--design", "--out", str(tmp_path / "d"), "--quiet"])
    assert rc == EXIT_FAILED
    assert "NO gain set meets every imposed condition" in capsys.readouterr().out
    assert main(["verify", "--design", "--drop", "99.9", "--out", str(tmp_path / "e")]) == EXIT_BAD_INPUT


@pytest.mark.slow
def test_reading_sensitivity_names_what_the_display_reading_changes(section4):
    from verification.readings import reading_sensitivity
    ext = inertia_extremes(section4.actual)
    rows = {r.key: r for r in reading_sensitivity({"original": section4.gains}, section4.actual, extremes=ext)}
    r65 = rows["65.5"]
    assert r65.verdicts["original"] == (False, False)
    assert r65.feasible_same_display == (True, False) and r65.feasible_without_71_1 == (True, False)
    assert any("every condition but 71.1" in c for c in r65.changes)
    assert rows["71.1"].changes == []


def _light_arm(path):
    """The issue-22 user's light 2-DOF arm with the paper's gains, which diverge on it at t = 0.2 ms."""
    import math
    from fjrm_cg.io.scenario_file import scenario_text
    from symbolic import DisturbanceParams, InitialState, PlantParams, ReferenceParams
    from symbolic.params import SinusoidTerm
    nom = PlantParams(lengths=(0.343, 0.267), masses=(0.4, 0.15), link_inertias=(0.01, 0.004), stiffness=(9.0, 4.0),
                      motor_inertias=(0.002, 0.0008), gravity=0.0, friction=0.02)
    ref = ReferenceParams(terms=((SinusoidTerm(amplitude=0.5, frequency=math.pi),),) * 2)
    dist = DisturbanceParams(terms=((SinusoidTerm(amplitude=0.01, frequency=1.0),),
                                    (SinusoidTerm(amplitude=0.005, frequency=2.0, phase=math.pi / 2),)))
    sc = dataclasses.replace(ScenarioParams.section4(), name="light-arm", nominal=nom,
                             actual=nom.scaled(mass_factor=1.1, inertia_factor=1.1), reference=ref, disturbance=dist,
                             initial=InitialState(q=(0.01, 0.01), dq=(0.0, 0.0), qm=(0.01, 0.01), dqm=(0.0, 0.0)))
    path.write_text(scenario_text(sc))
    return path


@pytest.mark.slow
def test_only_conditions_gives_the_table_alone(tmp_path, capsys):
    out = tmp_path / "v"
    assert main(["verify", "--only", "conditions", "--out", str(out)]) == EXIT_OK
    console = capsys.readouterr().out
    data = json.loads((out / "report.json").read_text())
    assert data["stages"] == ["conditions"] and data["failure"] is None and data["identities"] == []
    assert len(next(iter(data["conditions"].values()))) == 17
    # each repeated condition says how it was shown the same: report.json, report.md, console
    how = {r["key"]: r["duplicate_how"] for r in next(iter(data["conditions"].values())) if r.get("duplicate_of")}
    assert set(how) == {"65.4", "82.1", "82.2"} and how["82.1"].startswith("equal exactly in rationals"), how
    assert f"82.1 = 28.1: {how['82.1']}" in (out / "report.md").read_text()
    assert f"the same inequality as 28.1 ({how['82.1']})" in console
    young = {r["name"]: r["passed"] for r in data["young"]}
    assert young["(70) -> (71) by Young's inequality"] and not young["condition 71.1: the coefficients are the ones the step produces"]
    md = (out / "report.md").read_text()
    assert "## 2. Gain conditions" in md and "## 1. Identities" not in md and "### Young's-inequality steps" in md
    assert main(["verify", "--only", "bogus", "--out", str(tmp_path / "w")]) == EXIT_BAD_INPUT
    assert "--only bogus: not a stage; allowed: identities, conditions, feasibility, analysis" in capsys.readouterr().err


@pytest.mark.slow
def test_a_failing_stage_keeps_the_stages_finished_before_it(tmp_path, cache_dir, capsys):
    """issue 22: verify on a plant the gains do not fit wrote nothing; now the report holds the
    finished stages, names the failed one, and the message says what to try."""
    scenario = _light_arm(tmp_path / "arm.toml")
    out = tmp_path / "v"
    rc = main(["verify", "--scenario", str(scenario), "--only", "conditions,analysis", "--out", str(out),
               "--cache", str(cache_dir), "--quiet"])
    assert rc == EXIT_RUN_FAILED
    data = json.loads((out / "report.json").read_text())
    assert data["stages"] == ["conditions"] and data["failure"]["stage"] == "analysis"
    assert data["failure"]["kind"] == "non-finite" and data["passed"] is False
    assert "**The analysis stage failed** (non-finite)" in (out / "report.md").read_text()
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the gains may not fit this plant" in err, err


def test_the_designs_tracking_runs_within_the_torque_limits(cache_dir):
    """issue 30 item 6: verify --design simulated its gains without the scenario's torque limits
    (Section 4's first torque is 9161 N m); the tracking now runs the controller every command
    builds, saturated at [actuators] torque_limit."""
    import dataclasses

    from fjrm_cg.studies.verify import _track
    from symbolic import ScenarioParams
    from symbolic.params import ActuatorParams
    limit = (3000.0, 2500.0)
    sc = dataclasses.replace(ScenarioParams.section4(T=0.2), actuators=ActuatorParams(torque_limit=limit))
    tracking = _track(sc, sc.gains, cache_dir)
    assert tracking.status == "ok" and all(t <= L for t, L in zip(tracking.max_abs_tau, limit)), tracking


def test_the_design_keeps_each_joints_gains_in_proportion():
    """issue 30 item 6: verify --design collapsed a per-joint K1 (a tuned one, scaled to each
    link's inertia) into one value for every joint; it now varies one factor per gain on the
    start's per-joint values, so the designed K1 keeps the start's joint ratios (and uniform
    gains stay uniform)."""
    import dataclasses

    import numpy as np

    from symbolic import ScenarioParams
    from verification.feasibility import design_gains, gains_from_solution
    sc = ScenarioParams.section4()
    g0 = dataclasses.replace(sc.gains, K1=(100.0, 400.0), K2=(50.0, 200.0))
    r = design_gains(sc.nominal, g0, drop=("71.1",))
    designed = gains_from_solution(g0, r.gains)
    assert designed.K1[1] / designed.K1[0] == pytest.approx(4.0, rel=1e-12)
    assert designed.K2[1] / designed.K2[0] == pytest.approx(4.0, rel=1e-12)
    assert np.sqrt(designed.K1[0] * designed.K1[1]) == pytest.approx(r.gains["K1"], rel=1e-12)
    assert len(set(gains_from_solution(sc.gains, r.gains).Lambda)) == 1      # the paper's uniform ones stay so
