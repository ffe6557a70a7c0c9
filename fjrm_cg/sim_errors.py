"""Why a run stopped before its horizon: the errors of the simulators."""

from __future__ import annotations

__all__ = ["SimulationError", "ConstraintViolation", "Divergence"]


class SimulationError(RuntimeError):
    """A run stopped before its horizon; ``time`` [s] and ``joint`` (1-based) say where."""

    def __init__(self, message: str, *, time: float, joint: int | None, kind: str) -> None:
        super().__init__(message)
        self.time = time
        self.joint = joint
        self.kind = kind


class ConstraintViolation(SimulationError):
    """``|e_i|`` reached ka_i: the BLF law (21) is undefined from there on."""


class Divergence(SimulationError):
    """The closed-loop state or the torque became non-finite."""
