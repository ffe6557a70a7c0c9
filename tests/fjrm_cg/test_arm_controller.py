"""A 7-joint URDF arm through the controller, its C module and verify (issue 21): the Franka
Panda of the example-robot-data wheel, with the gains of examples/panda.toml built in Python."""

from __future__ import annotations

import dataclasses
import importlib.metadata
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from fjrm_cg.io.urdf import read_urdf
from fjrm_cg.studies.sweep import MASS_SPREAD, sample_scenarios
from symbolic import ArmParams, DisturbanceParams, DnismcoGains, InitialState, ReferenceParams, ScenarioParams, build_plant
from symbolic.params import SinusoidTerm
from verification.conditions import inertia_extremes

ERD = Path(importlib.metadata.distribution("example-robot-data").locate_file(
    "cmeel.prefix/share/example-robot-data/robots"))
JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
#: A home pose inside the Panda's joint limits (joint 4 must stay below -0.07 rad).
HOME = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
K = (10000.0, 10000.0, 10000.0, 10000.0, 3000.0, 3000.0, 2000.0)
JM = (0.5, 0.5, 0.5, 0.5, 0.1, 0.1, 0.05)


def _panda(T: float) -> ScenarioParams:
    arm = ArmParams(tree=read_urdf(ERD / "panda_description/urdf/panda.urdf", JOINTS), joints=JOINTS,
                    urdf="package://example-robot-data/panda_description/urdf/panda.urdf", stiffness=K,
                    motor_inertias=JM)
    d = np.diag(np.asarray(build_plant(arm).M(ca.DM(HOME))))
    # the gains scaled to the arm (docs/robot.md "Gains for your arm"): K1 with M at home, K2 with Jm
    gains = dataclasses.replace(DnismcoGains.section4(7), K1=tuple(float(40 * v) for v in d),
                                K2=tuple(500.0 * j for j in JM), gamma_C=0.1, gamma_G=0.1, Ko=(50.0,) * 7,
                                zeta1=2e-3, zeta2=2e-3)
    return ScenarioParams(name="panda-test", nominal=arm, actual=arm.scaled(mass_factor=1.1, inertia_factor=1.1),
                          reference=ReferenceParams(terms=((SinusoidTerm(amplitude=0.2, frequency=1.0),),) * 7,
                                                    offsets=HOME),
                          disturbance=DisturbanceParams(terms=((SinusoidTerm(amplitude=0.5, frequency=1.0),),) * 7),
                          initial=InitialState(q=tuple(h + 0.01 for h in HOME), dq=(0.0,) * 7,
                                               qm=tuple(h + 0.01 for h in HOME), dqm=(0.0,) * 7),
                          gains=gains, T=T)


@pytest.fixture(scope="module")
def panda():
    return _panda(0.2)


def test_lambda_of_m_is_searched_within_the_joint_limit_box(panda):
    ie = inertia_extremes(panda.actual)
    lo = np.array(panda.actual.links().limits.lower)
    hi = np.array(panda.actual.links().limits.upper)
    for q in (ie.q_at_min, ie.q_at_max):
        assert len(q) == 7 and np.all(np.array(q) >= lo) and np.all(np.array(q) <= hi)
    M = build_plant(panda.actual).M
    assert np.isclose(np.linalg.eigvalsh(np.asarray(M(ie.q_at_min)))[0], ie.lambda_min, rtol=1e-9)
    assert 0 < ie.lambda_min < ie.lambda_max
    assert "searched over the URDF's joint-limit box" in ie.method and "not a proof" in ie.method


def test_the_sweep_draws_per_link_mass_and_inertia_factors(panda):
    samples = sample_scenarios(3, 5, base=panda)
    for sc in samples:
        for name in ("mass_factors", "inertia_factors"):
            f = np.array(getattr(sc.actual, name))
            assert f.shape == (7,) and np.all(np.abs(f - 1) <= MASS_SPREAD)
        assert sc.actual.tree is panda.nominal.tree
    assert len({sc.actual.mass_factors for sc in samples}) == 3


@pytest.mark.slow
def test_lyapunov_identities_hold_on_a_7_joint_arm(panda, monkeypatch):
    """Skew symmetry, the chain's eight and its nine steps as printed (issue 33: every n), and
    the wrong law the steps catch (one law here: the command runs all 15, 3 minutes)."""
    from types import MappingProxyType
    from fjrm_cg.studies import verify as study
    law = "C_NN transposed in (49) and the DO (45)"
    monkeypatch.setattr(study, "MUTATIONS", MappingProxyType({law: study.MUTATIONS[law]}))
    report = study.run_verify({"panda": panda.gains}, scenario=panda, only=("identities",))
    assert report.failure is None and len(report.identities) == 18
    assert all(r.passed for r in report.identities), [(r.name, r.residual) for r in report.identities if not r.passed]
    assert report.uncaught_mutations == () and "exact identities (python-flint)" in report.not_checked


@pytest.mark.slow
def test_the_7_joint_c_module_equals_casadi_bit_for_bit(panda, tmp_path, cache_dir):
    from fjrm_cg import build_controller
    from fjrm_cg.studies.crosscheck import run_crosscheck
    records = run_crosscheck(build_controller("dnismco", panda), panda, work=tmp_path, count=200,
                             cache_dir=cache_dir, full_horizon=0.2)
    exact = [r for r in records if not r.name.startswith("sampled")]
    assert exact and all(r.passed and r.max_ulp == 0 for r in exact), [(r.name, r.max_ulp) for r in exact]


@pytest.mark.slow
def test_the_panda_tracks_with_the_output_constraint_held(cache_dir):
    from fjrm_cg import Simulator, build_controller
    sc = _panda(3.0)
    m = Simulator(sc, build_controller("dnismco", sc), cache_dir=cache_dir).run().metrics
    assert m.constraint_held
    assert max(m.tail_max_abs_e) < 1e-4, m.tail_max_abs_e


@pytest.mark.slow      # the conditions stage runs the Young's steps on the 7-joint arm too (issue 33): 45 s
def test_verify_of_an_arm_scenario_says_its_lambda_of_m_was_searched(tmp_path, capsys):
    from fjrm_cg.cli import EXIT_OK, main
    out = tmp_path / "v"
    assert main(["verify", "--scenario", str(Path(__file__).resolve().parents[2] / "examples" / "panda.toml"),
                 "--only", "conditions", "--out", str(out), "--quiet"]) == EXIT_OK
    printed = capsys.readouterr().out
    assert "lambda(M) over the joint-limit box (searched; proven only by --certify), actual plant" in printed
    assert "over all q" not in printed
    md = (out / "report.md").read_text()
    assert "(at q1 = " in md and "over the joint-limit box (searched; proven only by --certify)" in md
    assert (out / "inertia_eigenvalues.png").stat().st_size > 1000
