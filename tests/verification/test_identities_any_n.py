"""The identities at any number of joints (issue 33): the chain's steps as printed
(verification/lyapunov_steps.py) on planar chains and URDF arms, the points next to the
barrier, the wrong laws each must catch, and the "not checked" record of a step that cannot run."""

from __future__ import annotations

import json
from pathlib import Path
from types import MappingProxyType

import pytest

from fjrm_cg.cli import EXIT_FAILED, EXIT_OK, main
from fjrm_cg.io.scenario_file import read_scenario
from fjrm_cg.studies import verify as verify_study
from fjrm_cg.studies.verify import MUTATIONS
from symbolic import LawMutation, ScenarioParams, build_dnismco
from verification import lyapunov
from verification.checks import is_not_checked
from verification.lyapunov import check_dV1
from verification.lyapunov_steps import CHAIN_STEPS, chain_step_checks, guarded

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
#: Points per identity here (the command uses lyapunov.SAMPLES = 200): at 1/4 near the barrier,
#: 40 points put about 10 there.
SAMPLES = 40
#: The barrier mutations; each changes Psi only above 0.95 ka (guard, clip) or in a band.
BARRIER_LAWS = ("Psi (21) guarded above 0.95 ka", "Psi (21) clipped at its 0.95 ka value",
                "Psi (21) with a deadband of 0.01 ka")
#: The chain steps C_NN transposed in (49) and the DO must fail: (68) and the filter steps hold
#: for any C_NN.
TRANSPOSED_FAILS = ("M dr/dt + C r", "dV_NN/dt", "dV2/dt", "d tau^_D/dt", "dV_D/dt")


def _scenario(name: str) -> ScenarioParams:
    return ScenarioParams.section4() if name == "section4" else read_scenario(EXAMPLES / f"{name}.toml")


def _steps(sc: ScenarioParams, mutation: LawMutation | None = None):
    return chain_step_checks(sc, build_dnismco(sc.nominal, sc.gains, sc.reference, mutation=mutation), samples=SAMPLES)


@pytest.fixture(scope="module", params=["section4", "four_link", pytest.param("panda", marks=pytest.mark.slow)])
def chain(request):
    """The chain's steps on DNISMCO and on C_NN transposed, for a planar n = 2, n = 4 and the
    7-joint URDF Panda."""
    sc = _scenario(request.param)
    return sc, _steps(sc), _steps(sc, MUTATIONS["C_NN transposed in (49) and the DO (45)"])


def test_chain_steps_run_and_hold_at_any_n(chain):
    sc, steps, _ = chain
    assert len(steps) == 9 and not any(is_not_checked(r) for r in steps)
    for r in steps:
        # rounding only; the near-barrier points amplify it by up to 1/(1 - |e|/ka) = 1e6 in the
        # terms' conditioning, still four orders under lyapunov.IDENTITY_TOL
        assert r.passed and r.residual < 1e-12 * max(1, sc.n) ** 2, r


def test_c_nn_transposed_fails_the_chain_steps_at_any_n(chain):
    """C_NN transposed passes every identity of verification/lyapunov*.py (the r-part of
    dV_NN/dt is the skew-symmetry identity again) but fails (69), (70), (64), (77), (78)."""
    _, _, steps = chain
    failed = {r.name.split(" as printed")[0].split(" of (78)")[0]: r for r in steps if not r.passed}
    assert set(TRANSPOSED_FAILS) <= set(failed), list(failed)
    assert all(r.residual > 100 * r.tolerance for r in failed.values())


@pytest.mark.parametrize("example", sorted(p.stem for p in EXAMPLES.glob("*.toml")))
def test_a_psi_guard_above_0_95_ka_fails_in_every_scenario(example):
    sc = _scenario(example)
    law = MUTATIONS["Psi (21) guarded above 0.95 ka"]
    r = check_dV1(sc, build_dnismco(sc.nominal, sc.gains, sc.reference, mutation=law), samples=SAMPLES)
    assert not r.passed and r.residual > 1e-3, r


@pytest.mark.parametrize("name", ["section4", "four_link"])
@pytest.mark.parametrize("law", BARRIER_LAWS)
def test_barrier_laws_fail_and_only_because_of_the_near_barrier_points(name, law, monkeypatch):
    """Every barrier mutation fails (17), (21); the guard and the clip pass it when no point
    lies above 0.9 ka (the blind spot the near-barrier share removes); the deadband fails anyway."""
    sc = _scenario(name)
    c = build_dnismco(sc.nominal, sc.gains, sc.reference, mutation=MUTATIONS[law])
    assert not check_dV1(sc, c, samples=SAMPLES).passed
    monkeypatch.setattr(lyapunov, "NEAR_BARRIER_SHARE", 0.0)
    interior = check_dV1(sc, c, samples=SAMPLES)
    assert interior.passed is ("deadband" not in law), interior


def test_near_barrier_points_reach_the_stated_band(section4):
    """A quarter of the points, every joint at |e|/ka in (0.9, 1 - 1e-6)."""
    import numpy as np
    ka = np.array(section4.gains.ka)
    rng = np.random.default_rng(3)
    rel = np.array([np.abs(lyapunov._tracking_error(rng, ka)) / ka for _ in range(4000)])
    near = np.all(rel > 0.9, axis=1)
    assert abs(near.mean() - lyapunov.NEAR_BARRIER_SHARE) < 0.03
    assert rel[near].max() < 1 - 1e-6 + 1e-12 and rel[near].min() > 0.9
    assert (1 - rel[near]).min() < 1e-5          # log-uniform: the last decade is reached
    assert rel[~near].max() <= 0.9


def test_a_step_that_cannot_run_is_not_checked():
    def broken(*args, **kwargs):
        raise RuntimeError("no derivative for this op\nmore")
    r, = guarded(broken, "the chain step (70)", "(70)")
    assert is_not_checked(r) and r.passed and "RuntimeError: no derivative for this op" in r.method
    assert len(CHAIN_STEPS) == 6


@pytest.mark.slow
def test_verify_exits_1_when_a_wrong_law_passes_every_check(tmp_path, monkeypatch, capsys):
    """A "wrong law" that is the paper's law passes everything: the table says so and verify
    exits 1; a step that cannot run on one law is "not checked" in its cell, not a pass."""
    laws = MappingProxyType({"the paper's law itself": LawMutation(),
                             "Psi dropped from (49)": MUTATIONS["Psi dropped from (49)"]})
    monkeypatch.setattr(verify_study, "MUTATIONS", laws)
    monkeypatch.setattr(verify_study, "EXACT_MAX_LINKS", 0)     # the exact records: test_exact.py's
    out = tmp_path / "v"
    assert main(["verify", "--only", "identities", "--out", str(out)]) == EXIT_FAILED
    printed = capsys.readouterr().out
    assert 'MISSED  wrong law "the paper\'s law itself"' in printed
    assert 'caught  wrong law "Psi dropped from (49)"' in printed
    data = json.loads((out / "report.json").read_text())
    assert data["uncaught_mutations"] == ["the paper's law itself"] and data["passed"] is False
    text = (out / "report.md").read_text()
    assert "1 of 2 wrong laws pass every check that ran" in text and "NO: passes every check that ran" in text

    monkeypatch.setattr(verify_study, "MUTATIONS", MappingProxyType({"Psi dropped from (49)": laws["Psi dropped from (49)"]}))
    assert main(["verify", "--only", "identities", "--out", str(tmp_path / "w")]) == EXIT_OK
