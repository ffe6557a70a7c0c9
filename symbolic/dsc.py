"""DSC baseline (comparison II): classical fourth-order backstepping with dynamic-surface
filters, ref [26] as reconstructed in docs/study.md "The baselines".

Errors and virtual controls (per joint; K, Jm diagonal; M_no the nominal inertia):

    z1 = q - q_d,                       a1 = dq_d - c1 z1                      (desired dq)
    z2 = dq - x2c,                      a2 = q + K^-1 (M_no (dx2c - c2 z2) + f_NN - z1)   (desired qm)
    z3 = qm - x3c,                      a3 = dx3c - c3 z3 - K z2               (desired dqm)
    z4 = dqm - x4c,                     tau = K (qm - q) + Jm (dx4c - c4 z4 - z3)

with the dynamic-surface filters tau_f dx_kc/dt + x_kc = a_{k-1}, x_kc(0) = a_{k-1}(0), whose
derivative (a_{k-1} - x_kc)/tau_f replaces the analytic one, and f_NN = W^T h([q; dq]) one
RBFNN per joint for the unknown link terms C dq + G + F - tau_d (ref [26] uses fuzzy
systems), updated by dW_i = -Gamma (h z2_i + eta W_i).

Internal state xi = [W (n*l); x2c; x3c; x4c]; the sampled-data state adds the previous
samples of a1, a2, a3 (FOH filter updates).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import casadi as ca

from . import blocks as B
from .actuators import ActuatorLimits
from .assemble import (LawExpressions, assemble_controller, baseline_defaults, baseline_param_vector, checked_inputs,
                       unpack_params)
from .controller import Controller, ParamVector, VectorLayout
from .family import DEFAULT_TS
from .params import DscGains, PlantParams, ReferenceParams
from .plant import split_state
from .signals import ReferenceSource

__all__ = ["build_dsc", "dsc_layout", "dsc_param_layout", "dsc_param_vector", "DSC_SIGNALS"]

DSC_SIGNALS = ("qd", "dqd", "e", "de", "z2", "z3", "z4", "alpha1", "alpha2", "alpha3", "f_NN", "tau")


def dsc_layout(n: int, nodes: int) -> VectorLayout:
    """DSC state blocks for n joints and ``nodes`` RBF nodes: W (n*l), x2c, x3c, x4c (n each)."""
    return VectorLayout(blocks=(("W", n * nodes), ("x2c", n), ("x3c", n), ("x4c", n)))


def dsc_history_layout(n: int) -> VectorLayout:
    return VectorLayout(blocks=(("a1_prev", n), ("a2_prev", n), ("a3_prev", n)))


def dsc_param_vector(n: int, gains_type: type = DscGains, plant_type: type = PlantParams) -> ParamVector:
    """Runtime parameters: the runtime fields of ``gains_type``, the output bound ka (declared
    with the DNISMCO gains, shared by every controller of a scenario), Ts, the nominal plant's
    runtime fields (``plant_type``: PlantParams or ArmParams): ``symbolic.assemble.baseline_param_vector``."""
    return baseline_param_vector(n, gains_type, plant_type)


def dsc_param_layout(n: int, gains_type: type = DscGains, plant_type: type = PlantParams) -> VectorLayout:
    """The blocks of :func:`dsc_param_vector`."""
    return dsc_param_vector(n, gains_type, plant_type).layout


@dataclass(frozen=True)
class _DscLaws:
    sig: dict[str, ca.SX]
    dxi: ca.SX
    guard: ca.SX
    alphas: tuple[ca.SX, ca.SX, ca.SX]
    w_decay: ca.SX
    w_input: ca.SX


def _dsc_laws(g, nominal, reference: ReferenceSource, t: ca.SX, y: ca.SX,
              xi: ca.SX) -> _DscLaws:
    n = nominal.n
    x = dsc_layout(n, g.nodes).split(xi)
    q, dq, qm, dqm = split_state(y, n)
    qd, dqd, _ = reference.at(t, y, n)
    K, Jm = nominal.stiffness, nominal.motor_inertias
    M_no = nominal.link_model.mass_matrix(q)
    h = B.rbf_basis_shared(ca.vertcat(q, dq), B.rbf_nodes(g.nodes, g.centre_span), g.b)
    f_NN = B.rbfnn_G_vector(x["W"], h, n)

    z1 = q - qd
    a1 = dqd - g.c1 * z1
    dx2c = B.first_order_filter_derivative(x["x2c"], a1, g.tau_f)
    z2 = dq - x["x2c"]
    a2 = q + (ca.mtimes(M_no, dx2c - g.c2 * z2) + f_NN - z1) / K
    dx3c = B.first_order_filter_derivative(x["x3c"], a2, g.tau_f)
    z3 = qm - x["x3c"]
    a3 = dx3c - g.c3 * z3 - K * z2
    dx4c = B.first_order_filter_derivative(x["x4c"], a3, g.tau_f)
    z4 = dqm - x["x4c"]
    tau = K * (qm - q) + Jm * (dx4c - g.c4 * z4 - z3)

    w_input = -g.gamma_S * B.rbfnn_G_drive(h, z2)
    w_decay = g.gamma_S * g.eta_S
    dW = w_input - w_decay * x["W"]
    sig = dict(qd=qd, dqd=dqd, e=z1, de=dq - dqd, z2=z2, z3=z3, z4=z4, alpha1=a1, alpha2=a2, alpha3=a3,
               f_NN=f_NN, tau=tau)
    ka = B.column(g.ka)
    return _DscLaws(sig=sig, dxi=ca.vertcat(dW, dx2c, dx3c, dx4c), guard=ka ** 2 - z1 ** 2,
                    alphas=(a1, a2, a3), w_decay=w_decay, w_input=w_input)


def build_dsc(nominal: PlantParams, gains: DscGains, reference: ReferenceParams | ReferenceSource, *,
              ka: tuple[float, ...], Ts: float = DEFAULT_TS, limits: ActuatorLimits | None = None) -> Controller:
    """The DSC baseline behind the common interface (see the module docstring).

    ``ka`` [rad] is only the output bound of the guard (the DSC law has no BLF); ``limits``
    saturates its torque (:mod:`symbolic.actuators`; DSC has no integral to wind up); a
    :class:`~symbolic.signals.RuntimeReference` makes q_d, dq_d, ddq_d measurement inputs.
    """
    n = nominal.n
    reference = checked_inputs("build_dsc", n, reference, ka, Ts)
    layout = dsc_layout(n, gains.nodes)
    history = dsc_history_layout(n)
    pvec = dsc_param_vector(n, type(gains), type(nominal))
    t, y = ca.SX.sym("t"), ca.SX.sym("y", 4 * n + reference.extra(n))
    xi = ca.SX.sym("xi", layout.size)
    P = ca.SX.sym("p", pvec.layout.size)
    g, plant, Ts_sym = unpack_params(pvec, P, n, nominal, nodes=gains.nodes,
                                     centre_span=gains.centre_span)
    laws = _dsc_laws(g, plant, reference, t, y, xi)

    xs = ca.SX.sym("xs", layout.size + history.size)
    ls = _dsc_laws(g, plant, reference, t, y, xs[:layout.size])
    xv = layout.split(xs[:layout.size])
    hv = history.split(xs[layout.size:])
    xs_next = ca.vertcat(
        B.exponential_euler(xv["W"], ls.w_decay, ls.w_input, Ts_sym),
        B.first_order_filter_foh(xv["x2c"], ls.alphas[0], hv["a1_prev"], g.tau_f, Ts_sym),
        B.first_order_filter_foh(xv["x3c"], ls.alphas[1], hv["a2_prev"], g.tau_f, Ts_sym),
        B.first_order_filter_foh(xv["x4c"], ls.alphas[2], hv["a3_prev"], g.tau_f, Ts_sym),
        *ls.alphas)

    def init(f: Mapping[str, ca.Function], t0: ca.SX, y0: ca.SX) -> tuple[ca.SX, ca.SX]:
        # x_kc(0) = a_{k-1}(0): each filter starts at its input (so its derivative estimate is 0).
        xi0 = ca.SX.zeros(layout.size)
        for k, block in enumerate(("x2c", "x3c", "x4c")):
            xi0[layout.slice(block)] = _dsc_laws(g, plant, reference, t0, y0, xi0).alphas[k]
        return xi0, ca.vertcat(xi0, *_dsc_laws(g, plant, reference, t0, y0, xi0).alphas)

    expressions = LawExpressions(t=t, y=y, xi=xi, P=P, tau=laws.sig["tau"], dxi=laws.dxi, guard=laws.guard,
                                 signals={k: laws.sig[k] for k in DSC_SIGNALS}, xs=xs, xs_next=xs_next,
                                 limits=(B.rbf_recurrence_limit(2 * n, gains.nodes, gains.centre_span, gains.b, g.b,
                                                                "DscGains"),))
    defaults = baseline_defaults(gains, ka, Ts, nominal)
    return assemble_controller(name="dsc", n=n, layout=layout, history=history, pvec=pvec, defaults=defaults,
                               hold="foh", laws=expressions, init=init, limits=limits)
