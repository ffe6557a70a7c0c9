"""Reference trajectory and external disturbance as CasADi Functions of time."""

from __future__ import annotations

import casadi as ca

from .params import DisturbanceParams, ReferenceParams, SinusoidTerm

__all__ = ["build_reference", "build_disturbance"]


def _sum_of_sines(t: ca.SX, terms: tuple[SinusoidTerm, ...]) -> ca.SX:
    out = ca.SX(0)
    for term in terms:
        out = out + term.amplitude * ca.sin(term.frequency * t + term.phase)
    return out


def build_reference(p: ReferenceParams) -> ca.Function:
    """``fjrm_reference(t) -> (qd, dqd, ddqd)``, each (n,) [rad, rad/s, rad/s^2].

    The desired trajectory of Assumption 1; its derivatives are CasADi Jacobians in t.
    """
    t = ca.SX.sym("t")
    qd = ca.vertcat(*[p.offsets[i] + _sum_of_sines(t, p.terms[i]) for i in range(p.n)])
    dqd = ca.jacobian(qd, t)
    ddqd = ca.jacobian(dqd, t)
    return ca.Function("fjrm_reference", [t], [qd, dqd, ddqd], ["t"], ["qd", "dqd", "ddqd"])


def build_disturbance(p: DisturbanceParams) -> ca.Function:
    """``fjrm_disturbance(t) -> tau_d`` (n,) [N m]: the TVED tau_d(t) of eq. (1)."""
    t = ca.SX.sym("t")
    tau_d = ca.vertcat(*[_sum_of_sines(t, p.terms[i]) for i in range(p.n)])
    return ca.Function("fjrm_disturbance", [t], [tau_d], ["t"], ["tau_d"])
