"""The result record of every check."""

from __future__ import annotations

from dataclasses import asdict, dataclass

__all__ = ["CheckResult"]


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
