"""Reference trajectory and external disturbance as CasADi Functions of time."""

from __future__ import annotations

import casadi as ca

from .params import DisturbanceParams, ReferenceParams, SinusoidTerm

__all__ = ["build_reference", "build_disturbance", "build_disturbance_uncertain", "disturbance_amplitudes"]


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


def disturbance_amplitudes(p: DisturbanceParams) -> tuple[float, ...]:
    """Every term's amplitude, joint by joint, in the order of :func:`build_disturbance_uncertain`."""
    return tuple(term.amplitude for terms in p.terms for term in terms)


def build_disturbance_uncertain(p: DisturbanceParams) -> ca.Function:
    """``fjrm_disturbance_u(t, amps) -> tau_d``: ``p``'s sinusoids with the amplitudes as a
    runtime input (one per term, :func:`disturbance_amplitudes` order)."""
    t = ca.SX.sym("t")
    amps = ca.SX.sym("amps", len(disturbance_amplitudes(p)))
    rows, k = [], 0
    for terms in p.terms:
        out = ca.SX(0)
        for term in terms:
            out = out + amps[k] * ca.sin(term.frequency * t + term.phase)
            k += 1
        rows.append(out)
    return ca.Function("fjrm_disturbance_u", [t, amps], [ca.vertcat(*rows)], ["t", "amps"], ["tau_d"])
