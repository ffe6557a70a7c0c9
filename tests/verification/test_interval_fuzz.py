"""The interval evaluator (verification/interval.py) fuzzed against mpmath at 50 digits (issue
33): every operation it encloses, on random and adversarial boxes (across zero, integers, the
domain edges, atan2's cut, x = y for comparisons, point and tiny boxes).

For each (operation, box) case:

- value: the exact result at each sampled point of the box (its corners, random points, the
  switch points inside) lies in the value ball, unless the ball is not finite (no enclosure);
- derivative: where the gradient balls are finite, each partial derivative at each point where
  the operation is smooth lies in them, and every sampled point p satisfies the mean-value
  enclosure f(p) in f(c) + sum_k G_k (p_k - c_k) (c the box's centre) that
  verification/certify.py relies on: a jump inside the box with a finite gradient (a switch
  not poisoned) fails here.

The number of cases is asserted, so that a shrinking fuzz shows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import casadi as ca
import numpy as np
import pytest

flint = pytest.importorskip("flint")       # the certify extra
mpmath = pytest.importorskip("mpmath")     # the test extra

from verification.interval import _BINARY, _UNARY, compile_sx, evaluate, evaluate_dual, interval_ball  # noqa: E402

mp = mpmath.mp
#: mpmath's working precision [decimal digits]: the reference, far above a double's 16.
DPS = 50
#: Random and adversarial boxes per operation, and random points per box (besides corners and
#: the switch points inside it).
RANDOM_BOXES, POINTS = 24, 8
SEED = 20261224
#: A point this close (relative) to a switch point or a domain edge is not used for the
#: derivative check (the derivative there is one-sided or infinite).
SMOOTH_MARGIN = 1e-9


@dataclass(frozen=True)
class Op:
    """One operation: its CasADi builder, the mpmath value and partial derivatives, where
    boxes are drawn, its switch points (for adversarial boxes) and where it is defined."""

    name: str
    arity: int
    build: Callable                 # (x, y) -> SX with the operation
    value: Callable                 # mp values -> mp value, or None where undefined
    grad: Callable                  # mp values -> tuple of partials, or None where not smooth
    span: tuple[float, float] = (-3.0, 3.0)
    switches: tuple[float, ...] = ()


def _defined(pred, f):
    return lambda *a: f(*a) if pred(*a) else None


def _sgn(x):
    return mp.mpf(1) if x > 0 else (mp.mpf(-1) if x < 0 else mp.mpf(0))


def _away(x, points):
    return all(abs(x - p) > SMOOTH_MARGIN * max(1, abs(p)) for p in points)


ONE = mp.mpf(1)
ZERO = mp.mpf(0)
UNARY = [
    Op("NEG", 1, lambda x, y: -x, lambda x: -x, lambda x: (-ONE,)),
    Op("EXP", 1, lambda x, y: ca.exp(x), mp.exp, lambda x: (mp.exp(x),), span=(-20, 20)),
    Op("LOG", 1, lambda x, y: ca.log(x), _defined(lambda x: x > 0, mp.log),
       lambda x: (1 / x,) if x > 0 and _away(x, (0,)) else None, span=(-1, 5), switches=(0,)),
    Op("SQRT", 1, lambda x, y: ca.sqrt(x), _defined(lambda x: x >= 0, mp.sqrt),
       lambda x: (1 / (2 * mp.sqrt(x)),) if x > 0 and _away(x, (0,)) else None, span=(-1, 5), switches=(0,)),
    Op("SQ", 1, lambda x, y: x ** 2, lambda x: x * x, lambda x: (2 * x,), switches=(0,)),
    Op("TWICE", 1, lambda x, y: 2 * x, lambda x: 2 * x, lambda x: (2 * ONE,)),
    Op("SIN", 1, lambda x, y: ca.sin(x), mp.sin, lambda x: (mp.cos(x),), span=(-10, 10)),
    Op("COS", 1, lambda x, y: ca.cos(x), mp.cos, lambda x: (-mp.sin(x),), span=(-10, 10)),
    Op("TAN", 1, lambda x, y: ca.tan(x), _defined(lambda x: _away(x, (mp.pi / 2, -mp.pi / 2)), mp.tan),
       lambda x: (1 / mp.cos(x) ** 2,) if _away(x, (mp.pi / 2, -mp.pi / 2)) else None,
       span=(-1.5, 1.5), switches=(float(mp.pi / 2),)),
    Op("ASIN", 1, lambda x, y: ca.asin(x), _defined(lambda x: abs(x) <= 1, mp.asin),
       lambda x: (1 / mp.sqrt(1 - x * x),) if abs(x) < 1 and _away(x, (1, -1)) else None,
       span=(-1.2, 1.2), switches=(1.0, -1.0)),
    Op("ACOS", 1, lambda x, y: ca.acos(x), _defined(lambda x: abs(x) <= 1, mp.acos),
       lambda x: (-1 / mp.sqrt(1 - x * x),) if abs(x) < 1 and _away(x, (1, -1)) else None,
       span=(-1.2, 1.2), switches=(1.0, -1.0)),
    Op("ATAN", 1, lambda x, y: ca.atan(x), mp.atan, lambda x: (1 / (1 + x * x),), span=(-20, 20)),
    Op("SINH", 1, lambda x, y: ca.sinh(x), mp.sinh, lambda x: (mp.cosh(x),), span=(-10, 10)),
    Op("COSH", 1, lambda x, y: ca.cosh(x), mp.cosh, lambda x: (mp.sinh(x),), span=(-10, 10)),
    Op("TANH", 1, lambda x, y: ca.tanh(x), mp.tanh, lambda x: (1 - mp.tanh(x) ** 2,), span=(-10, 10)),
    Op("ASINH", 1, lambda x, y: ca.asinh(x), mp.asinh, lambda x: (1 / mp.sqrt(x * x + 1),), span=(-10, 10)),
    Op("ACOSH", 1, lambda x, y: ca.acosh(x), _defined(lambda x: x >= 1, mp.acosh),
       lambda x: (1 / mp.sqrt(x * x - 1),) if x > 1 and _away(x, (1,)) else None, span=(0.5, 5), switches=(1.0,)),
    Op("ATANH", 1, lambda x, y: ca.atanh(x), _defined(lambda x: abs(x) < 1, mp.atanh),
       lambda x: (1 / (1 - x * x),) if abs(x) < 1 and _away(x, (1, -1)) else None,
       span=(-1.1, 1.1), switches=(1.0, -1.0)),
    Op("INV", 1, lambda x, y: 1 / x, _defined(lambda x: x != 0, lambda x: 1 / x),
       lambda x: (-1 / (x * x),) if x != 0 and _away(x, (0,)) else None, switches=(0,)),
    Op("FABS", 1, lambda x, y: ca.fabs(x), abs, lambda x: (_sgn(x),) if _away(x, (0,)) else None, switches=(0,)),
    Op("SIGN", 1, lambda x, y: ca.sign(x), _sgn, lambda x: (ZERO,) if _away(x, (0,)) else None, switches=(0,)),
    Op("NOT", 1, lambda x, y: ca.logic_not(x), lambda x: ONE if x == 0 else ZERO,
       lambda x: (ZERO,) if _away(x, (0,)) else None, switches=(0,)),
    Op("EXPM1", 1, lambda x, y: ca.expm1(x), mp.expm1, lambda x: (mp.exp(x),), span=(-5, 5), switches=(0,)),
    Op("LOG1P", 1, lambda x, y: ca.log1p(x), _defined(lambda x: x > -1, mp.log1p),
       lambda x: (1 / (1 + x),) if x > -1 and _away(x, (-1,)) else None, span=(-1.5, 3), switches=(-1.0, 0.0)),
    Op("FLOOR", 1, lambda x, y: ca.floor(x), mp.floor,
       lambda x: (ZERO,) if _away(x, tuple(range(-4, 5))) else None, switches=(-1.0, 0.0, 1.0, 2.0)),
    Op("CEIL", 1, lambda x, y: ca.ceil(x), mp.ceil,
       lambda x: (ZERO,) if _away(x, tuple(range(-4, 5))) else None, switches=(-1.0, 0.0, 1.0, 2.0)),
]


def _pow_defined(x, y):
    return x > 0 or (x == 0 and y > 0) or (x < 0 and y == int(y))


def _cmp(f):
    return lambda x, y: ONE if f(x, y) else ZERO


def _cmp_grad(x, y):
    return (ZERO, ZERO) if abs(x - y) > SMOOTH_MARGIN * max(1, abs(x)) else None


def _logic_grad(x, y):
    return (ZERO, ZERO) if _away(x, (0,)) and _away(y, (0,)) else None


BINARY = [
    Op("ADD", 2, lambda x, y: x + y, lambda x, y: x + y, lambda x, y: (ONE, ONE)),
    Op("SUB", 2, lambda x, y: x - y, lambda x, y: x - y, lambda x, y: (ONE, -ONE)),
    Op("MUL", 2, lambda x, y: x * y, lambda x, y: x * y, lambda x, y: (y, x), switches=(0,)),
    Op("DIV", 2, lambda x, y: x / y, _defined(lambda x, y: y != 0, lambda x, y: x / y),
       lambda x, y: (1 / y, -x / y ** 2) if _away(y, (0,)) else None, switches=(0,)),
    Op("POW", 2, lambda x, y: x ** y, _defined(_pow_defined, lambda x, y: mp.power(x, y)),
       lambda x, y: (y * mp.power(x, y - 1), mp.power(x, y) * mp.log(x)) if x > 0 and _away(x, (0,)) else None,
       span=(-1, 3), switches=(0,)),
    Op("FMIN", 2, lambda x, y: ca.fmin(x, y), min,
       lambda x, y: ((ONE, ZERO) if x < y else (ZERO, ONE)) if _cmp_grad(x, y) else None),
    Op("FMAX", 2, lambda x, y: ca.fmax(x, y), max,
       lambda x, y: ((ONE, ZERO) if x > y else (ZERO, ONE)) if _cmp_grad(x, y) else None),
    Op("LT", 2, lambda x, y: x < y, _cmp(lambda x, y: x < y), _cmp_grad),
    Op("LE", 2, lambda x, y: x <= y, _cmp(lambda x, y: x <= y), _cmp_grad),
    Op("EQ", 2, lambda x, y: x == y, _cmp(lambda x, y: x == y), _cmp_grad),
    Op("NE", 2, lambda x, y: x != y, _cmp(lambda x, y: x != y), _cmp_grad),
    Op("AND", 2, lambda x, y: ca.logic_and(x, y), _cmp(lambda x, y: x != 0 and y != 0), _logic_grad, switches=(0,)),
    Op("OR", 2, lambda x, y: ca.logic_or(x, y), _cmp(lambda x, y: x != 0 or y != 0), _logic_grad, switches=(0,)),
    Op("IF_ELSE_ZERO", 2, lambda x, y: ca.if_else(x, y, 0), lambda x, y: y if x != 0 else ZERO,
       lambda x, y: ((ZERO, ONE) if x != 0 else (ZERO, ZERO)) if _away(x, (0,)) else None, switches=(0,)),
    Op("ATAN2", 2, lambda x, y: ca.atan2(x, y), _defined(lambda x, y: x != 0 or y != 0, mp.atan2),
       lambda x, y: ((y / (x * x + y * y), -x / (x * x + y * y))
                     if (_away(x, (0,)) or y > 0) and (x != 0 or y != 0) else None), switches=(0,)),
    Op("HYPOT", 2, lambda x, y: ca.hypot(x, y), mp.hypot,
       lambda x, y: (x / mp.hypot(x, y), y / mp.hypot(x, y)) if (x != 0 or y != 0) else None, switches=(0,)),
    Op("COPYSIGN", 2, lambda x, y: ca.copysign(x, y), lambda x, y: abs(x) * (-1 if y < 0 else 1),
       lambda x, y: ((_sgn(x) * (-1 if y < 0 else 1), ZERO) if _away(x, (0,)) and _away(y, (0,)) else None),
       switches=(0,)),
]
#: CONSTPOW x^k with k a graph constant (one k per box).
CONSTPOW_EXPONENTS = (2.5, -1.5, 0.5, 3.0, -2.0, 1.0 / 3.0)


def _ops() -> list[Op]:
    return UNARY + BINARY


def _function(op: Op, k: float | None = None) -> ca.Function:
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    if op.name == "CONSTPOW":
        return ca.Function("fjrm_fuzz", [x], [ca.constpow(x, k)])
    e = op.build(x, y)
    return ca.Function("fjrm_fuzz", [x] if op.arity == 1 else [x, y], [e])


def _boxes(op: Op, rng: np.random.Generator) -> list[list[tuple[float, float]]]:
    """Random boxes in the op's span (widths log-uniform in [1e-12, 4]), then adversarial ones
    per switch point: straddling it, ending on it, a point box on it and a 1e-15 box around it;
    for two inputs also x = y boxes and atan2's cut."""
    lo, hi = op.span
    out = []
    for _ in range(RANDOM_BOXES):
        box = []
        for _ in range(op.arity):
            c, w = float(rng.uniform(lo, hi)), float(10 ** rng.uniform(-12, np.log10(4)))
            box.append((c - w / 2, c + w / 2))
        out.append(box)
    other = lambda: (lambda c: (c - 0.3, c + 0.3))(float(rng.uniform(lo, hi)))   # noqa: E731
    for s in op.switches:
        for iv in ((s - 0.5, s + 0.5), (s - 1e-9, s + 2e-9), (s, s + 0.25), (s - 0.25, s), (s, s), (s - 1e-15, s + 1e-15)):
            out.append([iv] if op.arity == 1 else [iv, other()])
            if op.arity == 2:
                out.append([other(), iv])
                out.append([iv, iv])
    if op.arity == 2:
        out += [[(0.0, 1.0), (0.5, 0.5)], [(0.5, 0.5), (0.0, 1.0)], [(0.2, 0.7), (0.4, 0.9)], [(1.0, 1.0), (1.0, 1.0)]]
    if op.name == "ATAN2":      # across the cut {second <= 0, first = 0}, beside it and at the origin
        out += [[(-0.05, 0.05), (-1.05, -0.95)], [(-1e-12, 1e-12), (-3.0, -1.0)], [(-0.05, 0.05), (0.95, 1.05)],
                [(-0.1, 0.1), (-0.1, 0.1)], [(0.0, 0.0), (-2.0, -1.0)]]
    return out


def _points(box, op: Op, rng: np.random.Generator) -> list[tuple[float, ...]]:
    corners = [tuple(float(x) for x in c) for c in np.array(np.meshgrid(*box)).reshape(len(box), -1).T]
    rand = [tuple(float(rng.uniform(a, b)) for a, b in box) for _ in range(POINTS)]
    inside = [tuple(float(s) if a <= s <= b else 0.5 * (a + b) for a, b in box) for s in op.switches]
    return corners + rand + inside


def _mp(b):
    """An arb ball's exact (midpoint, radius) as mpmath numbers."""
    (m, e), (rm, re) = b.mid().man_exp(), b.rad().man_exp()
    return mp.ldexp(int(m), int(e)), mp.ldexp(int(rm), int(re))


def _inside(v, b) -> bool:
    mid, rad = _mp(b)
    return abs(v - mid) <= rad


def _check_case(op: Op, box, k, rng) -> tuple[int, int]:
    """One (op, box): the value and derivative checks; returns (points checked, gradient checks)."""
    f = compile_sx(_function(op, k))
    balls = [[interval_ball(a, b)] for a, b in box]
    (vb,), = evaluate(f, balls)
    vals, grads = evaluate_dual(f, balls, [(i, 0) for i in range(len(box))])
    vd, = vals[0]
    g = grads[0][0]
    assert vd.overlaps(vb), (op.name, box)                   # the dual's value is the same ball
    finite_g = all(x.is_finite() for x in g) and vb.is_finite()
    centre = tuple(0.5 * (a + b) for a, b in box)
    value = (lambda x: mp.power(x, k)) if op.name == "CONSTPOW" else op.value
    fc = value(*map(mp.mpf, centre)) if all(_ok(value, centre)) else None
    checked = grad_checked = 0
    defined_everywhere = True
    for p in _points(box, op, rng):
        pm = tuple(mp.mpf(float(x)) for x in p)
        v = value(*pm) if _ok(value, p)[0] else None
        if v is None or not mp.isfinite(v):
            defined_everywhere = False
            continue
        checked += 1
        if vb.is_finite():
            assert _inside(v, vb), (op.name, box, p, v, vb)
        if not finite_g:
            continue
        gp = _grad(op, k, pm)
        if gp is not None:
            grad_checked += 1
            for gi, bi in zip(gp, g):
                assert _inside(gi, bi), (op.name, "derivative", box, p, gi, bi)
    if finite_g and defined_everywhere and fc is not None:     # the mean-value enclosure
        for p in _points(box, op, rng):
            pm = tuple(mp.mpf(float(x)) for x in p)
            mv = flint.arb(0)
            for gi, x, c in zip(g, p, centre):
                mv = mv + gi * (flint.arb(x) - flint.arb(c))
            mid, rad = _mp(mv)
            assert abs(value(*pm) - fc - mid) <= rad + mp.mpf(10) ** (-DPS + 10), (op.name, "mean value", box, p)
    return checked, grad_checked


def _ok(value, p) -> list[bool]:
    try:
        v = value(*(mp.mpf(float(x)) for x in p))
    except (ValueError, ZeroDivisionError):
        return [False]
    return [v is not None and (not isinstance(v, mpmath.mpc)) and mp.isfinite(v)]


def _grad(op: Op, k, pm):
    if op.name == "CONSTPOW":
        x, = pm
        return (k * mp.power(x, k - 1),) if x > 0 and _away(x, (0,)) else None
    return op.grad(*pm)


CONSTPOW = Op("CONSTPOW", 1, None, None, None, span=(-1, 3), switches=(0,))
CASES = [(op, i) for op in _ops() + [CONSTPOW] for i in range(1)]


@pytest.mark.parametrize("op", _ops() + [CONSTPOW], ids=lambda o: o.name)
def test_the_operation_is_the_casadi_one(op):
    """The fuzzed builder produces the instruction named (so the reference's semantics are
    CasADi's), and CasADi's double result matches the reference at random points."""
    k = 2.5
    f = _function(op, k)
    ops = {getattr(ca, f"OP_{op.name}")}
    assert ops & {f.instruction_id(i) for i in range(f.n_instructions())}, op.name
    rng = np.random.default_rng(SEED)
    value = (lambda x: mp.power(x, k)) if op.name == "CONSTPOW" else op.value
    for _ in range(20):
        p = tuple(rng.uniform(*op.span) for _ in range(f.n_in()))
        if not _ok(value, p)[0]:
            continue
        got = float(f(*p))
        want = float(value(*(mp.mpf(x) for x in p)))
        assert got == pytest.approx(want, rel=1e-13, abs=1e-300), (op.name, p)


def test_every_rule_of_the_evaluator_is_fuzzed():
    names = {op.name for op in _ops()} | {"CONSTPOW"}
    assert set(_UNARY) - {"ASSIGN"} <= names and set(_BINARY) <= names      # ASSIGN: a copy, no rule


def test_enclosures_and_derivative_enclosures_hold_against_mpmath():
    mp.dps = DPS
    rng = np.random.default_rng(SEED)
    cases = points = grad_points = 0
    for op in _ops() + [CONSTPOW]:
        for box in _boxes(op, rng):
            k = float(rng.choice(CONSTPOW_EXPONENTS)) if op.name == "CONSTPOW" else None
            if op.name == "CONSTPOW" and k != int(k):
                box = [(max(a, 1e-3), max(b, 1e-3)) for a, b in box]   # x^2.5: defined for x >= 0 only
            c, gc = _check_case(op, box, k, rng)
            cases += 1
            points += c
            grad_points += gc
    # the count of cases (docs/verification.md "A sound interval evaluator"): a shrinking fuzz shows
    assert cases >= 45 * RANDOM_BOXES, cases
    assert points > 10 * cases and grad_points > 5 * cases, (cases, points, grad_points)


def test_no_false_certificate_through_a_branch():
    """Issue 33's example: the minimum of lambda_min(diag(if_else(|x - 0.3| < 0.1, 1, 3), 5)) over
    [-1, 1] is 1; the search once certified [3, 3] (the comparison's derivative was 0)."""
    from verification.certify import lambda_min_search
    x = ca.SX.sym("x", 1)
    M = ca.Function("fjrm_branch_M", [x], [ca.diag(ca.vertcat(ca.if_else(ca.fabs(x - 0.3) < 0.1, 1, 3), 5))])
    r = lambda_min_search(M, [], [-1.0], [1.0], max_boxes=500)
    assert r.lo <= 1.0 <= r.hi + 1e-12 and "switches (FABS, LT, IF_ELSE_ZERO, NOT)" in r.method, r


def test_no_false_enclosure_across_the_atan2_cut():
    """Issue 33's example: on a box across the negative x-axis half the values are near -pi;
    the centred form once enclosed 3.1 +- 0.05."""
    from verification.interval import centred_form
    y = ca.SX.sym("y", 2)
    f = ca.Function("fjrm_atan2", [y], [ca.atan2(y[1], y[0])])
    enc, = centred_form(f, [-1.05, -0.05], [-0.95, 0.05])
    assert not enc.is_finite() or (enc.contains(flint.arb(-3.1)) and enc.contains(flint.arb(3.1))), enc
    (plain,), = evaluate(f, [[interval_ball(-1.05, -0.95), interval_ball(-0.05, 0.05)]])
    assert plain.contains(flint.arb(-3.1)) and plain.contains(flint.arb(3.1))
