"""The motor-side PD with gravity compensation (Tomei, "A simple PD controller for robots with
elastic joints", IEEE TAC 36(10), 1991), the controller a real-arm user would pick instead of
DNISMCO (docs/robot.md "What you would pick instead"): not one of the paper's baselines.

Per joint (K, Jm diagonal; G_no the nominal model's gravity torque):

    qm_d  = q_d + K^-1 G_no(q_d)                      (the static deflection the springs need)
    dqm_d = dq_d + K^-1 (dG_no/dq)(q_d) dq_d
    tau   = G_no(q_d) + kp (qm_d - qm) + kd (dqm_d - dqm) + z,     dz/dt = ki (qm_d - qm)

with kp = Jm wn^2, kd = 2 zeta Jm wn, ki = kp wi (:class:`~symbolic.params.MotorPdGains`);
wi = 0 is Tomei's PD (z stays 0), for which Tomei proves global asymptotic stability of a
constant q_d when kp exceeds the gravity's stiffness.  It reads q only through q_d (the
reference): the motor side alone is fed back.  The integral torque z [N m] is the state (one
entry per joint, so that the generated C has a state), and the anti-windup of
:mod:`symbolic.actuators` holds it under a torque limit (d tau / d z = 1).

The assembly, its sampled-data update (Adams-Bashforth 2 of the first-order-held e_qm) and its
guard are :mod:`symbolic.integral_law`'s, shared with the state feedback.
"""

from __future__ import annotations

import casadi as ca

from .actuators import ActuatorLimits
from .controller import Controller
from .family import DEFAULT_TS
from .integral_law import build_integral_law
from .params import MotorPdGains, PlantParams, ReferenceParams
from .plant import split_state
from .signals import ReferenceSource

__all__ = ["build_motor_pd", "MOTOR_PD_SIGNALS"]

MOTOR_PD_SIGNALS = ("qd", "dqd", "e", "de", "qmd", "dqmd", "e_qm", "z", "tau")


def _laws(g, nominal, reference: ReferenceSource, t: ca.SX, y: ca.SX, xi: ca.SX) -> dict[str, ca.SX]:
    """The law of the module docstring on the symbols: its signals by name, the integral's rate
    ``ki`` on the held e_qm, the torque's terms (``split``)."""
    n = nominal.n
    q, dq, qm, dqm = split_state(y, n)
    qd, dqd, _ = reference.at(t, y, n)
    K, Jm = nominal.stiffness, nominal.motor_inertias
    # G_no and its Jacobian at the reference: built on a symbol, then at q_d
    qs = ca.SX.sym("q_grav", n)
    G_s = nominal.link_model.gravity_torque(qs)
    G_d = ca.substitute(G_s, qs, qd)
    dG_d = ca.mtimes(ca.substitute(ca.jacobian(G_s, qs), qs, qd), dqd)
    qmd = qd + G_d / K
    dqmd = dqd + dG_d / K
    kp = Jm * g.wn ** 2
    kd = 2 * g.zeta * Jm * g.wn
    z = xi
    e_qm = qmd - qm
    tau = G_d + kp * e_qm + kd * (dqmd - dqm) + z
    return {"qd": qd, "dqd": dqd, "e": q - qd, "de": dq - dqd, "qmd": qmd, "dqmd": dqmd, "e_qm": e_qm, "z": z,
            "tau": tau, "ki": kp * g.wi,
            "split": {"feedforward": G_d, "feedback": kp * e_qm + kd * (dqmd - dqm), "integral": z}}


def build_motor_pd(nominal: PlantParams, gains: MotorPdGains, reference: ReferenceParams | ReferenceSource, *,
                   ka: tuple[float, ...], Ts: float = DEFAULT_TS, limits: ActuatorLimits | None = None) -> Controller:
    """The motor-side PD with gravity compensation behind the common interface (module docstring).

    ``ka`` [rad] is the output bound of the guard only (the law has no barrier); ``limits``
    saturates its torque with the anti-windup of z; a :class:`~symbolic.signals.RuntimeReference`
    makes q_d, dq_d, ddq_d measurement inputs."""
    return build_integral_law("motor_pd", _laws, held="e_qm", signals=MOTOR_PD_SIGNALS, nominal=nominal, gains=gains,
                              reference=reference, ka=ka, Ts=Ts, limits=limits)
