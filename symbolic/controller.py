"""The one controller interface shared by simulation, code generation and verification.

A controller has an internal state xi and four named CasADi Functions:

- ``init(t0, y0) -> xi0``: initial internal state from the first measurement;
- ``output(t, y, xi) -> tau``: torque h(t, y, xi);
- ``dynamics(t, y, xi) -> dxi``: state derivative f(t, y, xi);
- ``signals(t, y, xi) -> (...)``: named internal signals (errors, surfaces, estimates)
  for plots and verification.

y = [q; dq; qm; dqm] (4n,) is the measured plant state.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

__all__ = ["Controller", "StateLayout", "build_zero_torque"]


@dataclass(frozen=True)
class StateLayout:
    """Ordered named blocks of the internal state xi: ((name, size), ...)."""

    blocks: tuple[tuple[str, int], ...]

    @property
    def size(self) -> int:
        return sum(size for _, size in self.blocks)

    def slice(self, name: str) -> slice:
        """The index range of block ``name`` in xi."""
        start = 0
        for block, size in self.blocks:
            if block == name:
                return slice(start, start + size)
            start += size
        known = ", ".join(b for b, _ in self.blocks)
        raise KeyError(f"state block {name!r} not in layout ({known})")

    def split(self, xi: ca.SX) -> dict[str, ca.SX]:
        """Split a state expression into its named blocks."""
        return {name: xi[self.slice(name)] for name, _ in self.blocks}


@dataclass(frozen=True)
class Controller:
    """A controller behind the common interface.

    Attributes
    ----------
    name : str
        Short name, e.g. ``"dnismco"``; Functions are named ``fjrm_<name>_<role>``.
    n : int
        Number of joints.
    layout : StateLayout
        Blocks of the internal state xi.
    init, output, dynamics, signals : casadi.Function
        See the module docstring.
    """

    name: str
    n: int
    layout: StateLayout
    init: ca.Function
    output: ca.Function
    dynamics: ca.Function
    signals: ca.Function

    @property
    def nx(self) -> int:
        """Size of the internal state xi."""
        return self.layout.size

    def functions(self) -> tuple[ca.Function, ...]:
        """The Functions to generate code for, in a fixed order."""
        return (self.init, self.output, self.dynamics, self.signals)


def build_zero_torque(n: int) -> Controller:
    """The open-loop "controller" tau = 0 with no internal state (for plant-only checks)."""
    t = ca.SX.sym("t")
    y = ca.SX.sym("y", 4 * n)
    xi = ca.SX.sym("xi", 0)
    zero = ca.SX.zeros(n)
    return Controller(
        name="zero", n=n, layout=StateLayout(blocks=()),
        init=ca.Function("fjrm_zero_init", [t, y], [ca.SX.zeros(0)], ["t0", "y0"], ["xi0"]),
        output=ca.Function("fjrm_zero_output", [t, y, xi], [zero], ["t", "y", "xi"], ["tau"]),
        dynamics=ca.Function("fjrm_zero_dynamics", [t, y, xi], [ca.SX.zeros(0)], ["t", "y", "xi"],
                             ["dxi"]),
        signals=ca.Function("fjrm_zero_signals", [t, y, xi], [zero], ["t", "y", "xi"], ["tau"]),
    )
