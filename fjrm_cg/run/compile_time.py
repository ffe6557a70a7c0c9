"""How long the simulator's generation + gcc is expected to take for n links, and the one
warning before a long one (docs/performance.md "Scaling with the number of links")."""

from __future__ import annotations

import logging

__all__ = ["COMPILE_LAW", "LONG_COMPILE_S", "expected_compile_s", "warn_if_long_compile"]

#: t = C * n^k seconds of generation + gcc of the simulator library: least squares on log-log of
#: benchmarks/results/scaling.jsonl (bench_scaling.py --links 2 3 4 6 8, 2026-12-15 at 75346c3,
#: 2 cores: 0.79 ... 28.1 s; k is its growth_exponent.simulator_compile_s). n = 12 gives 71 s
#: (a later 7-DOF arm measured 166 s at n = 12: the law is a floor, not a promise).
COMPILE_LAW = (0.10328897095033643, 2.6282970807253205)
#: A compile expected to take longer than this [s] is announced on stderr first.
LONG_COMPILE_S = 30.0

log = logging.getLogger("fjrm_cg.compile")


def expected_compile_s(n: int) -> float:
    """Expected generation + gcc time of the simulator for ``n`` links [s] (the recorded law)."""
    c, k = COMPILE_LAW
    return c * float(n) ** k


def warn_if_long_compile(n: int) -> float:
    """One warning when the simulator for ``n`` links is expected to take more than
    :data:`LONG_COMPILE_S` to build; returns the estimate."""
    t = expected_compile_s(n)
    if t > LONG_COMPILE_S:
        log.warning("building the simulator for n = %d links is expected to take about %.0f s (generation + gcc, "
                    "recorded law %.3g * n^%.2f s; docs/performance.md \"Scaling\"), once: it is cached afterwards",
                    n, t, *COMPILE_LAW)
    return t
