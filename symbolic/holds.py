"""The input models (holds) of the DNISMCO family's sampled-data update: how the DO input and
q_md are taken to move between two controller samples (FOH, ZOH).  The observers' sample
updates take a hold, so this module comes before them and :mod:`symbolic.sampled_update` in the
file order of docs/layout.md."""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import casadi as ca

from . import blocks as B
from .errors import ParameterError

__all__ = ["Hold", "HOLDS", "hold_model"]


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
