"""Full-state feedback around the inverse-dynamics feedforward (De Luca, "Feedforward/feedback
laws for the control of flexible robots", ICRA 2000; Spong, "Modeling and control of elastic
joint robots", 1987): the tracking controller a real-arm user would pick instead of DNISMCO
(docs/robot.md "What you would pick instead"), not one of the paper's baselines.

The feedforward is the reference's exact motor torque through the nominal flexible-joint model
(1)-(2), the one the task check states (docs/robot.md "Does your arm fit?"):

    tau_link = M_no(q_d) ddq_d + C_no(q_d, dq_d) dq_d + G_no(q_d)     (1) along q_d
    qm_d     = q_d + K^-1 tau_link,     dqm_d, ddqm_d its time derivatives (chain rule)
    tau_ff   = Jm ddqm_d + tau_link                                    (2) along qm_d

and the feedback, per joint, is linear in the four errors e = q - q_d, de, em = qm - qm_d, dem,
with gains that place the poles of the joint's linearised two-mass loop (link inertia
Ml = M_no,ii(q_d), K, Jm; M_ii scheduled along the reference) at the roots of
(s^2 + 2 zeta wn s + wn^2)^2 = s^4 + c3 s^3 + c2 s^2 + c1 s + c0, wn = wn_ratio Omega with
Omega = sqrt(K (1/Jm + 1/Ml)) the joint's own resonance (so that one ratio serves an arm whose
joints' resonances differ tenfold: a common wn far below a joint's resonance asks a large
negative motor gain k3 of it, which the torque limit then cannot give):

    k4 = Jm c3,   k3 = Jm c2 - K (Jm + Ml)/Ml,   k2 = c1 Jm Ml/K - k4,   k1 = c0 Jm Ml/K - k3
    tau = tau_ff - k1 e - k2 de - k3 em - k4 dem + z,      dz/dt = -wi k0 e,   k0 = k1 + k3

(the loop's characteristic polynomial is Jm Ml/K s^4 + k4 Ml/K s^3 + (Jm + Ml + k3 Ml/K) s^2
+ (k2 + k4) s + k1 + k3; k0 is its static gain from e, so wi [1/s] is the integral's rate;
:class:`~symbolic.params.StateFeedbackGains`).  The feedforward needs q_d's first four
derivatives: a compiled reference has them (CasADi's derivatives of its sines), a runtime one
gives three (the C module's inputs q_d, dq_d, ddq_d) and its jerk and snap are taken as 0, which
the feedback then corrects (docs/robot.md).  The integral torque z [N m] is the state, held by
the anti-windup of :mod:`symbolic.actuators` under a torque limit (d tau / d z = 1); the
assembly and the sampled-data update (Adams-Bashforth 2 of the first-order-held e) are
:mod:`symbolic.integral_law`'s, shared with the motor PD.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .actuators import ActuatorLimits
from .controller import Controller
from .family import DEFAULT_TS
from .integral_law import build_integral_law
from .params import PlantParams, ReferenceParams, StateFeedbackGains
from .plant import split_state
from .signals import JET_ORDER, ReferenceSource

__all__ = ["build_state_feedback", "FSF_SIGNALS", "pole_placement_gains", "mass_diagonal", "resonances"]

FSF_SIGNALS = ("qd", "dqd", "e", "de", "qmd", "dqmd", "em", "dem", "tau_ff", "z", "tau")


def pole_placement_gains(wn, zeta, Ml, K, Jm):
    """(k1, k2, k3, k4) of the module docstring: the two-mass loop's poles at the roots of
    (s^2 + 2 zeta wn s + wn^2)^2, for link inertia ``Ml`` [kg m^2], stiffness ``K`` [N m/rad]
    and rotor inertia ``Jm`` [kg m^2] (numbers or CasADi expressions, elementwise)."""
    c3 = 4 * zeta * wn
    c2 = 2 * wn ** 2 + 4 * zeta ** 2 * wn ** 2
    c1 = 4 * zeta * wn ** 3
    c0 = wn ** 4
    k4 = Jm * c3
    k3 = Jm * c2 - K * (Jm + Ml) / Ml
    k2 = c1 * Jm * Ml / K - k4
    k1 = c0 * Jm * Ml / K - k3
    return k1, k2, k3, k4


def mass_diagonal(nominal, q) -> np.ndarray:
    """diag M(q) of the plant record ``nominal``'s link model at ``q`` (n,) [rad]: each link's
    own inertia M_ii [kg m^2 or kg], (n,)."""
    qs = ca.SX.sym("q", nominal.n)
    M = ca.Function("fjrm_mass_matrix", [qs], [nominal.links().mass_matrix(qs)])
    return np.diag(np.asarray(M(np.asarray(q, dtype=float)), dtype=float))


def resonances(nominal, q) -> tuple[float, ...]:
    """Each joint's two-mass resonance Omega_i = sqrt(K_i (1/Jm_i + 1/M_ii(q))) [rad/s] of the
    nominal plant at ``q`` (n,) [rad]."""
    Ml = mass_diagonal(nominal, q)
    K, Jm = np.asarray(nominal.stiffness, dtype=float), np.asarray(nominal.motor_inertias, dtype=float)
    return tuple(float(w) for w in np.sqrt(K * (1 / Jm + 1 / Ml)))


def _laws(g, nominal, reference: ReferenceSource, t: ca.SX, y: ca.SX, xi: ca.SX) -> dict[str, ca.SX]:
    """The law of the module docstring on the symbols: its signals by name, the integral's rate
    ``ki`` on the held e, the torque's terms (``split``)."""
    n = nominal.n
    q, dq, qm, dqm = split_state(y, n)
    K, Jm = nominal.stiffness, nominal.motor_inertias
    links = nominal.link_model
    # tau_link on jet symbols, differentiated along the jet (Q_k' = Q_{k+1}), then the reference's jet
    Q = [ca.SX.sym(f"Q{k}", n) for k in range(JET_ORDER + 1)]
    M = links.mass_matrix(Q[0])
    tau_link = ca.mtimes(M, Q[2]) + links.bias(Q[0], Q[1])                    # (1) along q_d
    wrt, along = ca.vertcat(*Q[:-1]), ca.vertcat(*Q[1:])
    d_tau = ca.jtimes(tau_link, wrt, along)
    dd_tau = ca.jtimes(d_tau, wrt, along)
    Ml = ca.diag(M)
    jet_exprs = ca.vertcat(tau_link, d_tau, dd_tau, Ml)
    jet = [ca.densify(v) for v in reference.jet(t, y, n)]     # a constant q_d's derivatives are structural zeros
    tau_l, dtau_l, ddtau_l, Ml = ca.vertsplit(ca.substitute(jet_exprs, ca.vertcat(*Q), ca.vertcat(*jet)), n)
    qd, dqd, ddqd = jet[0], jet[1], jet[2]
    qmd = qd + tau_l / K
    dqmd = dqd + dtau_l / K
    ddqmd = ddqd + ddtau_l / K
    tau_ff = Jm * ddqmd + tau_l                                                # (2) along qm_d
    wn = g.wn_ratio * ca.sqrt(K * (1 / Jm + 1 / Ml))
    k1, k2, k3, k4 = pole_placement_gains(wn, g.zeta, Ml, K, Jm)
    e, de, em, dem = q - qd, dq - dqd, qm - qmd, dqm - dqmd
    feedback = -(k1 * e + k2 * de + k3 * em + k4 * dem)
    z = xi
    return {"qd": qd, "dqd": dqd, "e": e, "de": de, "qmd": qmd, "dqmd": dqmd, "em": em, "dem": dem,
            "tau_ff": tau_ff, "z": z, "tau": tau_ff + feedback + z, "ki": -g.wi * (k1 + k3),    # dz/dt = -wi k0 e
            "split": {"feedforward": tau_ff, "feedback": feedback, "integral": z}}


def build_state_feedback(nominal: PlantParams, gains: StateFeedbackGains, reference: ReferenceParams | ReferenceSource,
                         *, ka: tuple[float, ...], Ts: float = DEFAULT_TS,
                         limits: ActuatorLimits | None = None) -> Controller:
    """The full-state feedback around the inverse-dynamics feedforward behind the common
    interface (module docstring).

    ``ka`` [rad] is the output bound of the guard only (the law has no barrier); ``limits``
    saturates its torque with the anti-windup of z; a :class:`~symbolic.signals.RuntimeReference`
    makes q_d, dq_d, ddq_d measurement inputs (jerk and snap then 0)."""
    return build_integral_law("fsf", _laws, held="e", signals=FSF_SIGNALS, nominal=nominal, gains=gains,
                              reference=reference, ka=ka, Ts=Ts, limits=limits)
