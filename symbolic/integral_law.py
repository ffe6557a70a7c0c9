"""The assembly of a law whose only state is one integral torque z per joint, dz/dt = ki x with
x an error it holds first-order between samples: the real-arm baselines' (the motor-side PD of
:mod:`symbolic.motor_pd`, the state feedback of :mod:`symbolic.state_feedback`).

Its sampled-data update integrates z by the second-order Adams-Bashforth rule from x at this
sample and the previous one (kept as the history ``<held>_prev``); z starts at 0 and the
previous x is the first one (the hold starts flat).  Its guard is the output bound ``|e_i| < ka_i``
(the laws have no barrier), and a torque limit holds z by the anti-windup of
:mod:`symbolic.actuators` (d tau / d z = 1).
"""

from __future__ import annotations

from typing import Callable, Mapping

import casadi as ca

from . import blocks as B
from .actuators import ActuatorLimits
from .assemble import (LawExpressions, assemble_controller, baseline_defaults, baseline_param_vector, checked_inputs,
                       unpack_params)
from .controller import Controller, VectorLayout
from .signals import ReferenceSource

__all__ = ["IntegralLaw", "build_integral_law"]

#: ``laws(g, plant, reference, t, y, xi) -> signals``: the law on the symbols, its signals by
#: name with at least ``tau``, ``z``, ``e`` (the link error of the guard), ``ki`` and the held
#: error named by the builder's ``held``, and ``split`` (the torque's terms).
IntegralLaw = Callable[..., dict]


def build_integral_law(name: str, laws: IntegralLaw, *, held: str, signals: tuple[str, ...], nominal, gains,
                       reference, ka: tuple[float, ...], Ts: float, limits: ActuatorLimits | None) -> Controller:
    """The controller ``name`` (C prefix ``fjrm_<name>``) of ``laws`` behind the common interface
    (module docstring); its runtime parameters are ``symbolic.assemble.baseline_param_vector``
    of ``gains``'s type, ``gains`` and ``nominal`` give their defaults."""
    n = nominal.n
    reference: ReferenceSource = checked_inputs(f"build_{name}", n, reference, ka, Ts)
    layout = VectorLayout(blocks=(("z", n),))
    history = VectorLayout(blocks=((f"{held}_prev", n),))
    pvec = baseline_param_vector(n, type(gains), type(nominal))
    t, y = ca.SX.sym("t"), ca.SX.sym("y", 4 * n + reference.extra(n))
    xi = ca.SX.sym("xi", layout.size)
    P = ca.SX.sym("p", pvec.layout.size)
    g, plant, Ts_sym = unpack_params(pvec, P, n, nominal)
    sig = laws(g, plant, reference, t, y, xi)

    xs = ca.SX.sym("xs", layout.size + history.size)
    ls = laws(g, plant, reference, t, y, xs[:layout.size])
    prev = history.split(xs[layout.size:])[f"{held}_prev"]
    # z one sample later: Adams-Bashforth 2 of dz/dt = ki x, x first-order held
    z_next = ls["z"] + Ts_sym * ls["ki"] * (1.5 * ls[held] - 0.5 * prev)
    xs_next = ca.vertcat(z_next, ls[held])

    def init(f: Mapping[str, ca.Function], t0: ca.SX, y0: ca.SX) -> tuple[ca.SX, ca.SX]:
        xi0 = ca.SX.zeros(layout.size)
        return xi0, ca.vertcat(xi0, laws(g, plant, reference, t0, y0, xi0)[held])

    expressions = LawExpressions(t=t, y=y, xi=xi, P=P, tau=sig["tau"], dxi=sig["ki"] * sig[held],
                                 guard=B.column(g.ka) ** 2 - sig["e"] ** 2, signals={k: sig[k] for k in signals},
                                 xs=xs, xs_next=xs_next, windup=(layout.slice("z"), ca.SX(-1)), split=sig["split"])
    return assemble_controller(name=name, n=n, layout=layout, history=history, pvec=pvec,
                               defaults=baseline_defaults(gains, ka, Ts, nominal),
                               hold="foh", laws=expressions, init=init, limits=limits)
