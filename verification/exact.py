"""Exact evaluation of CasADi SX Functions in rational arithmetic (python-flint's fmpq), for
identities that are rational functions of the state once sin and cos are put on the circle.

The Function's instruction list is replayed (:func:`verification.interval.replay`, the walker
the ball evaluator uses) with every value an exact rational:

- every input entry x_j is a random dyadic rational of the sample set S = {m / B : m = -B, ..., B},
  B = 2^32 (:data:`SAMPLE_BITS`: values in [-1, 1], so that a relative residual reads as in
  doubles), and gets its own rational point on the circle,
  cos = (1 - u_j^2)/(1 + u_j^2), sin = 2 u_j/(1 + u_j^2), u_j another draw from S.  sin and cos
  of an integer combination sum_j k_j x_j (q2, q1 + q2, 2 t, 200 t) are formed exactly from
  these points by the angle-addition formulas (powers of the Gaussian rationals cos + i sin); a
  double constant phase (pi/2 rounded) gets a circle point of its own;
- double constants enter exactly (``fmpq(*float(k).as_integer_ratio())``); ``constants="decimal"``
  instead reads each as the short fraction it rounds (:data:`DECIMAL_DENOMINATOR`, within
  :data:`DECIMAL_ULPS` ulp: 0.1 ** 2 = 0.010000000000000002 as 1/100, 1/1e-4 as 10000), which
  tells a residual of differently rounded constants from a wrong identity;
- ``sign`` and ``fabs`` of an input entry are exact off its zero: the points are drawn in each
  orthant of those entries (friction 0.2 sign(dq)), so the check covers every sign pattern;
- an operation with no exact rational meaning (exp, log, sqrt, tanh, a non-integer power, sin
  of a non-affine argument, a comparison or branch) is a :class:`NotAlgebraic` error naming it,
  unless ``transcendental="free"``: then each such node (the RBF network's Gaussians) is an
  independent random rational (sin/cos of a non-input argument: a random circle point, so
  sin^2 + cos^2 = 1 is kept). Comparisons and branches are refused in both modes.

What a zero at random points shows: a randomized identity test (Schwartz-Zippel), not a proof.
The residual is a rational function
R = P/Q of the drawn variables (the x_j, the u_j and any free symbols; t, q_j and e^{i q_j} are
algebraically independent functions, so the identity holds for all real states iff R = 0 as a
rational function).  Evaluating the instruction list at a point where no division is by zero
gives P(point)/Q(point); if P is not the zero polynomial it vanishes at a uniformly random point
of S^m with probability at most d/|S|, d the total degree of P (the lemma of Schwartz and
Zippel), and at k independent points with probability at most (d/|S|)^k.  d is bounded here by
propagating numerator degrees and denominator factors through the instructions (a common
denominator of a sum is the least common multiple of the operands' factor lists).  In the free
mode a zero shows the identity for every value of the free symbols, hence for the true ones; a
nonzero residual there may only mean that the identity uses a relation between them.  A zero
residual also covers the graph with its double constants: an identity whose sides use
differently rounded constants is nonzero exactly, and reported so.

The points are drawn from a seed (:class:`ExactDraw`): ``verify`` draws a fresh one per run,
records it, and replays it with ``--seed``; k independent points multiply the per-point bound
(``--exact-points``).  A polynomial built to vanish at one seed's points passes that seed only.
Where the residual is small enough (:data:`PROOF_MAX_DEGREE`), the record of
:func:`verification.exact_record.exact_check` also reduces it symbolically
(:mod:`verification.polynomial`): a zero there is a proof.

python-flint is optional (the ``certify`` extra): :func:`~verification.interval.require_flint`.
:func:`rational_eval` replays a graph of field operations in :class:`fractions.Fraction` with the
same walker and needs no python-flint (verification/young.py's exact LDL^T).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Sequence

import casadi as ca
import numpy as np

from .checks import CheckResult
from .interval import IntervalError, compile_sx, replay, require_flint

__all__ = ["NotAlgebraic", "ExactOutcome", "ExactDraw", "exact_residual", "rational_eval", "exact_method",
           "is_refused", "PROOF_MAX_DEGREE",
           "SAMPLE_BITS", "EXACT_POINTS", "EXACT_SEED", "MAX_SIGN_INPUTS", "REFUSED", "DECIMAL_DENOMINATOR",
           "DECIMAL_ULPS"]

#: The sample set S = {m / 2^32 : |m| <= 2^32} for every drawn variable: |S| = 2^33 + 1, so a
#: numerator of degree 1,111 (the largest of the identities, (26)) vanishes at a point by chance
#: with probability below 1.3e-7.  62 bits gave 1e-16 per point but tripled the replay's time
#: (the rationals' size): 11.6 s against 3.6 s for (26) at 30 bits (measured; 32 bits takes about
#: as long).
SAMPLE_BITS = 32
#: Points per sign pattern: two bound a false pass of (26) by 1.7e-14.
EXACT_POINTS = 2
#: ``constants="decimal"``: a double is read as the fraction of denominator at most this ...
DECIMAL_DENOMINATOR = 10 ** 6
#: ... nearest to it, when within this many ulp of it (a few roundings of a decimal gain).
DECIMAL_ULPS = 4
EXACT_SEED = 2025
#: An identity whose residual numerator has a degree bound up to this is also reduced
#: symbolically (verification/polynomial.py): (68)'s 444 takes about 8 s a joint; the ideal law's
#: 1,111 grows past polynomial.MAX_TERMS, so above this the randomized test alone stands.
PROOF_MAX_DEGREE = 500
#: sign/fabs of at most this many input entries (2^6 = 64 orthants of points).
MAX_SIGN_INPUTS = 6
#: The method prefix of a record whose identity could not be evaluated exactly.
REFUSED = "not algebraic"

_TRANSCENDENTAL = ("EXP", "LOG", "SQRT", "TAN", "ASIN", "ACOS", "ATAN", "SINH", "COSH", "TANH", "ASINH",
                   "ACOSH", "ATANH", "EXPM1", "LOG1P", "ATAN2", "HYPOT")
_BRANCHES = ("FMIN", "FMAX", "LT", "LE", "EQ", "NE", "AND", "OR", "NOT", "IF_ELSE_ZERO", "COPYSIGN")


@dataclass(frozen=True)
class ExactDraw:
    """The draws of the randomized identity test: the seed of its points and k, points per
    sign pattern (the false-pass bound is (d/|S|)^k); ``prove``: also try the symbolic proof."""

    seed: int = EXACT_SEED
    points: int = EXACT_POINTS
    prove: bool = True


class NotAlgebraic(ValueError):
    """An instruction with no exact rational meaning (or not handled exactly): ``op`` names it."""

    def __init__(self, op: str, why: str):
        super().__init__(f"not algebraic: OP_{op} ({why})")
        self.op = op
        self.why = why


class _V:
    """An exact value with what the degree bound and the angle rules need: the value (fmpq),
    the numerator degree bound ``nd``, the denominator factors ``dd`` ({key: power}) and, when
    the value is an affine form of input entries, ``form`` = (({j: coeff}), constant)."""

    __slots__ = ("v", "nd", "dd", "form")

    def __init__(self, v, nd: int = 0, dd: dict | None = None, form=None):
        self.v = v
        self.nd = nd
        self.dd = dd if dd is not None else {}
        self.form = form


@dataclass(frozen=True)
class ExactOutcome:
    """The exact residual of an identity at the drawn points.

    Attributes
    ----------
    zero : bool
        Every output entry is exactly 0 at every point.
    relative : float
        Worst |residual| / scale over the points (0.0 when zero), scale from ``scale_outputs``.
    degree : int
        Bound on the total degree d of the residual's numerator polynomial.
    points : int
        Points evaluated (k per sign pattern).
    patterns : int
        Sign patterns (orthants of the sign/fabs input entries) covered, 1 without any.
    per_point : float
        d/|S|, the Schwartz-Zippel bound on a false pass at one point.
    bound : float
        (d/|S|)^k, the bound on a false pass on each sign pattern.
    free_symbols : int
        Transcendental nodes drawn as free symbols (0 in the strict mode).
    redrawn : int
        Points redrawn because a denominator vanished there.
    """

    zero: bool
    relative: float
    degree: int
    points: int
    patterns: int
    per_point: float
    bound: float
    free_symbols: int
    redrawn: int


def _q(x: float, constants: str = "double"):
    """The double ``x`` exactly, or (``constants="decimal"``) the short fraction it rounds."""
    fq = require_flint().fmpq
    if constants == "decimal" and math.isfinite(x) and x != 0:
        fr = Fraction(x).limit_denominator(DECIMAL_DENOMINATOR)
        if abs(float(fr) - x) <= DECIMAL_ULPS * math.ulp(x):
            return fq(fr.numerator, fr.denominator)
    return fq(*float(x).as_integer_ratio())


def _plain_input(c, name_ok=("ASSIGN",)) -> dict:
    """Instruction index -> input entry j for the SIGN/FABS whose argument is an input entry;
    raises :class:`NotAlgebraic` for one whose argument is not."""
    offsets = np.concatenate([[0], np.cumsum([len(nz) for nz in c.in_nz])]).astype(int)
    src: dict[int, int] = {}
    out = {}
    for k, (name, ins, o, _) in enumerate(c.program):
        if name == "INPUT":
            src[o[0]] = int(offsets[ins[0]] + ins[1])
            continue
        if name == "OUTPUT":
            continue
        if name in ("SIGN", "FABS"):
            if ins[0] not in src:
                raise NotAlgebraic(name, "of an expression that is not an input entry: piecewise")
            out[k] = src[ins[0]]
        carried = src.get(ins[0]) if name in name_ok else None
        if name != "CONST":
            for w in o:
                src.pop(w, None)
        if carried is not None:
            src[o[0]] = carried
    return out


def _deg(dd: dict, fdeg: dict) -> int:
    return sum(p * fdeg[key] for key, p in dd.items())


class _Replay:
    """One evaluation at one point: the operation rules (closures over the point)."""

    def __init__(self, fq, point_x, point_u, rng, bound: int, free: bool, constants: str):
        self.fq = fq
        self.constants = constants
        self.x = point_x
        self.u = point_u
        self.rng = rng
        self.bound = bound
        self.free = free
        self.fdeg: dict = {}
        self.keep: list = []          # operands whose id() keys a factor or a free symbol
        self.free_vals: dict = {}
        self.circle_cache: dict = {}

    def draw(self):
        return self.fq(int(self.rng.integers(-self.bound, self.bound, endpoint=True)), self.bound)

    def circle(self, u):
        d = 1 + u * u
        return (1 - u * u) / d, 2 * u / d

    # -- angles --------------------------------------------------------------------------------
    def expi(self, coeffs: dict, const) -> tuple:
        """(cos, sin) of sum_j k_j x_j + phase, exactly; the numerator/denominator degrees."""
        key = (tuple(sorted(coeffs.items())), const)
        if key in self.circle_cache:
            return self.circle_cache[key]
        re, im = self.fq(1), self.fq(0)
        nd = 0
        dd = {}
        for j, k in coeffs.items():
            if k.q != 1:
                raise NotAlgebraic("SIN", f"of a non-integer multiple {k} of input entry {j}")
            kk = int(k.p)
            c, s = self.circle(self.u[j])
            if kk < 0:
                s = -s
            pr, pi = self._gpow(c, s, abs(kk))
            re, im = re * pr - im * pi, re * pi + im * pr
            nd += 2 * abs(kk)
            dd[("circle", j)] = abs(kk)
            self.fdeg[("circle", j)] = 2
        if const != 0:
            fkey = ("phase", const)
            if fkey not in self.free_vals:
                self.free_vals[fkey] = self.draw()
            c, s = self.circle(self.free_vals[fkey])
            re, im = re * c - im * s, re * s + im * c
            nd += 2
            dd[fkey] = 1
            self.fdeg[fkey] = 2
        out = (re, im, nd, dd)
        self.circle_cache[key] = out
        return out

    def _gpow(self, c, s, k: int):
        rr, ri = self.fq(1), self.fq(0)
        br, bi = c, s
        while k:
            if k & 1:
                rr, ri = rr * br - ri * bi, rr * bi + ri * br
            br, bi = br * br - bi * bi, 2 * br * bi
            k >>= 1
        return rr, ri

    def free_symbol(self, name: str, a: _V) -> _V:
        if not self.free:
            raise NotAlgebraic(name, "transcendental")
        key = (name, id(a))
        if key not in self.free_vals:
            self.keep.append(a)
            self.free_vals[key] = self.draw()
        return _V(self.free_vals[key], 1, {})

    # -- the rules -----------------------------------------------------------------------------
    def const(self, k: float) -> _V:
        v = _q(k, self.constants)
        return _V(v, 0, {}, ({}, v))

    def unary(self, name: str, a: _V) -> _V:
        fq = self.fq
        if name == "ASSIGN":
            return a
        if name == "NEG":
            return _V(-a.v, a.nd, a.dd, _scale_form(a.form, fq(-1)))
        if name == "TWICE":
            return _V(2 * a.v, a.nd, a.dd, _scale_form(a.form, fq(2)))
        if name == "SQ":
            return _V(a.v * a.v, 2 * a.nd, {k: 2 * p for k, p in a.dd.items()})
        if name == "INV":
            return self.div(self.const(1.0), a)
        if name == "SIGN":
            return _V(fq(1) if a.v > 0 else (fq(-1) if a.v < 0 else fq(0)), 0, {})
        if name == "FABS":
            return _V(abs(a.v), a.nd, a.dd)
        if name in ("SIN", "COS"):
            if a.form is not None:
                coeffs, const = a.form
                try:
                    re, im, nd, dd = self.expi(coeffs, const)
                except NotAlgebraic:
                    if not self.free:
                        raise
                else:
                    return _V(re if name == "COS" else im, nd, dd)
            elif not self.free:
                raise NotAlgebraic(name, "of an argument that is not an integer combination of inputs")
            key = ("circle-node", id(a))
            if key not in self.free_vals:
                self.keep.append(a)
                self.free_vals[key] = self.draw()
                self.fdeg[key] = 2
            c, s = self.circle(self.free_vals[key])
            return _V(c if name == "COS" else s, 2, {key: 1})
        if name in _TRANSCENDENTAL:
            return self.free_symbol(name, a)
        raise NotAlgebraic(name, "a branch or comparison: piecewise")

    def div(self, a: _V, b: _V) -> _V:
        if b.v == 0:
            raise ZeroDivisionError
        v = a.v / b.v
        if b.nd == 0 and not b.dd:        # a constant divisor
            return _V(v, a.nd, a.dd, _scale_form(a.form, 1 / b.v))
        key = ("div", id(b))
        self.keep.append(b)
        self.fdeg[key] = b.nd
        dd = dict(a.dd)
        dd[key] = dd.get(key, 0) + 1
        return _V(v, a.nd + _deg(b.dd, self.fdeg), dd)

    def binary(self, name: str, a: _V, b: _V) -> _V:
        if name in ("ADD", "SUB"):
            v = a.v + b.v if name == "ADD" else a.v - b.v
            form = None
            if a.form is not None and b.form is not None:
                sgn = 1 if name == "ADD" else -1
                co = dict(a.form[0])
                for j, k in b.form[0].items():
                    co[j] = co.get(j, 0) + sgn * k
                    if co[j] == 0:
                        del co[j]
                form = (co, a.form[1] + sgn * b.form[1])
            if not b.dd and b.nd == 0:
                return _V(v, a.nd, a.dd, form)
            if not a.dd and a.nd == 0:
                return _V(v, b.nd, b.dd, form)
            lcm = dict(a.dd)
            for k, p in b.dd.items():
                if p > lcm.get(k, 0):
                    lcm[k] = p
            dl = _deg(lcm, self.fdeg)
            nd = max(a.nd + dl - _deg(a.dd, self.fdeg), b.nd + dl - _deg(b.dd, self.fdeg))
            return _V(v, nd, lcm, form)
        if name == "MUL":
            form = None
            if a.form is not None and b.form is not None:
                if not a.form[0]:
                    form = _scale_form(b.form, a.form[1])
                elif not b.form[0]:
                    form = _scale_form(a.form, b.form[1])
            dd = dict(a.dd)
            for k, p in b.dd.items():
                dd[k] = dd.get(k, 0) + p
            return _V(a.v * b.v, a.nd + b.nd, dd, form)
        if name == "DIV":
            return self.div(a, b)
        if name in ("POW", "CONSTPOW"):
            if b.nd != 0 or b.dd or b.v.q != 1:
                raise NotAlgebraic(name, "a power whose exponent is not a constant integer")
            k = int(b.v.p)
            base = a if k >= 0 else self.div(self.const(1.0), a)
            k = abs(k)
            return _V(base.v ** k, k * base.nd, {kk: k * p for kk, p in base.dd.items()})
        if name in _TRANSCENDENTAL:
            if not self.free:
                raise NotAlgebraic(name, "transcendental")
            key = (name, id(a), id(b))
            if key not in self.free_vals:
                self.keep += [a, b]
                self.free_vals[key] = self.draw()
            return _V(self.free_vals[key], 1, {})
        raise NotAlgebraic(name, "a branch or comparison: piecewise")


def _scale_form(form, k):
    if form is None:
        return None
    return ({j: c * k for j, c in form[0].items()}, form[1] * k)


def _algebraic_program(f: ca.Function, *, free: bool) -> tuple:
    """The decoded instruction list of ``f`` and its signed input entries (sign/fabs of an
    input), or :class:`NotAlgebraic` naming the first operation, in program order, that has no
    exact meaning here: a transcendental one (unless ``free``), then a comparison or branch,
    then too many signed inputs.  Shared by the randomized test and the symbolic reduction
    (verification/polynomial.py), so that both refuse the same graphs."""
    try:
        c = compile_sx(f)
    except IntervalError as exc:
        raise NotAlgebraic("CALL", str(exc)) from exc
    names = [name for name, *_ in c.program]
    if not free:
        for name in names:
            if name in _TRANSCENDENTAL:
                raise NotAlgebraic(name, "transcendental")
    for name in names:
        if name in _BRANCHES:
            raise NotAlgebraic(name, "a branch or comparison: piecewise")
    signed = sorted(set(_plain_input(c).values()))
    if len(signed) > MAX_SIGN_INPUTS:
        raise NotAlgebraic("SIGN", f"of {len(signed)} input entries (more than {MAX_SIGN_INPUTS})")
    return c, signed


def _input_values(c, xs: Sequence) -> list[list]:
    """The replay's input arguments: entry j of the flattened inputs is the value ``xs[j]``
    (a rational, or a symbol of the symbolic reduction) with its affine form x_j, dense per
    input (the angle rules read sin and cos of integer combinations from the forms)."""
    fq = require_flint().fmpq
    args, pos = [], 0
    for i, nz in enumerate(c.in_nz):
        dense = [None] * c.in_numel[i]
        for k, idx in enumerate(nz):
            dense[idx] = _V(xs[pos + k], 1, {}, ({pos + k: fq(1)}, fq(0)))
        pos += len(nz)
        args.append(dense)
    return args


def exact_residual(f: ca.Function, *, residual_outputs: Sequence[int] = (0,), scale_outputs: Sequence[int] = (),
                   points: int = EXACT_POINTS, seed: int = EXACT_SEED, transcendental: str = "refuse",
                   constants: str = "double") -> ExactOutcome:
    """Evaluate the outputs ``residual_outputs`` of the SX Function ``f`` exactly at random
    rational points (module docstring): are they zero, and how likely is a false pass.

    Parameters
    ----------
    f : casadi.Function
        An SX Function of any inputs (each entry a drawn variable).
    residual_outputs : sequence of int
        The outputs that must vanish (the residual, any shape).
    scale_outputs : sequence of int
        Outputs whose summed magnitudes scale a nonzero residual (the identity's terms).
    points : int
        k, points per sign pattern.
    seed : int
        Seed of the draws (numpy's default_rng).
    transcendental : {"refuse", "free"}
        Refuse transcendental operations (:class:`NotAlgebraic`) or draw each as a free symbol.
    constants : {"double", "decimal"}
        The graph's double constants exactly, or each as the short fraction it rounds.

    Raises
    ------
    NotAlgebraic
        An operation without an exact rational meaning (strict mode), a comparison or branch, or
        a sign/fabs of a non-input expression.
    """
    flint = require_flint()
    if transcendental not in ("refuse", "free"):
        raise ValueError(f"transcendental = {transcendental!r}: 'refuse' or 'free'")
    if constants not in ("double", "decimal"):
        raise ValueError(f"constants = {constants!r}: 'double' or 'decimal'")
    free = transcendental == "free"
    c, signed = _algebraic_program(f, free=free)
    m = sum(len(nz) for nz in c.in_nz)
    bound = 2 ** SAMPLE_BITS
    rng = np.random.default_rng(seed)
    fq = flint.fmpq
    worst, degree, npts, nfree, redrawn = 0.0, 0, 0, 0, 0
    zero = True
    patterns = list(np.ndindex(*([2] * len(signed)))) or [()]
    for pattern in patterns:
        done = 0
        while done < points:
            xs = [fq(int(v), bound) for v in rng.integers(-bound, bound, size=m, endpoint=True)]
            us = [fq(int(v), bound) for v in rng.integers(-bound, bound, size=m, endpoint=True)]
            for j, sgn in zip(signed, pattern):
                # on its orthant a signed input's magnitude is in {k / 2B : 1 <= k <= 2B}: a set of
                # 2B values (S has 2B + 1), so the bound below uses the smaller size
                mag = fq(int(rng.integers(1, 2 * bound, endpoint=True)), 2 * bound)
                xs[j] = mag if sgn == 0 else -mag
            R = _Replay(fq, xs, us, rng, bound, free, constants)
            try:
                outs = replay(c, _input_values(c, xs), R.unary, R.binary, R.const)
            except ZeroDivisionError:
                redrawn += 1
                if redrawn > 10 * points * len(patterns):
                    raise NotAlgebraic("DIV", "a denominator vanishes at every drawn point") from None
                continue
            done += 1
            npts += 1
            nfree = max(nfree, sum(1 for k in R.free_vals if k[0] != "phase"))
            res = [v for i in residual_outputs for v in outs[i] if v is not None]
            scale = sum(abs(v.v) for i in scale_outputs for v in outs[i] if v is not None)
            for v in res:
                degree = max(degree, v.nd)
                if v.v != 0:
                    zero = False
                    rel = abs(v.v) / scale if scale != 0 else abs(v.v)
                    worst = max(worst, float(rel))
    per_point = degree / (2 * bound if signed else 2 * bound + 1)      # Schwartz-Zippel: the smallest set
    return ExactOutcome(zero=zero, relative=worst, degree=degree, points=npts, patterns=len(patterns),
                        per_point=per_point, bound=per_point ** points, free_symbols=nfree, redrawn=redrawn)


_FIELD_UNARY = {"ASSIGN": lambda a: a, "NEG": lambda a: -a, "SQ": lambda a: a * a, "TWICE": lambda a: 2 * a,
                "INV": lambda a: 1 / a}
_FIELD_BINARY = {"ADD": lambda a, b: a + b, "SUB": lambda a, b: a - b, "MUL": lambda a, b: a * b,
                 "DIV": lambda a, b: a / b}


def _field_unary(name: str, a: Fraction) -> Fraction:
    if name not in _FIELD_UNARY:
        raise NotAlgebraic(name, "not a field operation")
    return _FIELD_UNARY[name](a)


def _field_binary(name: str, a: Fraction, b: Fraction) -> Fraction:
    if name in _FIELD_BINARY:
        return _FIELD_BINARY[name](a, b)
    if name in ("POW", "CONSTPOW") and b.denominator == 1:
        return a ** int(b)
    raise NotAlgebraic(name, "not a field operation (or a power with a non-integer exponent)")


def _decimal_fraction(x: float) -> Fraction:
    """The double ``x`` as the short fraction it rounds (as ``constants="decimal"`` reads it),
    else exactly."""
    if math.isfinite(x) and x != 0:
        fr = Fraction(x).limit_denominator(DECIMAL_DENOMINATOR)
        if abs(float(fr) - x) <= DECIMAL_ULPS * math.ulp(x):
            return fr
    return Fraction(x)


def rational_eval(f: ca.Function, args: Sequence[Sequence[Fraction]], *,
                  constants: str = "double") -> list[list[Fraction]]:
    """Every output of the SX Function ``f`` (dense, column-major) in exact rational arithmetic
    with :class:`fractions.Fraction` (no python-flint): the walker
    :func:`~verification.interval.replay`, the graph's double constants taken exactly, the field
    operations and integer powers only.

    Parameters
    ----------
    f : casadi.Function
        An SX Function.
    args : sequence of sequences of Fraction
        Each input, dense (column-major).
    constants : {"double", "decimal"}
        The graph's double constants exactly, or each as the short fraction it rounds.

    Raises
    ------
    NotAlgebraic
        Any other operation (a ValueError), or an MX Function.
    """
    try:
        c = compile_sx(f)
    except IntervalError as exc:
        raise NotAlgebraic("CALL", str(exc)) from exc
    outs = replay(c, args, _field_unary, _field_binary, Fraction if constants == "double" else _decimal_fraction)
    dense = []
    for nz, n, vals in zip(c.out_nz, c.out_numel, outs):
        full = [Fraction(0)] * n
        for j, v in zip(nz, vals):
            if v is not None:
                full[j] = v
        dense.append(full)
    return dense


def exact_method(o: ExactOutcome, *, points: int = EXACT_POINTS, seed: int = EXACT_SEED) -> str:
    """The method text of an exact record: points, seed, set, degree, the Schwartz-Zippel bound."""
    free = (f"; {o.free_symbols} transcendental nodes drawn as free rationals (a zero holds for any values "
            "of them)" if o.free_symbols else "")
    signs = f" in each of {o.patterns} sign patterns" if o.patterns > 1 else ""
    signed = (f", a signed input's magnitude in {{k/2^{SAMPLE_BITS + 1}: 1 <= k <= 2^{SAMPLE_BITS + 1}}}, "
              "|S| the smaller set" if o.patterns > 1 else "")
    return (f"randomized identity test, exact (fmpq) at {points} rational points{signs} ({o.points} in all, seed {seed}; every input and "
            f"circle parameter u (cos = (1-u^2)/(1+u^2), sin = 2u/(1+u^2)) in S = {{m/2^{SAMPLE_BITS}: "
            f"|m| <= 2^{SAMPLE_BITS}}}{signed}){free}; Schwartz-Zippel false-pass bound: numerator degree d <= {o.degree}, "
            f"d/|S| = {o.per_point:.1e} per point, (d/|S|)^{points} = {o.bound:.1e}")


def is_refused(r: CheckResult) -> bool:
    """A record of :func:`verification.exact_record.exact_check` whose identity was not evaluated exactly."""
    return r.method.startswith(REFUSED)
