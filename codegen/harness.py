"""C test and timing harnesses for a generated controller module (generic: header macros only).

- :func:`fuzz_harness_source`: feeds seeded random inputs, NaN, Inf and huge values included,
  to ``<prefix>_init`` and ``<prefix>_step``; checks that on every error neither the state
  nor the output was written, and that NULL pointers are rejected.  Built with
  AddressSanitizer and UndefinedBehaviorSanitizer by the tests.
- :func:`latency_harness_source`: times ``<prefix>_step`` over many iterations and prints
  the median nanoseconds per step over batches.

The C is ``templates/fuzz*.c.in`` and ``templates/latency.c.in``.
"""

from __future__ import annotations

from typing import Sequence

from .render import fragment, render
from .spec import ModuleSpec, c_number

__all__ = ["fuzz_harness_source", "latency_harness_source"]


def _decl(spec: ModuleSpec) -> str:
    P = spec.prefix.upper()
    return " ".join(f"double {b.name}[{P}_N_{b.name.upper()}];" for b in spec.measurements)


def _meas_args(spec: ModuleSpec) -> str:
    return ", ".join(b.name for b in spec.measurements)


def fuzz_harness_source(spec: ModuleSpec, *, iterations: int, seed: int,
                        t_range: tuple[float, float] = (0.0, 10.0),
                        ranges: Sequence[tuple[float, float]] | None = None) -> str:
    """A C program that exits 0 when every call behaved; prints a status histogram.

    Time from U(t_range), each measurement block from U(ranges[k]) (default (-1, 1)), the
    state from U(-1, 1), parameters from their defaults times U(0.5, 2); a share of all
    values is replaced by NaN, +-Inf, +-1e308, 1e200, a denormal or 0.
    """
    prefix = spec.prefix
    P = prefix.upper()
    ranges = list(ranges) if ranges is not None else [(-1.0, 1.0)] * len(spec.measurements)
    if len(ranges) != len(spec.measurements):
        raise ValueError(f"fuzz harness: {len(ranges)} ranges for {len(spec.measurements)} measurement blocks")
    fill = "\n    ".join(
        f"for (i = 0; i < {P}_N_{b.name.upper()}; ++i) {b.name}[i] = pick({c_number(lo)}, {c_number(hi)}, rate);"
        for b, (lo, hi) in zip(spec.measurements, ranges))
    meas = _meas_args(spec)
    first = spec.measurements[0].name
    null_first = meas.replace(first, "NULL", 1)
    null_last = ", ".join([b.name for b in spec.measurements[:-1]] + ["NULL"])
    return render("fuzz.c.in", prefix=prefix, PX=P, decl=_decl(spec), seed=int(seed), iterations=int(iterations),
                  t_lo=c_number(t_range[0]), t_hi=c_number(t_range[1]), fill=fill, meas=meas,
                  prepared=_fuzz_prepared(spec), null_first=null_first, null_last=null_last)


def _fuzz_prepared(spec: ModuleSpec) -> str:
    """The fuzz loop's second half with runtime parameters: prepare on the same p, then
    step_prepared from the state before the step; the same status and bits as the step, and
    nothing written on error by either call."""
    if spec.baked:
        return ""
    return fragment("fuzz_prepared.c.in", px=spec.prefix, PX=spec.prefix.upper(), meas=_meas_args(spec),
                    nprep1=max(spec.nprep, 1))


def latency_harness_source(spec: ModuleSpec, y0: Sequence[float], *, iterations: int, batches: int,
                           prepared: bool = False) -> str:
    """A C program printing ``median_ns_per_step=<x>`` over ``batches`` of ``iterations`` steps,
    all at the measurement ``y0`` (the blocks concatenated), the state restarted every 8 steps;
    ``prepared`` times ``<prefix>_step_prepared`` on a block prepared once instead of ``<prefix>_step``."""
    prefix = spec.prefix
    P = prefix.upper()
    R = spec.rt.c_type
    if len(y0) != spec.ny:
        raise ValueError(f"latency harness: y0 has {len(y0)} entries, expected {spec.ny}")
    if prepared and spec.baked:
        raise ValueError("latency harness: a baked module has no prepared step")
    inits = []
    off = 0
    for b in spec.measurements:
        vals = ", ".join(c_number(v, spec.real) for v in y0[off:off + b.size])
        inits.append(f"{R} {b.name}[{P}_N_{b.c_macro}] = {{ {vals} }};")
        off += b.size
    meas = _meas_args(spec)
    if prepared:
        timed = {"prep_decl": f"  {R} prep[{max(spec.nprep, 1)}];",
                 "prepare": f"  status = {prefix}_prepare(p, prep);\n  if (status) return status;",
                 "step_call": f"{prefix}_step_prepared(t, {meas}, xi, prep, tau)"}
    else:
        timed = {"prep_decl": "", "prepare": "", "step_call": f"{prefix}_step(t, {meas}, xi P_ARG, tau)"}
    return render("latency.c.in", prefix=prefix, PX=P, R=R, decl="\n  ".join(inits), meas=meas,
                  iterations=int(iterations), batches=int(batches), **timed)
