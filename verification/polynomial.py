"""A symbolic proof of an identity that is a rational function after the circle substitution:
its residual reduced exactly in Q(x, u), with python-flint's multivariate polynomials (fmpq_mpoly).

The randomized test of :mod:`verification.exact` evaluates the residual at random rational points
and bounds a false pass by Schwartz-Zippel.  Here the same instruction list is replayed once with
every value a rational function P/Q of the symbols instead of a number (the replay rules of
:class:`verification.exact._Replay`, so the two read the graph alike):

- every input entry x_j is a symbol, and so is each circle parameter u_j (cos x_j =
  (1 - u_j^2)/(1 + u_j^2), sin x_j = 2 u_j/(1 + u_j^2)), a phase constant's circle parameter
  too: t, q_j and e^{i q_j} are algebraically independent functions, so the identity holds for
  all real states iff the residual is the zero rational function;
- ``sign`` and ``fabs`` of an input entry on each orthant: x_j = s_j y_j with s_j = +-1 fixed and
  y_j a symbol (a polynomial identity on an open orthant holds on it identically);
- the graph's double constants exactly (``constants="double"``) or as the decimals they round.

The residual's numerator is the zero polynomial, or it is not: a **proof**, no probability.  The
replay stops, and the randomized test stands, when a polynomial grows past :data:`MAX_TERMS`
terms, or at an operation the randomized test refuses too (a transcendental one, a branch).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np

from .exact import NotAlgebraic, _algebraic_program, _q, _Replay, _V, _input_values
from .interval import replay, require_flint

__all__ = ["MAX_TERMS", "PHASE_SYMBOLS", "SymbolicOutcome", "TooLarge", "symbolic_residual"]

#: A polynomial of more terms than this ends the reduction (the graph is "too large": its
#: randomized test stands).  The identities proven here stay below 10^4 (docs/verification.md).
MAX_TERMS = 200_000
#: Circle parameters kept for phase constants (pi/2 rounded and the like) beyond the inputs'.
PHASE_SYMBOLS = 8


class TooLarge(ValueError):
    """A polynomial of the reduction grew past :data:`MAX_TERMS` terms."""


@dataclass(frozen=True)
class SymbolicOutcome:
    """The residual reduced symbolically: ``zero`` (on every sign pattern), the largest
    polynomial met (terms) and the symbols used."""

    zero: bool
    patterns: int
    max_terms: int
    symbols: int


class _Field:
    """Q(symbols) over one fmpq_mpoly context: values are :class:`_RF` fractions (unreduced
    until they grow: a gcd then cancels)."""

    def __init__(self, nvars: int):
        flint = require_flint()
        self.flint = flint
        self.ctx = flint.fmpq_mpoly_ctx.get(("z", nvars), "lex")
        self.gens = self.ctx.gens()
        self.used = 0
        self.max_terms = 0

    def const(self, q) -> "_RF":
        return _RF(self, self.ctx.constant(q), self.ctx.constant(1))

    def symbol(self) -> "_RF":
        if self.used >= len(self.gens):
            raise TooLarge("more symbols than the context holds")
        g = self.gens[self.used]
        self.used += 1
        return _RF(self, g, self.ctx.constant(1))


class _RF:
    """A rational function num/den of the field's symbols; ``sign`` is the known sign of a
    signed input entry (+-1), else None."""

    __slots__ = ("F", "num", "den", "sign")

    def __init__(self, F: _Field, num, den, sign: int | None = None):
        n = max(len(num), len(den))
        if n > MAX_TERMS:
            raise TooLarge(f"a polynomial of {n} terms (more than {MAX_TERMS})")
        F.max_terms = max(F.max_terms, len(num), len(den))
        self.F, self.num, self.den, self.sign = F, num, den, sign

    def _const_den(self) -> bool:
        return self.den.is_constant()

    def _lift(self, o) -> "_RF":
        return o if isinstance(o, _RF) else self.F.const(o)

    def __add__(self, o):
        o = self._lift(o)
        if self.den == o.den:
            return _RF(self.F, self.num + o.num, self.den)
        if self._const_den() and o._const_den():
            return _RF(self.F, self.num * o.den + o.num * self.den, self.den * o.den)
        g = self.den.gcd(o.den)        # over the least common denominator: the fractions stay small
        da, db = self.den / g, o.den / g
        return _RF(self.F, self.num * db + o.num * da, self.den * db)

    __radd__ = __add__

    def __neg__(self):
        return _RF(self.F, -self.num, self.den, None if self.sign is None else -self.sign)

    def __sub__(self, o):
        return self + (-self._lift(o))

    def __rsub__(self, o):
        return self._lift(o) + (-self)

    def __mul__(self, o):
        o = self._lift(o)
        a, b, c, d = self.num, self.den, o.num, o.den
        if not d.is_constant():            # cancel across: (a/b)(c/d) with gcd(a, d), gcd(c, b) out
            g = a.gcd(d)
            a, d = a / g, d / g
        if not b.is_constant():
            g = c.gcd(b)
            c, b = c / g, b / g
        return _RF(self.F, a * c, b * d)

    __rmul__ = __mul__

    def __truediv__(self, o):
        o = self._lift(o)
        if o.num.is_zero():
            raise ZeroDivisionError
        return self * _RF(self.F, o.den, o.num)

    def __rtruediv__(self, o):
        return self._lift(o) / self

    def __pow__(self, k: int):
        out = self.F.const(1)
        for _ in range(int(k)):
            out = out * self
        return out

    def is_zero(self) -> bool:
        return self.num.is_zero()

    def __eq__(self, o):
        return (self - self._lift(o)).is_zero()

    def __ne__(self, o):
        return not self == o

    __hash__ = None

    # sign and fabs are applied to signed input entries only (verification.exact._plain_input)
    def __gt__(self, o):
        return self._signed(o) > 0

    def __lt__(self, o):
        return self._signed(o) < 0

    def __abs__(self):
        return self if self._signed(0) > 0 else -self

    def _signed(self, o) -> int:
        if self.sign is None or not (o == 0):
            raise NotAlgebraic("SIGN", "of an expression whose sign is not fixed on the orthant")
        return self.sign


class _SymbolicReplay(_Replay):
    """:class:`verification.exact._Replay` with symbols for its random draws (phase circles)."""

    def __init__(self, F: _Field, xs, us, constants: str):
        super().__init__(require_flint().fmpq, xs, us, None, 0, False, constants)   # fmpq for the affine forms
        self.F = F

    def draw(self):
        return self.F.symbol()

    def const(self, k: float) -> _V:
        out = super().const(k)               # its affine form keeps the exact fmpq: the angle rules read it
        return _V(self.F.const(_q(k, self.constants)), out.nd, out.dd, out.form)

    @staticmethod
    def _constant(b: _V):
        """The exact fmpq of a constant operand, or None."""
        return b.form[1] if b.form is not None and not b.form[0] else None

    def div(self, a: _V, b: _V) -> _V:
        k = self._constant(b)
        if k is not None:          # a constant divisor: the form scales by the exact 1/k
            if k == 0:
                raise ZeroDivisionError
            return _V(a.v / b.v, a.nd, a.dd, None if a.form is None else
                      ({j: c / k for j, c in a.form[0].items()}, a.form[1] / k))
        return super().div(a, b)

    def binary(self, name: str, a: _V, b: _V) -> _V:
        if name in ("POW", "CONSTPOW"):
            k = self._constant(b)
            if k is None or k.q != 1:
                raise NotAlgebraic(name, "a power whose exponent is not a constant integer")
            k = int(k.p)
            base = a if k >= 0 else self.div(self.const(1.0), a)
            return _V(base.v ** abs(k), 0, {})
        return super().binary(name, a, b)


def symbolic_residual(f: ca.Function, *, residual_outputs: Sequence[int] = (0,),
                      constants: str = "double") -> SymbolicOutcome:
    """Reduce the outputs ``residual_outputs`` of the SX Function ``f`` symbolically (module
    docstring): is each the zero rational function on every sign pattern?

    Raises
    ------
    NotAlgebraic
        As :func:`verification.exact.exact_residual` (a transcendental operation, a branch).
    TooLarge
        A polynomial grew past :data:`MAX_TERMS` terms.
    """
    c, signed = _algebraic_program(f, free=False)
    m = sum(len(nz) for nz in c.in_nz)
    patterns = list(np.ndindex(*([2] * len(signed)))) or [()]
    zero, biggest, used = True, 0, 0
    for pattern in patterns:
        F = _Field(2 * m + PHASE_SYMBOLS)
        xs = [F.symbol() for _ in range(m)]
        us = [F.symbol() for _ in range(m)]
        for j, s in zip(signed, pattern):
            sign = 1 if s == 0 else -1
            xs[j] = _RF(F, xs[j].num * sign, xs[j].den, sign)
        R = _SymbolicReplay(F, xs, us, constants)
        outs = replay(c, _input_values(c, xs), R.unary, R.binary, R.const)
        res = [v for i in residual_outputs for v in outs[i] if v is not None]
        zero = zero and all(_as_rf(F, v.v).is_zero() for v in res)
        biggest, used = max(biggest, F.max_terms), max(used, F.used)
    return SymbolicOutcome(zero=zero, patterns=len(patterns), max_terms=biggest, symbols=used)


def _as_rf(F: _Field, v) -> _RF:
    return v if isinstance(v, _RF) else F.const(v)
