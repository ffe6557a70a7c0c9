"""The anti-windup schemes of a limited controller's integral, as objects (``ANTI_WINDUP``):
how the integral a law names (its ``windup``: the block of xi and g, with d tau/d(integral) =
-1/g) moves while the torque is limited (:mod:`symbolic.actuators`; docs/robot.md "Actuator limits").

Each scheme changes the integral's drift d(integral)/dt (continuous time) and its increment
over one sample (the sampled step) given the excess tau_cmd - tau of the limit [N m].
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import casadi as ca

__all__ = ["AntiWindup", "ANTI_WINDUP", "ANTI_WINDUP_NAMES"]


@dataclass(frozen=True)
class AntiWindup:
    """No anti-windup: the integral integrates on, limited or not (the base of the schemes)."""

    name: str = "none"
    doc: str = "none: the integral integrates on while the torque is limited"
    #: Whether the scheme has a tracking time T_t (a runtime parameter ``aw_time``).
    tracking: bool = False

    def drift(self, drift: ca.SX, excess: ca.SX, gain: ca.SX, Tt: ca.SX) -> ca.SX:
        """d(integral)/dt under the limit, from the law's ``drift``, the ``excess`` tau_cmd - tau
        [N m], the law's ``gain`` g and the tracking time ``Tt`` [s]."""
        return drift

    def increment(self, increment: ca.SX, excess: ca.SX, gain: ca.SX, Tt: ca.SX, Ts: ca.SX) -> ca.SX:
        """The integral's change over one sample Ts [s] under the limit, from the law's ``increment``."""
        return increment


@dataclass(frozen=True)
class BackCalculation(AntiWindup):
    """d(integral)/dt = drift + g (tau_cmd - tau)/T_t: the excess decays with T_t (it moves tau_cmd
    back to the limit at the rate excess/T_t)."""

    name: str = "back-calculation"
    doc: str = "back-calculation: d(integral)/dt + g (tau_cmd - tau)/T_t"
    tracking: bool = True

    def drift(self, drift, excess, gain, Tt):
        return drift + gain * excess / Tt

    def increment(self, increment, excess, gain, Tt, Ts):
        return increment + Ts * gain * excess / Tt


@dataclass(frozen=True)
class Clamping(AntiWindup):
    """Conditional integration: while an entry is limited, its integral stops wherever
    integrating would drive tau_cmd further past the limit (drift g excess < 0), and runs on
    where it pulls back."""

    name: str = "clamping"
    doc: str = "clamping: the integral stops while integrating would push tau_cmd further past the limit"

    def drift(self, drift, excess, gain, Tt):
        return ca.if_else(drift * gain * excess < 0, 0, drift)

    def increment(self, increment, excess, gain, Tt, Ts):
        return ca.if_else(increment * gain * excess < 0, 0, increment)


#: The schemes by name (the ``anti_windup`` key of a scenario's [actuators]).
ANTI_WINDUP = MappingProxyType({s.name: s for s in (BackCalculation(), Clamping(), AntiWindup())})
#: Their names, in order (the declared choice of ``ActuatorParams.anti_windup``).
ANTI_WINDUP_NAMES = tuple(ANTI_WINDUP)
