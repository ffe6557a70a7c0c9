"""The interval evaluator (verification/interval.py), the certified lambda(M) bounds and margins
(verification/certify.py, ``verify --certify``)."""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

flint = pytest.importorskip("flint")     # the certify extra

from fjrm_cg.cli import EXIT_BAD_INPUT, main
from symbolic import ScenarioParams, build_plant
from verification.certify import (certify_conditions, certify_inertia, closed_form_mass_matrix, lower_float,
                                  lambda_min_search, perron_lambda_max, schur_floor, upper_float)
from verification.conditions import evaluate_conditions, inertia_extremes
from verification.interval import (IntervalError, centred_form, compile_sx, evaluate, evaluate_dual,
                                   interval_ball)

#: Random boxes for the containment tests (the issue asks 30) and points sampled in each.
BOXES, POINTS = 30, 40
#: Analytic lemmas checked at random states: rounding only (entries of order 10).
LEMMA_TOL = 1e-12
#: A sample is CasADi's double evaluation, which rounds (a few ulp over the graph): it is
#: "inside" a ball when within this relative distance of it.
FLOAT_TOL = 1e-13


def _test_function():
    """A function with most of the operations the evaluator knows (no branch)."""
    x = ca.SX.sym("x", 3)
    out = ca.vertcat(ca.sin(x[0]) * x[1] + ca.exp(x[2]) / 3, ca.cos(x[0] + x[1]) ** 2 - ca.sqrt(1 + x[2] ** 2),
                     ca.log(2 + x[0] * x[1]) * ca.tanh(x[2]), x[0] ** 3 - x[1] / (2 + x[2]), ca.atan(x[1] * x[2]))
    return ca.Function("f", [x], [out]), x, out


def _boxes(rng, dim, scale=1.0):
    for _ in range(BOXES):
        c = rng.uniform(-1, 1, dim)
        w = scale * rng.uniform(1e-3, 0.5, dim)
        yield c - w, c + w


def _inside(ball, value) -> bool:
    v = float(value)
    return bool(ball.overlaps(flint.arb(v, FLOAT_TOL * max(abs(v), 1e-300))))


def test_values_contain_samples_in_random_boxes():
    f, _, _ = _test_function()
    comp = compile_sx(f)
    rng = np.random.default_rng(25)
    for lo, hi in _boxes(rng, 3):
        balls = evaluate(comp, [[interval_ball(a, b) for a, b in zip(lo, hi)]])[0]
        for _ in range(POINTS):
            v = np.asarray(f(rng.uniform(lo, hi))).ravel()
            assert all(_inside(b, x) for b, x in zip(balls, v)), (lo, hi)


def test_toolkit_inertia_contains_samples_in_random_boxes():
    p = ScenarioParams.section4(links=3).actual
    M = build_plant(p).M
    rng = np.random.default_rng(26)
    for lo, hi in _boxes(rng, 3, scale=2.0):
        balls = evaluate(M, [[interval_ball(a, b) for a, b in zip(lo, hi)]])[0]
        for _ in range(10):
            v = np.asarray(M(rng.uniform(lo, hi))).ravel(order="F")
            assert all(_inside(b, x) for b, x in zip(balls, v))


def test_gradients_match_casadi_jacobian_and_contain_it_over_boxes():
    f, x, out = _test_function()
    J = ca.Function("J", [x], [ca.jacobian(out, x)])
    rng = np.random.default_rng(27)
    for lo, hi in _boxes(rng, 3):
        c = 0.5 * (lo + hi)
        _, g = evaluate_dual(f, [[flint.arb(float(v)) for v in c]], [(0, k) for k in range(3)])
        Jc = np.asarray(J(c))
        for i in range(5):
            for k in range(3):
                assert _inside(g[0][i][k], Jc[i, k]) and float(g[0][i][k].rad()) < 1e-12
        _, gb = evaluate_dual(f, [[interval_ball(a, b) for a, b in zip(lo, hi)]], [(0, k) for k in range(3)])
        for _ in range(10):
            Jp = np.asarray(J(rng.uniform(lo, hi)))
            assert all(_inside(gb[0][i][k], Jp[i, k]) for i in range(5) for k in range(3))


def test_unknown_operation_is_refused():
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    with pytest.raises(IntervalError, match="OP_FMOD"):        # fmod: no rule (floor and ceil have one)
        compile_sx(ca.Function("g", [x, y], [ca.fmod(x, y) + x]))
    with pytest.raises(IntervalError, match="SX Functions only"):
        compile_sx(ca.Function("m", [ca.MX.sym("y")], [ca.MX.sym("y") * 0 + 1]))


def test_a_branch_that_may_switch_poisons_the_derivative():
    x = ca.SX.sym("x")
    f = ca.Function("b", [x], [ca.vertcat(ca.if_else(x > 0, x ** 2, -x), ca.fabs(x), x * 3)])
    vals, g = evaluate_dual(f, [[interval_ball(-0.1, 0.2)]], [(0, 0)])
    assert g[0][0][0].is_nan() and g[0][1][0].is_nan() and not g[0][2][0].is_nan()
    assert vals[0][0].contains(flint.arb(0.1)) and vals[0][0].contains(flint.arb(0.04))
    _, g = evaluate_dual(f, [[interval_ball(0.1, 0.2)]], [(0, 0)])    # decided: a derivative
    assert g[0][0][0].contains(flint.arb(0.3)) and not g[0][1][0].is_nan()


def test_a_dropped_remainder_is_caught_by_the_containment_test():
    """The mean-value form with the gradient over the box encloses; with the gradient at the
    centre (the Taylor remainder dropped) a sample falls outside in some box."""
    f, _, _ = _test_function()
    rng = np.random.default_rng(28)
    escaped = 0
    for lo, hi in _boxes(rng, 3):
        good = centred_form(f, lo, hi)
        bad = centred_form(f, lo, hi, point_gradient=True)
        for _ in range(POINTS):
            v = np.asarray(f(rng.uniform(lo, hi))).ravel()
            assert all(_inside(b, x) for b, x in zip(good, v))
            escaped += not all(_inside(b, x) for b, x in zip(bad, v))
    assert escaped > 0


def test_float_ends_bound_the_ball():
    b = flint.arb(1) / 3
    lo, hi = lower_float(b), upper_float(b)
    assert flint.arb(lo) <= b <= flint.arb(hi) and hi - lo < 1e-15


@pytest.mark.parametrize("n", [2, 3, 4])
def test_closed_form_is_the_toolkit_mass_matrix_and_depends_on_relative_angles(n):
    """The hand lemmas' premises: the closed form equals the toolkit's M, M does not depend on
    q1 and is even in the relative angles, and its entries are nonnegative at q = 0 and bound
    |M(q)| there (Perron)."""
    p = ScenarioParams.section4(links=n).actual if n <= 3 else ScenarioParams.section4(links=2).actual
    if n == 4:
        from symbolic import PlantParams
        p = PlantParams(lengths=(1.0, 0.8, 0.6, 0.5), masses=(0.6, 1.8, 1.2, 0.96), link_inertias=(6.0,) * 4,
                        stiffness=(400.0,) * 4, motor_inertias=(1.0,) * 4)
    M = build_plant(p).M
    cf = closed_form_mass_matrix(n)
    args = (list(p.lengths), list(p.masses), list(p.link_inertias))
    rng = np.random.default_rng(29)
    M0 = np.asarray(cf(np.zeros(n - 1), *args))
    assert np.all(M0 >= 0)
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, n)
        Mq = np.asarray(M(q))
        np.testing.assert_allclose(Mq, np.asarray(cf(q[1:], *args)), atol=LEMMA_TOL * np.abs(M0).max())
        np.testing.assert_allclose(Mq, np.asarray(M(np.concatenate([[0.0], q[1:]]))), atol=LEMMA_TOL * M0.max())
        np.testing.assert_allclose(Mq, np.asarray(M(np.concatenate([[q[0]], -q[1:]]))), atol=LEMMA_TOL * M0.max())
        assert np.all(np.abs(Mq) <= M0 + LEMMA_TOL * M0.max())
        assert np.linalg.eigvalsh(Mq)[0] >= schur_floor(p) - LEMMA_TOL * M0.max() if _ < 3 else True


@pytest.mark.parametrize("n", [2, 3])
def test_certified_intervals_contain_the_search_and_are_narrow(n):
    p = ScenarioParams.section4(links=n).actual
    ci = certify_inertia(p, time_cap=60.0)
    ext = inertia_extremes(p)
    assert ci.lambda_min.lo <= ext.lambda_min <= ci.lambda_min.hi
    assert ci.lambda_max.lo <= ext.lambda_max <= ci.lambda_max.hi
    assert ci.lambda_min.rel_width <= 1e-3 and ci.lambda_max.rel_width <= 1e-12
    assert not ci.lambda_min.capped
    # no sampled q goes below the certified floor or above the certified ceiling
    M = build_plant(p).M
    rng = np.random.default_rng(30)
    for _ in range(200):
        w = np.linalg.eigvalsh(np.asarray(M(rng.uniform(-np.pi, np.pi, n))))
        assert w[0] >= ci.lambda_min.lo and w[-1] <= ci.lambda_max.hi
    assert perron_lambda_max(p).lo <= ext.lambda_max


def test_certified_margins_agree_with_the_float_verdicts(section4):
    ci = certify_inertia(section4.actual)
    rows = {r.key: r for r in evaluate_conditions(section4.gains, section4.actual, "s4")}
    for m in certify_conditions(section4.gains, section4.actual, "s4", ci):
        r = rows[m.key]
        if r.passed is None:
            assert m.verdict == "not evaluable"
            continue
        assert m.verdict == ("proven holds" if r.passed else "proven violated"), m
        assert m.lo <= r.margin <= m.hi or np.isclose(r.margin, m.lo, rtol=1e-9)


def test_certify_needs_flint_in_one_line(monkeypatch, tmp_path, capsys):
    import builtins
    real = builtins.__import__

    def no_flint(name, *a, **k):
        if name == "flint" or name.startswith("flint."):
            raise ImportError("no flint")
        return real(name, *a, **k)
    monkeypatch.setattr(builtins, "__import__", no_flint)
    assert main(["verify", "--certify", "--only", "conditions", "--out", str(tmp_path / "v")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "python-flint" in err[0]


def test_certify_time_must_be_positive(tmp_path, capsys):
    assert main(["verify", "--certify", "--certify-time", "0", "--only", "conditions",
                 "--out", str(tmp_path / "v")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--certify-time" in err[0] and "> 0" in err[0]


# ---- robust certify (issue 33) -----------------------------------------------------------------

@pytest.mark.parametrize("ball, lo, hi", [
    (("1e400", 0), sys.float_info.max, math.inf),          # wholly above the doubles
    (("-1e400", 0), -math.inf, -sys.float_info.max),       # wholly below
    (("0", "1e400"), -math.inf, math.inf),                 # across the whole range
    (("1.5", 0), 1.5, 1.5),
])
def test_float_ends_of_a_ball_beyond_the_double_range_return_at_once(ball, lo, hi):
    """No loop without a bound: at most LOWER_FLOAT_STEPS steps (not a timed test: the old
    loop on such a ball never returned)."""
    x = flint.arb(*ball) if ball[1] != 0 else flint.arb(ball[0])
    assert (lower_float(x), upper_float(x)) == (lo, hi)


@pytest.mark.parametrize("zeta1", [1e-110, 1e-160, 1e-300])
def test_certify_conditions_with_extreme_gains_returns(zeta1):
    """The hang of issue 33 (certify.lower_float looped on a ball beyond the double range):
    a record, and a note where the ball leaves the doubles."""
    sc = ScenarioParams.section4()
    ci = certify_inertia(sc.actual)
    rows = {m.key: m for m in certify_conditions(dataclasses.replace(sc.gains, zeta1=zeta1), sc.actual, "x", ci)}
    m = rows["65.3"]                     # its margin falls as -1/zeta1^2
    assert m.verdict == "proven violated"
    assert bool(m.note) is (zeta1 < 1e-155), m     # beyond the doubles: said so


def test_gains_that_overflow_a_condition_are_refused(tmp_path, capsys):
    src = (Path(__file__).resolve().parents[2] / "examples" / "section4.toml").read_text()
    bad = tmp_path / "s.toml"
    bad.write_text("\n".join("zeta1 = 1e-160" if line.startswith("zeta1 ") else line for line in src.splitlines()))
    assert main(["verify", "--only", "conditions", "--scenario", str(bad), "--out", str(tmp_path / "v")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "zeta1 = 1e-160" in err[0] and "finite double" in err[0], err


@pytest.fixture(scope="module")
def panda_M():
    from fjrm_cg.io.scenario_file import read_scenario
    p = read_scenario(Path(__file__).resolve().parents[2] / "examples" / "panda.toml").actual
    q = ca.SX.sym("q", p.n)
    return p, ca.Function("fjrm_arm_M", [q], [build_plant(p).M(q)])


def test_the_arm_search_is_deterministic_and_never_splits_a_joint_m_ignores(panda_M):
    p, M = panda_M
    from verification.certify import _arm_box, box_lower_bound
    lo, hi = _arm_box(p)
    runs = [lambda_min_search(M, [], lo, hi, max_boxes=150) for _ in range(2)]
    assert (runs[0].lo, runs[0].hi, runs[0].boxes) == (runs[1].lo, runs[1].hi, runs[1].boxes)
    assert runs[0].capped and "budget of 150 boxes" in runs[0].method
    _, _, score = box_lower_bound(compile_sx(M), [], lo, hi, lambda x: M(x), 1.0)
    assert score[0] == 0.0 and min(score[1:]) > 0      # M does not depend on q1: never split there


def test_the_arm_search_finds_lambda_max_first(panda_M):
    p, _ = panda_M
    order = []
    ci = certify_inertia(p, max_boxes=20, on_extreme=lambda which, c: order.append(which))
    assert order == ["lmax", "lmin"]
    assert ci.lambda_min.lo <= ci.lambda_min.hi and ci.lambda_max.lo <= ci.lambda_max.hi
