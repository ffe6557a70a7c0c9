"""The sampled-data update of the DNISMCO family: how the state advances by one controller
sample Ts when the measurement is known only at the samples, and the input models (holds)
of the DO and the filter cascade between samples."""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import casadi as ca

from . import blocks as B
from .declare import ParameterError
from .dnismco_laws import DnismcoLaws
from .family import Variant, dnismco_history_layout, dnismco_layout

__all__ = ["Hold", "HOLDS", "hold_model", "sample_update"]


@dataclass(frozen=True)
class Hold:
    """How the sampled-data update models the DO input and q_md between samples."""

    name: str
    doc: str

    def filters(self, x: dict, sig: dict, h: dict, g, Ts: ca.SX) -> tuple[ca.SX, ca.SX]:
        """(a, b) one sample later: the filter cascade (33)-(36)."""
        raise NotImplementedError

    def do_state(self, p: ca.SX, Ko: ca.SX, do_input: ca.SX, do_input_prev: ca.SX, Ts: ca.SX) -> ca.SX:
        """The DO state p (46)-(47) one sample later."""
        raise NotImplementedError


class _FirstOrderHold(Hold):
    def filters(self, x, sig, h, g, Ts):
        return B.filter_cascade_foh(x["a"], x["b"], sig["qmd"], h["qmd_prev"], g.zeta1, g.zeta2, Ts)

    def do_state(self, p, Ko, do_input, do_input_prev, Ts):
        return B.exponential_ab2(p, Ko, do_input, do_input_prev, Ts)


class _ZeroOrderHold(Hold):
    def filters(self, x, sig, h, g, Ts):
        return B.filter_cascade_zoh(x["a"], x["b"], sig["qmd"], g.zeta1, g.zeta2, Ts)

    def do_state(self, p, Ko, do_input, do_input_prev, Ts):
        return B.exponential_euler(p, Ko, do_input, Ts)


#: Input models of the sampled-data update, by name.
HOLDS = MappingProxyType({
    "foh": _FirstOrderHold("foh", "inputs extrapolated linearly from the last two samples (ETD2, exact FOH "
                                  "filter cascade)"),
    "zoh": _ZeroOrderHold("zoh", "inputs held over the sample (exponential Euler, exact ZOH filter cascade)"),
})


def hold_model(name: str) -> Hold:
    """The :class:`Hold` named ``name`` (``"foh"`` or ``"zoh"``), or ParameterError."""
    if name not in HOLDS:
        raise ParameterError(f"build_dnismco: hold = {name!r}: must be one of {', '.join(repr(k) for k in HOLDS)}")
    return HOLDS[name]


def sample_update(g, Ts: ca.SX, xi: ca.SX, hist: ca.SX, laws: DnismcoLaws, hold: Hold,
                   n: int) -> ca.SX:
    """[xi; history] one controller sample Ts later, the measurement known only at samples.

    Integrals: rectangle rule.  RBFNN weights: exponential Euler (their sigma-modification
    decay exact).  ``hold`` foh (default): the DO (46)-(47) by ETD2 and the filter cascade
    (33)-(36) exactly, both for inputs extrapolated linearly from the last two samples (the
    history block keeps qmd and the DO input of the previous sample).  zoh: the same blocks
    exactly for inputs held over the sample (exponential Euler); shown by the deployment
    study to lose stability at Ts = 1e-4 s.  Each observer advances by its own update.
    """
    v: Variant = g.variant
    x = dnismco_layout(n, g.nodes, v).split(xi)
    h = dnismco_history_layout(n, v).split(hist)
    sig = laws.sig
    a_next, b_next = hold.filters(x, sig, h, g, Ts)
    obs = v.observer.sample_update(x, h, g, laws.observer, hold, Ts)
    weights = [B.exponential_euler(x[name], lam, drive, Ts) for name, lam, drive in laws.drives]
    history = [sig["qmd"]] + v.observer.history(laws.observer)
    return ca.vertcat(x["int_e"] + Ts * sig["e"], x["int_em"] + Ts * sig["em"], *weights, *obs,
                      a_next, b_next, *history)
