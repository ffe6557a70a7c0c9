"""The application's exception types, in one place: why a run stopped before its horizon
(the simulators' errors), an unusable ``--out`` folder, a bad scenario file; and the hint a
divergence message carries."""

from __future__ import annotations

from symbolic import ParameterError

__all__ = ["SimulationError", "ConstraintViolation", "Divergence", "OutputError", "ScenarioFileError",
           "divergence_hint"]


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


class OutputError(ParameterError):
    """``--out`` cannot hold a run (a file in its place, no permission): checked before computing."""


class ScenarioFileError(ParameterError):
    """A scenario or parameter file cannot be read: names the file, the key and what was expected."""


#: What a user can try when a run diverges (the paper's gains do not fit every plant).
_DIVERGENCE_HINT = ("; the gains may not fit this plant: let fjrm-cg tune --scenario FILE choose them by "
                    "simulation, lower them (K1, K2, Ko, Gamma; docs/robot.md \"Gains for your arm\"), or let "
                    "fjrm-cg verify --design search a set")


def divergence_hint(kind: str) -> str:
    """The hint appended to the message of a run that stopped with ``kind`` ("" but for a divergence
    or a broken output constraint: both what gains that do not fit the plant do)."""
    return _DIVERGENCE_HINT if kind in ("non-finite", "constraint") else ""
