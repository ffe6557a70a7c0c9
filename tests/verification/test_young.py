"""The Young's-inequality steps (28), (65), (71), (79) and the conditions' coefficients
(verification/young.py): each holds where the paper's algebra holds, and fails on a halved
remainder, a wrong sign or a wrong coefficient."""

from __future__ import annotations

import dataclasses
from fractions import Fraction

import casadi as ca
import pytest

from symbolic import ScenarioParams
from verification.conditions import CONDITIONS, Condition
from verification.exact import rational_eval
from verification.interval import FlintMissing
from verification.young import _psd_exact, check_step, coefficient_checks, step_28, step_65, step_71, step_79

STEPS = {"28": step_28, "65": step_65, "71": step_71, "79": step_79}
#: The conditions whose coefficients are the ones the steps produce (Section 4, issue 25), and those
#: that are not: 65.5 has 1/(2 zeta1) where the step gives 1/(2 zeta2); 71.1-71.3 ask twice what
#: (72)'s rate 1 needs (lambda_max(M) for lambda_max(M)/2, 1/Gamma for 1/(2 Gamma)).
MATCH = {"28.2", "28.3", "65.1", "65.2", "65.3", "65.6", "80"}
MISMATCH = {"65.5", "71.1", "71.2", "71.3"}


@pytest.mark.parametrize("key", sorted(STEPS))
def test_each_printed_bound_follows_from_its_left_side(section4, key):
    r = check_step(STEPS[key](section4.gains, section4.actual))
    assert r.passed and r.residual >= 0.0, r


@pytest.mark.parametrize("key, piece, factor, change", [
    ("28", "Q: e_m integral", 0.5, {}), ("28", "Q: BLF integral", 0.5, {}),
    ("65", "B2: s remainders", 0.5, {}), ("65", "B2: filter drives", 0.5, {}),
    # (71)'s r coefficient has room (the M-weighted steps leave 4 ab/(a + b) M on r): its
    # remainders can shrink, the sigma-modification weight and the r coefficient cannot go
    ("71", "W~ (sigma-modification, corrected)", 0.5, {}), ("71", "r", 0.0, {}),
    # (79) keeps only half of Ko: tight at Ko = 2, where a halved remainder fails
    ("79", "B_D", 0.5, {"Ko": (2.0, 2.0)})])
def test_a_halved_young_remainder_no_longer_covers(section4, key, piece, factor, change):
    g = dataclasses.replace(section4.gains, **change)
    step = STEPS[key](g, section4.actual)
    assert check_step(step).passed
    r = check_step(step.with_piece_scaled(piece, factor))
    assert not r.passed and r.residual < 0.0


def test_79_fails_from_78_with_its_printed_sign(section4):
    r = check_step(step_79(section4.gains, section4.actual, printed_sign=True))
    assert not r.passed and r.residual < 0.0


def test_79_needs_Ko_at_least_2(section4):
    g = dataclasses.replace(section4.gains, Ko=(1.5, 1.5))
    assert not check_step(step_79(g, section4.actual)).passed


def test_65_with_condition_65_5s_coefficient_fails_when_zeta1_is_below_zeta2(section4):
    g = dataclasses.replace(section4.gains, zeta2=2 * section4.gains.zeta1)
    assert check_step(step_65(g, section4.actual)).passed                 # the display's 1/(2 zeta2)
    assert not check_step(step_65(g, section4.actual, ddq_reading="condition")).passed


def test_the_coefficients_the_conditions_use(section4):
    rows = {r.name.split(":")[0]: r for r in coefficient_checks(section4, points=4)}
    assert {k.removeprefix("condition ") for k, r in rows.items() if r.passed} == MATCH | {"65.5, the display's reading"}
    assert {k.removeprefix("condition ") for k, r in rows.items() if not r.passed} == MISMATCH


@pytest.mark.parametrize("key, scale", [("65.2", 0.8), ("28.2", 1.01)])
def test_a_perturbed_condition_coefficient_is_a_mismatch(section4, key, scale):
    def wrong(c: Condition) -> Condition:
        if c.key != key:
            return c
        return dataclasses.replace(c, build=lambda g, pl, b=c.build: (b(g, pl)[0] * scale, b(g, pl)[1]))
    rows = {r.name.split(":")[0]: r for r in coefficient_checks(section4, conditions=tuple(map(wrong, CONDITIONS)),
                                                                 points=2)}
    assert not rows[f"condition {key}"].passed and rows[f"condition {key}"].residual > 1e-3


def test_exact_psd_and_replay(monkeypatch):
    def missing():
        raise FlintMissing("python-flint not installed (test)")
    monkeypatch.setattr("verification.exact.require_flint", missing)     # the Fraction replay needs none
    F = Fraction
    assert _psd_exact([[F(1), F(1)], [F(1), F(1)]])                # singular: Young's inequality is tight
    assert not _psd_exact([[F(1), F(2)], [F(2), F(1)]])
    assert not _psd_exact([[F(0), F(1)], [F(1), F(0)]])
    x = ca.SX.sym("x")
    assert rational_eval(ca.Function("f", [x], [x / 3 + 0.1]), [[F(1)]])[0][0] == F(1, 3) + F(0.1)
    with pytest.raises(ValueError, match="OP_SIN"):
        rational_eval(ca.Function("g", [x], [ca.sin(x)]), [[F(1)]])


def test_a_gap_that_is_not_quadratic_is_refused(section4):
    step = step_79(section4.gains, section4.actual)
    with pytest.raises(ValueError, match="not quadratic"):
        check_step(dataclasses.replace(step, exact=step.exact + step.z[0] ** 4))


def _scenario(name: str) -> ScenarioParams:
    from pathlib import Path
    from fjrm_cg.io.scenario_file import read_scenario
    if name.startswith("section4"):
        return ScenarioParams.section4(links=int(name[-1]))
    return read_scenario(Path(__file__).resolve().parents[2] / "examples" / f"{name}.toml")


@pytest.mark.parametrize("name", ["section4-2", pytest.param("section4-3", marks=pytest.mark.slow),
                                  pytest.param("four_link", marks=pytest.mark.slow), pytest.param("panda", marks=pytest.mark.slow)])
def test_71_is_proven_for_every_psd_m(name):
    """(70) -> (71) for every positive semidefinite M (issue 33): no search over q, so for every
    q of a planar chain or a URDF arm."""
    sc = _scenario(name)
    r = check_step(step_71(sc.gains, sc.actual))
    assert r.passed and "for every positive semidefinite M" in r.method and "both positive semidefinite" in r.method, r


def test_a_dropped_m_weighted_remainder_fails_the_proof_and_the_step(section4):
    """Without the e^T M e remainder the M-weighted Young's steps are uncovered (halving it is
    not enough: the r^T M r coefficient has room, so a weighted Young's step still covers)."""
    from verification.young import _for_every_psd_matrix
    step = step_71(section4.gains, section4.actual).with_piece_scaled("B_N: e^T M (Lambda^2 + k1 Lambda + k2)/2 e", 0.0)
    ok, why = _for_every_psd_matrix(step, 2)
    assert not ok and "not both PSD" in why
    r = check_step(step)
    assert not r.passed and r.residual < 0.0, r
