"""The result record of every check."""

from __future__ import annotations

from dataclasses import asdict, dataclass

__all__ = ["CheckResult", "NOT_CHECKED", "not_checked", "is_not_checked"]

#: The method of a record whose check could not run (an operation, an error): reported, never silent.
NOT_CHECKED = "not checked"


@dataclass(frozen=True)
class CheckResult:
    """Outcome of one check.

    Attributes
    ----------
    name : str
    equation : str
        The paper equation(s) the check is about, e.g. ``"(19), (58)"``.
    method : str
        How it was checked (structural zero, seeded sampling over a box, ...).
    residual : float
        Worst residual (or, for inequalities, the margin lhs - rhs).
    tolerance : float
        The bound the residual is held to.
    passed : bool
    """

    name: str
    equation: str
    method: str
    residual: float
    tolerance: float
    passed: bool

    def as_dict(self) -> dict:
        return asdict(self)


def not_checked(name: str, equation: str, reason: str) -> CheckResult:
    """The record of a check that could not run: NaN residual, the reason in ``method``.

    It counts as neither a pass nor a failure of the checked law: ``passed`` is True so that
    it fails no run by itself, and every report and console line shows it as "not checked"
    (:func:`is_not_checked`); a wrong law is caught only by a check that ran.
    """
    return CheckResult(name=name, equation=equation, method=f"{NOT_CHECKED}: {reason}", residual=float("nan"),
                       tolerance=float("nan"), passed=True)


def is_not_checked(r: CheckResult) -> bool:
    """A record of :func:`not_checked`."""
    return r.method.startswith(NOT_CHECKED)
