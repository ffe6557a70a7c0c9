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

The sampled-data update integrates z by the second-order Adams-Bashforth rule from the error
at this sample and the previous one (the first-order hold of the error), kept as history.
"""

from __future__ import annotations

from typing import Mapping

import casadi as ca

from . import blocks as B
from .actuators import ActuatorLimits
from .assemble import LawExpressions, assemble_controller, checked_inputs, unpack_params
from .controller import Controller, ParamVector, VectorLayout
from .declare import declared, runtime_values
from .family import DEFAULT_TS
from .params import SAMPLE_TIME, DnismcoGains, MotorPdGains, PlantParams, ReferenceParams
from .plant import split_state
from .signals import ReferenceSource

__all__ = ["build_motor_pd", "motor_pd_layout", "motor_pd_param_vector", "MOTOR_PD_SIGNALS"]

MOTOR_PD_SIGNALS = ("qd", "dqd", "e", "de", "qmd", "dqmd", "e_qm", "z", "tau")


def motor_pd_layout(n: int) -> VectorLayout:
    """The state: the integral torque z (n) [N m]."""
    return VectorLayout(blocks=(("z", n),))


def motor_pd_history_layout(n: int) -> VectorLayout:
    """The sampled-data history: the motor position error of the previous sample (n) [rad]."""
    return VectorLayout(blocks=(("e_qm_prev", n),))


def motor_pd_param_vector(n: int, plant_type: type = PlantParams) -> ParamVector:
    """Runtime parameters: the gains (MotorPdGains), the output bound ka (the guard's, declared
    with the DNISMCO gains), Ts and the nominal plant's runtime fields."""
    return ParamVector.of(n, (MotorPdGains, False), (("ka", declared(DnismcoGains, "ka")), False),
                          (("Ts", SAMPLE_TIME), False), (plant_type, True))


def _laws(g, nominal, reference: ReferenceSource, t: ca.SX, y: ca.SX, xi: ca.SX) -> dict[str, ca.SX]:
    """The law of the module docstring on the symbols (its signals by name, and dz/dt)."""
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
    z = motor_pd_layout(n).split(xi)["z"]
    e_qm = qmd - qm
    tau = G_d + kp * e_qm + kd * (dqmd - dqm) + z
    return {"qd": qd, "dqd": dqd, "e": q - qd, "de": dq - dqd, "qmd": qmd, "dqmd": dqmd, "e_qm": e_qm, "z": z,
            "tau": tau, "dz": kp * g.wi * e_qm, "ki": kp * g.wi,
            "split": {"feedforward": G_d, "feedback": kp * e_qm + kd * (dqmd - dqm), "integral": z}}


def build_motor_pd(nominal: PlantParams, gains: MotorPdGains, reference: ReferenceParams | ReferenceSource, *,
                   ka: tuple[float, ...], Ts: float = DEFAULT_TS, limits: ActuatorLimits | None = None) -> Controller:
    """The motor-side PD with gravity compensation behind the common interface (module docstring).

    ``ka`` [rad] is the output bound of the guard only (the law has no barrier); ``limits``
    saturates its torque with the anti-windup of z; a :class:`~symbolic.signals.RuntimeReference`
    makes q_d, dq_d, ddq_d measurement inputs."""
    n = nominal.n
    reference = checked_inputs("build_motor_pd", n, reference, ka, Ts)
    layout, history = motor_pd_layout(n), motor_pd_history_layout(n)
    pvec = motor_pd_param_vector(n, type(nominal))
    t, y = ca.SX.sym("t"), ca.SX.sym("y", 4 * n + reference.extra(n))
    xi = ca.SX.sym("xi", layout.size)
    P = ca.SX.sym("p", pvec.layout.size)
    g, plant, Ts_sym = unpack_params(pvec, P, n, nominal)
    sig = _laws(g, plant, reference, t, y, xi)

    xs = ca.SX.sym("xs", layout.size + history.size)
    ls = _laws(g, plant, reference, t, y, xs[:layout.size])
    e_prev = history.split(xs[layout.size:])["e_qm_prev"]
    # z one sample later: Adams-Bashforth 2 of dz/dt = ki e_qm, e_qm first-order held
    z_next = ls["z"] + Ts_sym * ls["ki"] * (1.5 * ls["e_qm"] - 0.5 * e_prev)
    xs_next = ca.vertcat(z_next, ls["e_qm"])

    def init(f: Mapping[str, ca.Function], t0: ca.SX, y0: ca.SX) -> tuple[ca.SX, ca.SX]:
        # z(0) = 0; the previous error is the first one (the hold starts flat)
        xi0 = ca.SX.zeros(layout.size)
        return xi0, ca.vertcat(xi0, _laws(g, plant, reference, t0, y0, xi0)["e_qm"])

    ka_col = B.column(g.ka)
    expressions = LawExpressions(t=t, y=y, xi=xi, P=P, tau=sig["tau"], dxi=sig["dz"], guard=ka_col ** 2 - sig["e"] ** 2,
                                 signals={k: sig[k] for k in MOTOR_PD_SIGNALS}, xs=xs, xs_next=xs_next,
                                 windup=(layout.slice("z"), ca.SX(-1)), split=sig["split"])
    defaults = tuple(float(v) for v in runtime_values(gains) + list(ka) + [Ts] + runtime_values(nominal))
    return assemble_controller(name="motor_pd", n=n, layout=layout, history=history, pvec=pvec, defaults=defaults,
                               hold="foh", laws=expressions, init=init, limits=limits)
