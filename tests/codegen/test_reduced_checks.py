"""The step checks before its kernel only what an output may hide (issue 35 item 1,
docs/c-module.md "Which values are checked"): the propagation rules of codegen.exposure hold in
IEEE arithmetic, and a NaN or infinity in any single entry of any input of the committed
runtime modules' step_prepared still gives the status of the full checks with nothing written,
in the default build and with every input checked first (<PREFIX>_CHECK_EVERY_INPUT=1)."""

from __future__ import annotations

import itertools
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from codegen.exposure import PROPAGATING, surely_exposed
from codegen.module import MODULE_FLAGS
from fjrm_cg.studies.cmodule import build_controller_module
from fjrm_cg.studies.crosscheck import random_points


NONFINITE = (np.nan, np.inf, -np.inf)
#: Operands the non-finite one meets: zeros of both signs, the extremes, and non-finite ones.
OTHERS = (0.0, -0.0, 1.0, -2.5, 1e308, -1e308, 5e-324, np.inf, -np.inf, np.nan)
#: Each propagating operation as CasADi builds it from its operands.
BUILD = {ca.OP_ADD: lambda a, b: a + b, ca.OP_SUB: lambda a, b: a - b, ca.OP_MUL: lambda a, b: a * b,
         ca.OP_DIV: lambda a, b: a / b, ca.OP_NEG: lambda a, b: -a, ca.OP_SQ: lambda a, b: a * a,
         ca.OP_TWICE: lambda a, b: 2 * a, ca.OP_FABS: lambda a, b: ca.fabs(a),
         ca.OP_SQRT: lambda a, b: ca.sqrt(a)}


@pytest.mark.parametrize("op", sorted(set(PROPAGATING) - {ca.OP_ASSIGN}))
def test_a_propagating_operation_makes_a_non_finite_operand_a_non_finite_result(op):
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    f = ca.Function("f", [a, b], [BUILD[op](a, b)])
    assert {f.instruction_id(k) for k in range(f.n_instructions())} >= {op}
    for pos, bad, other in itertools.product(PROPAGATING[op], NONFINITE, OTHERS):
        args = (bad, other) if pos == 0 else (other, bad)
        assert not np.isfinite(float(f(*args))), (op, args)


@pytest.mark.parametrize("hide, args", [
    (lambda a, b: ca.fmax(a, b), (np.nan, 1.0)),       # fmax returns the other operand of a NaN
    (lambda a, b: ca.fmin(a, b), (np.nan, 1.0)),
    (lambda a, b: b / a, (np.inf, 1.0)),                # x / Inf = 0
    (lambda a, b: ca.exp(a), (-np.inf, 0.0)),           # exp(-Inf) = 0
    (lambda a, b: ca.atan(a), (np.inf, 0.0)),           # pi/2
    (lambda a, b: ca.if_else(b > 0, b, a), (np.nan, 1.0)),
    (lambda a, b: ca.tanh(a), (np.inf, 0.0)),
])
def test_an_operation_that_can_hide_a_non_finite_operand_does_not_expose_it(hide, args):
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    f = ca.Function("f", [a, b], [hide(a, b) + b])
    assert np.isfinite(float(f(*args)))                 # the reason: the value is hidden
    assert not surely_exposed(f, [0])[0][0]


@pytest.mark.parametrize("hidden, gap, runs", [
    ("..xx....x", 4, [(2, 7)]),                  # 4 exposed entries between: one call
    ("..xx....x", 3, [(2, 2), (8, 1)]),
    ("..xx.....x", 4, [(2, 2), (9, 1)]),
    ("xx", 4, [(0, 2)]),
    ("....", 4, []),
])
def test_runs_of_checked_entries_close_together_are_checked_as_one(hidden, gap, runs):
    """Entries checked before the kernel at most ``gap`` apart are one all_finite call: the
    exposed ones between are checked early too, which is harmless (a failure takes the full
    checks' path, whose status it returns)."""
    from codegen.c_source import _runs
    assert _runs(np.array([c == "x" for c in hidden]), gap) == runs


def test_exposure_follows_chains_and_only_the_checked_outputs():
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2)
    chain = ca.sqrt(ca.fabs(-(2 * (x[0] * y[0]) - x[1]))) / ca.exp(y[1])
    f = ca.Function("f", [x, y], [chain, ca.fmax(x[2], 0) + y[1]])
    ex = surely_exposed(f, [0])
    assert ex[0].tolist() == [True, True, False] and ex[1].tolist() == [True, False]
    ex = surely_exposed(f, [0, 1])
    assert ex[0].tolist() == [True, True, False] and ex[1].tolist() == [True, True]
    assert [e.tolist() for e in surely_exposed(f, [])] == [[False] * 3, [False] * 2]


# ---- the committed runtime modules' step_prepared, every input entry ----------------------

REPO = Path(__file__).resolve().parents[2]
MODULES = {"double": ("dnismco", "fjrm_dnismco"), "float": ("dnismco_f32", "fjrm_dnismco_f32")}


@pytest.fixture(scope="module", params=[(real, every) for real in MODULES for every in (False, True)],
                ids=lambda v: f"{v[0]}-{'every-input-first' if v[1] else 'default'}")
def built(request, tmp_path_factory):
    real, every = request.param
    folder, px = MODULES[real]
    flags = MODULE_FLAGS + ((f"-D{px.upper()}_CHECK_EVERY_INPUT=1",) if every else ())
    return build_controller_module(REPO / "codegen" / "generated" / folder, tmp_path_factory.mktemp(folder),
                                   prefix=px, flags=flags).ctypes()


@pytest.fixture(scope="module")
def point(shipped_dnismco, section4):
    t0, y, xs, p = random_points(shipped_dnismco, section4, 1, seed=35)[0]
    return t0, y, xs, p


def _call(m, t, y, xi, prep):
    dt = m.dtype
    xi, u = xi.astype(dt), np.full(m.nu, 7.0, dt)
    before = xi.copy()
    status = m.step_prepared_raw(t, y.astype(dt), xi, prep.astype(dt), u)
    return status, bool(np.array_equal(xi, before, equal_nan=True) and np.all(u == 7.0))


def test_every_non_finite_input_entry_is_the_full_checks_status(built, point):
    m = built
    t0, y, xs, p = point
    prep = np.zeros(m.nprep, m.dtype)
    assert m.prepare_raw(p.astype(m.dtype), prep) == 0
    assert _call(m, t0, y, xs, prep)[0] == 0                     # the point itself steps
    codes = m.status_codes
    P = m.prefix.upper()
    wrong = []
    for value in NONFINITE:
        cases = [("t", -1, 2)] + [("y", i, 2) for i in range(y.size)] + [("xi", i, 2) for i in range(xs.size)] \
            + [("prep", i, 7) for i in range(m.nprep - 1)]
        for where, i, code in cases:
            t, yy, xx, pp = t0, y.copy(), xs.copy(), prep.copy()
            if where == "t":
                t = value
            else:
                {"y": yy, "xi": xx, "prep": pp}[where][i] = value
            status, untouched = _call(m, t, yy, xx, pp)
            expected = codes[f"{P}_ERR_NONFINITE_INPUT" if code == 2 else f"{P}_ERR_PREP"]
            if status != expected or not untouched:
                wrong.append((where, i, value, status, untouched))
    assert wrong == []


def test_several_faults_keep_the_order_of_the_full_checks(built, point, shipped_dnismco, section4):
    """A NaN in an entry checked after the kernel, with a broken tag or a guard violation: the
    input's status, as when every input was checked first."""
    m = built
    t0, y, xs, p = point
    prep = np.zeros(m.nprep, m.dtype)
    m.prepare_raw(p.astype(m.dtype), prep)
    P = m.prefix.upper()
    xx = xs.copy()
    xx[0] = np.nan                                  # the state's first entry: exposed in both modules
    broken = prep.copy()
    broken[-1] += 1                                 # the tag
    assert _call(m, t0, y, xx, broken) == (m.status_codes[f"{P}_ERR_NONFINITE_INPUT"], True)
    far = y.copy()
    n = shipped_dnismco.n
    far[0] = far[4 * n] + 10.0                      # e_1 far past ka_1: the guard
    assert _call(m, t0, far, xs, prep)[0] == m.status_codes[f"{P}_ERR_GUARD"]
    assert _call(m, t0, far, xx, prep) == (m.status_codes[f"{P}_ERR_NONFINITE_INPUT"], True)
