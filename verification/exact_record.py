"""The exact record of an identity (issue 33): the randomized identity test of
:mod:`verification.exact` at the run's random rational points, and, where the residual is small
enough, the symbolic reduction of :mod:`verification.polynomial`, which is a proof."""

from __future__ import annotations

import math
from typing import Sequence

import casadi as ca

from .checks import CheckResult
from .exact import (EXACT_POINTS, EXACT_SEED, PROOF_MAX_DEGREE, ExactOutcome, NotAlgebraic, exact_method,
                    exact_residual)
from .polynomial import TooLarge, symbolic_residual

__all__ = ["PROVEN", "exact_check", "is_proven"]

#: The method prefix of an exact record whose identity was proven by the symbolic reduction.
PROVEN = "proof"


def exact_check(name: str, equation: str, f: ca.Function, *, residual_outputs: Sequence[int] = (0,),
                scale_outputs: Sequence[int] = (), points: int = EXACT_POINTS, seed: int = EXACT_SEED,
                prove: bool = True) -> CheckResult:
    """The exact record of an identity whose residual is output ``residual_outputs`` of ``f``.

    ``residual`` is the worst exact relative residual with the doubles as they are (0.0: exactly
    zero).  A nonzero residual is evaluated again with the constants read as decimals
    (``constants="decimal"``) and the method says whether that is zero (the sides use
    differently rounded constants: the record passes, the residual stays the finding) or not
    (the record fails).  A :class:`NotAlgebraic` graph gives a record whose
    method starts with :data:`REFUSED` and names the operation (residual NaN; the sampled check
    stands).  With ``prove``, a residual of degree bound up to :data:`PROOF_MAX_DEGREE` is also
    reduced symbolically: the method then starts with :data:`PROVEN` and says with which
    constants the residual is the zero rational function, or why the reduction did not finish."""
    kw = dict(residual_outputs=residual_outputs, scale_outputs=scale_outputs, points=points, seed=seed)
    try:
        o = exact_residual(f, **kw)
    except NotAlgebraic as exc:
        return CheckResult(name=name, equation=equation, method=f"{exc}; the sampled check stands",
                           residual=math.nan, tolerance=0.0, passed=True)
    method = exact_method(o, points=points, seed=seed)
    d = o
    if not o.zero:
        d = exact_residual(f, **kw, constants="decimal")
        method += ("; NOT zero with the doubles as they are; exactly zero with the constants read as the decimals "
                   "they round (so: differently rounded constants)" if d.zero else
                   f"; NOT zero, also with the constants read as decimals (relative {d.relative:.1e})")
    refuted = False
    if prove:
        text, refuted = _proof(f, residual_outputs, o, d)
        method = text + method
    return CheckResult(name=name, equation=equation, method=method, residual=o.relative, tolerance=0.0,
                       passed=(o.zero or d.zero) and not refuted)


def _proof(f: ca.Function, residual_outputs: Sequence[int], o: ExactOutcome, d: ExactOutcome) -> tuple[str, bool]:
    """The symbolic reduction's verdict, as the method's first words, and whether it refutes
    a randomized zero (the points then fell on the residual's zeros by chance)."""
    if not (o.zero or d.zero):
        return "", False
    if o.degree > PROOF_MAX_DEGREE:
        return (f"randomized only (degree bound {o.degree} > {PROOF_MAX_DEGREE}: too large for the symbolic "
                "reduction); "), False
    try:
        for constants, zero in (("double", o.zero), ("decimal", d.zero)):
            if not zero:
                continue
            r = symbolic_residual(f, residual_outputs=residual_outputs, constants=constants)
            if r.zero:
                how = "with the doubles as they are" if constants == "double" else "with the constants read as decimals"
                return (f"{PROVEN}: the residual is the zero rational function {how} (symbolic reduction in "
                        f"Q(x, u), {r.patterns} sign pattern{'s' if r.patterns > 1 else ''}, largest polynomial "
                        f"{r.max_terms} terms); "), False
            return (f"REFUTED: NOT the zero rational function {('with the doubles' if constants == 'double' else 'with the decimals')} "
                    "(symbolic reduction), though zero at the random points; "), True
    except TooLarge as exc:
        return f"randomized only ({exc}: too large for the symbolic reduction); ", False
    return "", False


def is_proven(r: CheckResult) -> bool:
    """An exact record whose identity the symbolic reduction proved."""
    return r.method.startswith(PROVEN)
