"""How long the simulator's generation + gcc is expected to take for n links, and the one
warning the cache logs before a long one (docs/performance.md "Scaling with the number of links")."""

from __future__ import annotations

__all__ = ["COMPILE_LAW", "LONG_COMPILE_S", "expected_compile_s", "long_compile_notice"]

#: t = C * n^k seconds of generation + gcc of the simulator library: least squares on log-log of
#: benchmarks/results/scaling.jsonl (bench_scaling.py --links 2 3 4 6 8, 2026-12-15 at 75346c3,
#: 2 cores: 0.79 ... 28.1 s; k is its growth_exponent.simulator_compile_s). n = 12 gives 71 s
#: (a later 7-DOF arm measured 166 s at n = 12: the law is a floor, not a promise).
COMPILE_LAW = (0.10328897095033643, 2.6282970807253205)
#: A compile expected to take longer than this [s] is announced on stderr first.
LONG_COMPILE_S = 30.0


def expected_compile_s(n: int) -> float:
    """Expected generation + gcc time of the simulator for ``n`` links [s] (the recorded law)."""
    c, k = COMPILE_LAW
    return c * float(n) ** k


def long_compile_notice(n: int) -> str | None:
    """The warning that the simulator for ``n`` links is expected to take more than
    :data:`LONG_COMPILE_S` to build, or None: the ``notice`` the compile cache
    (:func:`codegen.pipeline.compile_cached`) logs just before a build, never on a hit."""
    t = expected_compile_s(n)
    if t <= LONG_COMPILE_S:
        return None
    c, k = COMPILE_LAW
    return (f"building the simulator for n = {n} links is expected to take about {t:.0f} s (generation + gcc, "
            f"recorded law {c:.3g} * n^{k:.2f} s; docs/performance.md \"Scaling\"), once: it is cached afterwards")
