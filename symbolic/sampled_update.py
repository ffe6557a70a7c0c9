"""The sampled-data update of the DNISMCO family: how the state advances by one controller
sample Ts when the measurement is known only at the samples (the input models between
samples are :mod:`symbolic.holds`)."""

from __future__ import annotations

import casadi as ca

from . import blocks as B
from .dnismco_laws import DnismcoLaws
from .family import Variant, dnismco_history_layout, dnismco_layout
from .holds import Hold

__all__ = ["sample_update"]


def sample_update(g, Ts: ca.SX, xi: ca.SX, hist: ca.SX, laws: DnismcoLaws, hold: Hold,
                   n: int) -> ca.SX:
    """[xi; history] one controller sample Ts later, the measurement known only at samples.

    Integrals: rectangle rule.  RBFNN weights: exponential Euler (their sigma-modification
    decay exact; the drive's factors kept apart, :func:`symbolic.blocks.exponential_euler_weights`).  ``hold`` foh (default): the DO (46)-(47) by ETD2 and the filter cascade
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
    weights = [B.exponential_euler_weights(x[name], lam, drive, Ts) for name, lam, drive in laws.drives]
    history = [sig["qmd"]] + v.observer.history(laws.observer)
    return ca.vertcat(x["int_e"] + Ts * sig["e"], x["int_em"] + Ts * sig["em"], *weights, *obs,
                      a_next, b_next, *history)
