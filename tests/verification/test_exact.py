"""The exact evaluator (verification/exact.py): agreement with CasADi's doubles, the circle and
angle rules, refusals, a wrong identity caught, and the exact identity records."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

flint = pytest.importorskip("flint")     # the certify extra

from symbolic import LawMutation, ScenarioParams, build_dnismco, build_plant
from verification.exact import EXACT_POINTS, SAMPLE_BITS, NotAlgebraic, exact_residual, is_refused
from verification.exact_record import exact_check
from verification.identities import skew_symmetry_check
from verification.interval import compile_sx, replay
from verification.lyapunov import check_dV1, check_ideal_law
from verification.lyapunov_chain import check_nn_update

#: The exact replay and CasADi's double evaluation differ by CasADi's rounding only: a few ulp
#: over a graph of a few dozen operations on values of order one.
DOUBLE_TOL = 1e-14


def _exact_values(f: ca.Function, xs):
    """Outputs of ``f`` replayed in fmpq at the rational input ``xs`` (no angles), via the walker."""
    fq = flint.fmpq
    c = compile_sx(f)

    def unary(name, a):
        return {"NEG": lambda: -a, "SQ": lambda: a * a, "TWICE": lambda: 2 * a, "INV": lambda: 1 / a,
                "ASSIGN": lambda: a}[name]()

    def binary(name, a, b):
        ops = {"ADD": lambda: a + b, "SUB": lambda: a - b, "MUL": lambda: a * b, "DIV": lambda: a / b,
               "CONSTPOW": lambda: a ** int(b), "POW": lambda: a ** int(b)}
        return ops[name]()

    outs = replay(c, [[fq(*float(x).as_integer_ratio()) for x in xs]], unary, binary,
                  lambda k: fq(*float(k).as_integer_ratio()))
    return [v for row in outs for v in row]


def test_replay_agrees_with_casadi_doubles_at_a_rational_point():
    x = ca.SX.sym("x", 3)
    out = ca.vertcat(x[0] * x[1] / (3 + x[2] ** 2) - 0.1 * x[0], (x[0] - x[1]) ** 2 / 7, 1 / (2 + x[0] * x[2]))
    f = ca.Function("f", [x], [out])
    xs = [0.375, -1.25, 0.8125]                  # dyadic: exact in doubles and in fmpq
    exact = _exact_values(f, xs)
    dbl = np.asarray(f(xs)).ravel()
    for e, d in zip(exact, dbl):
        assert abs(float(e) - d) <= DOUBLE_TOL * max(1.0, abs(d))


@pytest.mark.parametrize("k1,k2", [(1, 0), (2, 0), (1, 1), (3, -2), (200, 0)])
def test_angle_addition_identities_are_exactly_zero(k1, k2):
    q = ca.SX.sym("q", 2)
    th = k1 * q[0] + k2 * q[1]
    lhs = ca.cos(th) ** 2 + ca.sin(th) ** 2 - 1
    add = ca.cos(q[0] + q[1]) - (ca.cos(q[0]) * ca.cos(q[1]) - ca.sin(q[0]) * ca.sin(q[1]))
    o = exact_residual(ca.Function("f", [q], [ca.vertcat(lhs, add)]))
    # Schwartz-Zippel: every draw from S = {m / 2^B : |m| <= 2^B}, 2^(B+1) + 1 values
    assert o.zero and o.per_point == o.degree / (2 ** (SAMPLE_BITS + 1) + 1) and o.degree >= 1
    assert o.bound == o.per_point ** EXACT_POINTS < 1e-15


def test_a_wrong_trig_identity_is_nonzero():
    q = ca.SX.sym("q")
    o = exact_residual(ca.Function("f", [q], [ca.sin(2 * q) - 2 * ca.sin(q)]))
    assert not o.zero


@pytest.mark.parametrize("op", [ca.exp, ca.log, ca.sqrt, ca.tanh])
def test_transcendental_operations_are_refused_by_name(op):
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [op(x[0] ** 2 + 2) * x[1]])
    with pytest.raises(NotAlgebraic, match="not algebraic: OP_"):
        exact_residual(f)
    r = exact_check("t", "(0)", f)
    assert is_refused(r) and math.isnan(r.residual)


@pytest.mark.parametrize("expr", [lambda x: ca.sin(x[0] * x[1]), lambda x: ca.sin(0.5 * x[0]),
                                  lambda x: ca.fmax(x[0], x[1]), lambda x: ca.sign(x[0] + x[1]),
                                  lambda x: x[0] ** 0.5])
def test_non_algebraic_forms_are_refused(expr):
    x = ca.SX.sym("x", 2)
    with pytest.raises(NotAlgebraic):
        exact_residual(ca.Function("f", [x], [expr(x)]))


def test_free_mode_draws_transcendental_nodes_as_symbols():
    x = ca.SX.sym("x")
    e = ca.exp(x ** 2)
    d = ca.jacobian(e, x)                        # 2 x exp(x^2): the same exp node
    assert exact_residual(ca.Function("f", [x], [d - 2 * x * e]), transcendental="free").zero
    assert not exact_residual(ca.Function("f", [x], [d - 3 * x * e]), transcendental="free").zero


def test_sign_of_an_input_is_covered_orthant_by_orthant():
    x = ca.SX.sym("x", 2)
    o = exact_residual(ca.Function("f", [x], [ca.sign(x[0]) * x[0] - ca.fabs(x[0])]))
    assert o.zero and o.patterns == 2
    # a signed input's magnitude takes one of 2^(B+1) values on its orthant: the smaller set counts
    assert o.per_point == o.degree / 2 ** (SAMPLE_BITS + 1) and o.bound == o.per_point ** EXACT_POINTS


def test_differently_rounded_constants_are_told_apart():
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [x * 0.1 ** 2 - x / 100, x])     # 0.010000000000000002 against 1/100
    r = exact_check("rounding", "(0)", f, scale_outputs=(1,))
    assert r.passed and r.residual > 0 and "differently rounded" in r.method


@pytest.mark.parametrize("n", [2, 3])
def test_skew_symmetry_is_exact_and_a_wrong_C_is_not(n):
    plant = build_plant(ScenarioParams.section4(links=n).actual)
    r = skew_symmetry_check(plant, exact=True)
    assert r.passed and r.residual == 0.0 and "Schwartz-Zippel" in r.method
    q, dq = ca.SX.sym("q", n), ca.SX.sym("dq", n)
    M = plant.M(q)
    dMdt = ca.reshape(ca.mtimes(ca.jacobian(ca.vec(M), q), dq), n, n)
    N = dMdt - 2 * 0.9 * plant.C(q, dq)
    assert not exact_check("wrong C", "(19)", ca.Function("f", [q, dq], [N + N.T, dMdt])).passed


def test_dV1_is_exact_and_the_rbf_identities_are_refused():
    sc = ScenarioParams.section4()
    c = build_dnismco(sc.nominal, sc.gains, sc.reference)
    r = check_dV1(sc, c, exact=True)
    assert r.passed and r.residual == 0.0
    r = check_nn_update(sc, c, exact=True)
    assert is_refused(r) and "OP_EXP" in r.method


@pytest.mark.slow
@pytest.mark.parametrize("mutation", [None, LawMutation(K1_sign=-1.0)])
def test_ideal_law_exact_and_mutations_nonzero(mutation):
    sc = ScenarioParams.section4()
    r = check_ideal_law(sc, mutation=mutation, exact=True)
    if mutation is None:
        assert r.passed and "differently rounded" in r.method
    else:
        assert not r.passed and r.residual > 1e-9


@pytest.mark.slow
def test_verify_reports_the_exact_records(tmp_path, capsys):
    import json

    from fjrm_cg.cli import main
    out = tmp_path / "ident"
    assert main(["verify", "--only", "identities", "--out", str(out), "--seed", "12345"]) == 0
    data = json.loads((out / "report.json").read_text())
    assert data["exact_draw"] == {"seed": 12345, "points": 2, "prove": True}
    rows = {r["name"]: r for r in data["exact_identities"]}
    for name in ("skew symmetry of dM/dt - 2C (n = 2)", "dV1/dt of the BLF"):     # proofs, with the doubles
        assert rows[name]["residual"] == 0.0 and rows[name]["method"].startswith("proof: the residual is the zero")
    plant = rows["the plant (1) in r, dq_r as printed in (68)"]                 # a proof with the decimals
    assert plant["residual"] > 0 and plant["method"].startswith("proof:") and "read as decimals" in plant["method"]
    ideal = rows["dV2/dt under the ideal laws equals (26)"]                      # too large: randomized only
    assert ideal["method"].startswith("randomized only (degree bound 1111 > 500") and "seed 12345" in ideal["method"]
    assert rows["dV_NN/dt along the update laws"]["method"].startswith("not algebraic: OP_EXP")
    assert "The same identities in exact rational arithmetic" in (out / "report.md").read_text()
    printed = capsys.readouterr().out
    assert "PROOF skew symmetry of dM/dt - 2C (n = 2)" in printed and "replay: --seed 12345" in printed
    assert "RAND  dV2/dt under the ideal laws equals (26)" in printed and "false-pass bound" in printed


@pytest.mark.parametrize("exact_passed", [True, False])
def test_a_failing_exact_identity_fails_verify(exact_passed):
    """verify's exit status (``identities_passed``) reads the exact records too."""
    from verification.checks import CheckResult
    from fjrm_cg.studies.verify import VerifyReport
    ok = CheckResult(name="a", equation="(1)", method="sampled", residual=0.0, tolerance=1e-9, passed=True)
    exact = CheckResult(name="a", equation="(1)", method="exact", residual=0.0 if exact_passed else 1e-3,
                        tolerance=0.0, passed=exact_passed)
    report = VerifyReport(scenario=ScenarioParams.section4(), stages=("identities",), identities=[ok],
                          exact_identities=[exact])
    assert report.identities_passed is exact_passed


def test_a_polynomial_built_for_one_seed_passes_its_randomized_test_only():
    """Issue 33: (x - x1)(x - x2), x1, x2 the points seed 2025 draws, is zero at that seed's
    points; another seed's points see it, and the symbolic reduction refutes it at any seed."""
    import casadi as ca
    from flint import fmpq
    from verification.exact import EXACT_SEED, SAMPLE_BITS, exact_residual
    B = 2 ** SAMPLE_BITS
    rng = np.random.default_rng(EXACT_SEED)
    xs = []
    for _ in range(2):          # exact_residual's order of draws per point: the inputs, then the circle u's
        xs.append(fmpq(int(rng.integers(-B, B, size=1, endpoint=True)[0]), B))
        rng.integers(-B, B, size=1, endpoint=True)
    x = ca.SX.sym("x")
    f = ca.Function("fjrm_adversary", [x], [(x - float(xs[0])) * (x - float(xs[1]))])
    assert all(fmpq(*float(v).as_integer_ratio()) == v for v in xs)   # doubles: the graph holds them exactly
    assert exact_residual(f, seed=EXACT_SEED).zero            # fooled: the seed was known
    assert not exact_residual(f, seed=EXACT_SEED + 1).zero    # a fresh seed is not
    r = exact_check("adversary", "-", f, seed=EXACT_SEED)
    assert not r.passed and "REFUTED" in r.method             # and the reduction is a proof either way
