"""Actuator limits on top of any controller's laws: torque saturation, the sampled step's slew
limit, and anti-windup of the integral the law names (docs/robot.md
"Actuator limits").

The paper's laws assume unlimited torque.  A motor has a limit, and a law with an integral
(the ISS (6) of DNISMCO) winds up while the torque sits at it.  :func:`apply_limits` takes a
controller's ``LawExpressions`` (symbolic.assemble) and gives them back limited:

- the output is tau = sat(tau_cmd), clipped to [-L, L], L the ``torque_limit`` block of p; a
  NaN command stays NaN (the step's output check refuses it) instead of becoming a full torque
  as C's fmin/fmax would make it;
- with a ``torque_rate_limit`` R, the sampled step's output is also kept within
  tau(k-1) +- R Ts (the previous output is a history block ``tau_prev``, 0 at the start: the
  drive starts from no torque); the continuous-time laws have no previous sample, so there
  the rate is only reported (metrics);
- abs(tau_i) <= L_i holds for every output of the sampled step, whatever its history (docs/reliability.md
  "The torque limit is an invariant"): the previous output is first clipped into the limit in
  force (a ``tau_prev`` out of range, written by a caller or left by a limit lowered at run
  time, moves the window, never the bound), and the saturation is the step's last operation;
  both are min/max of finite values, exact under any compiler flag;
- the integral named by the laws' ``windup`` moves by the scenario's anti-windup scheme
  (:mod:`symbolic.anti_windup`): clamping (the default: the integral stops where it would push
  further past the limit), back-calculation, d(int)/dt = e + g (tau_cmd - tau) / T_t with
  g = 1/(K2 k2) for (6), so the excess decays with the tracking time T_t (``aw_time``); or none;
- ``limited`` counts the entries the step limited (the C step's status bit).

Without limits nothing is added: the Functions and the generated C are the paper's.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import casadi as ca

from .anti_windup import ANTI_WINDUP, AntiWindup
from .controller import ParamVector, VectorLayout
from .declare import declarations
from .params import ActuatorParams, ScenarioParams

__all__ = ["ActuatorLimits", "apply_limits", "saturate", "slew"]


@dataclass(frozen=True)
class ActuatorLimits:
    """The limits a controller is built with: a scenario's :attr:`~symbolic.ScenarioParams.torque_limit`
    (given or the URDF's), its rate limit and anti-windup time.

    Attributes
    ----------
    torque_limit : tuple of float (n,)
        L_i [N m], > 0.
    torque_rate_limit : tuple of float (n,) or None
        R_i [N m/s], > 0; None: no slew limit.
    anti_windup : AntiWindup
        The scheme of the law's integral (:data:`~symbolic.anti_windup.ANTI_WINDUP`).
    aw_time : float
        Back-calculation tracking time T_t [s], > 0 (the scenario's, or 1/sqrt(k2)).
    """

    torque_limit: tuple[float, ...]
    torque_rate_limit: tuple[float, ...] | None
    anti_windup: AntiWindup
    aw_time: float

    @classmethod
    def of(cls, scenario: ScenarioParams) -> "ActuatorLimits | None":
        """The limits of ``scenario``; None when its torque is unlimited (the paper's case; a
        rate limit alone is refused by the caller's records: it needs a torque limit)."""
        limit = scenario.torque_limit
        if limit is None:
            return None
        act = scenario.actuators
        # sqrt(T_i T_d) of the ISS surface (6), T_i = k1/k2 and T_d = 1/k1 (the usual choice of
        # a PID's back-calculation time)
        aw_time = act.aw_time if act.aw_time is not None else 1.0 / math.sqrt(scenario.gains.k2)
        return cls(torque_limit=tuple(limit), torque_rate_limit=act.torque_rate_limit,
                   anti_windup=ANTI_WINDUP[act.anti_windup], aw_time=aw_time)

    def fields(self, windup: bool = True) -> tuple[str, ...]:
        """The ``ActuatorParams`` (symbolic.params) fields that become blocks of p, in order
        (``aw_time`` for a law with an integral (``windup``) under back-calculation)."""
        tracking = windup and self.anti_windup.tracking
        return (("torque_limit",) + (("torque_rate_limit",) if self.torque_rate_limit is not None else ())
                + (("aw_time",) if tracking else ()))

    def vector(self, n: int, windup: bool = True) -> ParamVector:
        """The runtime blocks of these limits (declared by ``ActuatorParams`` (symbolic.params))."""
        decl = dict(declarations(ActuatorParams))
        return ParamVector.of(n, *(((name, decl[name]), False) for name in self.fields(windup)))

    def values(self, windup: bool = True) -> list[float]:
        """The entries of :meth:`vector`, in its order."""
        out: list[float] = []
        for name in self.fields(windup):
            value = getattr(self, name)
            out += list(value) if isinstance(value, tuple) else [float(value)]
        return out


def saturate(tau: ca.SX, limit: ca.SX) -> ca.SX:
    """tau clipped to [-L, L], entrywise [N m]; NaN stays NaN.

    As comparisons (``tau > L``: L, ``tau < -L``: -L, else tau), not C99's fmin/fmax, which
    return the other operand for a NaN: a NaN command would leave the step as a full torque,
    past the output's finiteness check."""
    return _clip(tau, -limit, limit)


def slew(tau: ca.SX, previous: ca.SX, rate: ca.SX, Ts: ca.SX) -> ca.SX:
    """tau kept within previous +- rate Ts, entrywise [N m]; NaN stays NaN (as :func:`saturate`)."""
    return _clip(tau, previous - rate * Ts, previous + rate * Ts)


def _clip(x: ca.SX, lo: ca.SX, hi: ca.SX) -> ca.SX:
    """x clipped to [lo, hi] by comparisons, so that a NaN x stays NaN (lo <= hi)."""
    return ca.if_else(x > hi, hi, ca.if_else(x < lo, lo, x))


def _count_changed(before: ca.SX, after: ca.SX) -> ca.SX:
    """How many entries a limit changed (a scalar, 0 when none did)."""
    return ca.sum1(ca.if_else(before != after, 1, 0))


def apply_limits(laws, limits: ActuatorLimits, pvec: ParamVector, defaults: tuple[float, ...],
                 history: VectorLayout, n: int):
    """``laws`` (a ``LawExpressions`` (symbolic.assemble)) under ``limits``.

    Returns
    -------
    (laws, pvec, defaults, history)
        The limited laws over P = [P; limit blocks], the parameter vector and its defaults
        with the blocks of :meth:`ActuatorLimits.vector` appended, and the history with
        ``tau_prev`` (n) appended when there is a rate limit.
    """
    windup = laws.windup is not None
    extra = limits.vector(n, windup)
    P_lim = ca.SX.sym("p_act", extra.layout.size)
    blocks = extra.layout.split(P_lim)
    L = blocks["torque_limit"]
    Tt = blocks.get("aw_time", ca.SX(1))      # used by back-calculation only
    Ts = pvec.layout.split(laws.P)["Ts"]
    P = ca.vertcat(laws.P, P_lim)
    nx = laws.xi.numel()

    # continuous time: saturation, and the windup bleed of the named integral
    tau = saturate(laws.tau, L)
    dxi = laws.dxi
    scheme = limits.anti_windup
    if windup:
        block, gain = laws.windup
        dxi = ca.vertcat(dxi)         # a copy: the block is replaced
        dxi[block] = scheme.drift(laws.dxi[block], laws.tau - tau, gain, Tt)

    # the sample: the same laws on xs[:nx], then the slew limit from the previous output
    xs, xs_next = laws.xs, laws.xs_next
    tau_cmd_s = ca.substitute(laws.tau, laws.xi, xs[:nx])
    tau_s = saturate(tau_cmd_s, L)
    if limits.torque_rate_limit is not None:
        prev = ca.SX.sym("tau_prev", n)
        xs = ca.vertcat(xs, prev)
        # the window from the previous output as the drive could have given it; the last
        # saturation makes the bound the step's final operation (module docstring)
        tau_s = saturate(slew(tau_s, saturate(prev, L), blocks["torque_rate_limit"], Ts), L)
        history = VectorLayout(blocks=history.blocks + (("tau_prev", n),))
    if windup:
        block, gain = laws.windup
        old = laws.xs[block]
        xs_next = ca.vertcat(xs_next)
        xs_next[block] = old + scheme.increment(laws.xs_next[block] - old, tau_cmd_s - tau_s,
                                                ca.substitute(gain, laws.xi, xs[:nx]), Tt, Ts)
    if limits.torque_rate_limit is not None:
        xs_next = ca.vertcat(xs_next, tau_s)
    pvec = ParamVector(layout=VectorLayout(blocks=pvec.layout.blocks + extra.layout.blocks),
                       docs=pvec.docs + extra.docs, decls=pvec.decls + extra.decls)
    laws = dataclasses.replace(laws, P=P, tau=tau, dxi=dxi, xs=xs, xs_next=xs_next, tau_sample=tau_s,
                               limited=_count_changed(tau_cmd_s, tau_s), windup=None)
    return laws, pvec, tuple(defaults) + tuple(limits.values(windup)), history
