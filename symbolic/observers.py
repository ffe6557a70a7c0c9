"""Disturbance observers of the DNISMCO family, as strategy objects: the paper's DO (46)-(48),
none (NNC), and NN-TSMD's terminal sliding-mode observer.  Each owns its state blocks, its
runtime parameters, its estimate, its sample update and its initial state."""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
import casadi as ca

from . import blocks as B
from .holds import Hold
from .params import TsmdoGains

__all__ = ["ObserverOutput", "Observer", "OBSERVERS"]


@dataclass(frozen=True)
class ObserverOutput:
    """What an observer contributes to the laws."""

    Delta_hat: ca.SX        # disturbance estimate (n,), input of (48)
    dxi: tuple              # derivatives of its state blocks
    do_input: ca.SX         # the input c of its linear part dp = -Ko p + c (zeros if none)


class Observer:
    """A disturbance-estimation strategy of the DNISMCO family: it owns its state blocks,
    its runtime parameters, its estimate, its sample update and its initial state."""

    name = "observer"
    #: Record of its own runtime parameters (None: none beyond DnismcoGains).
    gains: type | None = None

    def state_blocks(self, n: int) -> tuple[tuple[str, int], ...]:
        return ()

    def history_blocks(self, n: int) -> tuple[tuple[str, int], ...]:
        """What the sampled-data update remembers of the previous sample."""
        return ()

    def estimate(self, x: dict, dq: ca.SX, g, nominal_accel: ca.SX) -> ObserverOutput:
        raise NotImplementedError

    def sample_update(self, x: dict, h: dict, g, obs: ObserverOutput, hold: Hold,
                      Ts: ca.SX) -> list:
        return []

    def history(self, obs: ObserverOutput) -> list:
        return []

    def initial_state(self, dq0: ca.SX, g) -> list:
        return []


class _DisturbanceObserver(Observer):
    """The paper's DO (46)-(48)."""

    name = "do"

    def state_blocks(self, n):
        return (("p", n),)

    def history_blocks(self, n):
        return (("do_input_prev", n),)

    def estimate(self, x, dq, g, nominal_accel):
        Ko = B.column(g.Ko)
        Delta_hat = B.do_estimate(x["p"], dq, g.Ko)                 # (46)
        dp = B.do_state_derivative(Delta_hat, nominal_accel, g.Ko)  # (47)
        return ObserverOutput(Delta_hat=Delta_hat, dxi=(dp,),
                              do_input=-Ko * (nominal_accel + Ko * dq))   # dp = -Ko p + do_input

    def sample_update(self, x, h, g, obs, hold, Ts):
        return [hold.do_state(x["p"], B.column(g.Ko), obs.do_input, h["do_input_prev"], Ts)]

    def history(self, obs):
        return [obs.do_input]

    def initial_state(self, dq0, g):
        return [B.do_initial_state(dq0, g.Ko)]      # p(0) = -Ko dq(0): Delta_hat(0) = 0


class _NoObserver(Observer):
    """NNC: no disturbance estimate."""

    name = "none"

    def estimate(self, x, dq, g, nominal_accel):
        n = dq.numel()
        return ObserverOutput(Delta_hat=ca.SX.zeros(n), dxi=(), do_input=ca.SX.zeros(n))


class _TerminalSlidingModeObserver(Observer):
    """NN-TSMD's observer (docs/study.md "The baselines", ref [22]):

        d zeta/dt = nominal accel + nu, z = dq - zeta, s_o = z + beta int sig^(p/q)(z),
        nu = beta sig^(p/q)(z) + (l_d + eta_o) sign(s_o), Delta_hat = nu.

    Not stiff but discontinuous: its sample update is explicit Euler."""

    name = "tsmdo"
    gains = TsmdoGains

    def state_blocks(self, n):
        return (("zeta_o", n), ("int_sig", n))

    def estimate(self, x, dq, g, nominal_accel):
        z = dq - x["zeta_o"]
        sig_z = ca.sign(z) * ca.fabs(z) ** g.power_o
        s_o = z + g.beta_o * x["int_sig"]
        Delta_hat = g.beta_o * sig_z + g.switch_o * ca.sign(s_o)
        return ObserverOutput(Delta_hat=Delta_hat, dxi=(nominal_accel + Delta_hat, sig_z),
                              do_input=ca.SX.zeros(dq.numel()))

    def sample_update(self, x, h, g, obs, hold, Ts):
        return [x["zeta_o"] + Ts * obs.dxi[0], x["int_sig"] + Ts * obs.dxi[1]]

    def initial_state(self, dq0, g):
        return [dq0, ca.SX.zeros(dq0.numel())]      # zeta(0) = dq(0), int sig(0) = 0


#: The observers of the family, by name.
OBSERVERS = MappingProxyType({o.name: o for o in (_DisturbanceObserver(), _NoObserver(),
                                                   _TerminalSlidingModeObserver())})
