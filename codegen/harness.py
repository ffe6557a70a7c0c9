"""C test and timing harnesses for a generated controller module (generic: header macros only).

- :func:`fuzz_harness_source`: feeds seeded random inputs, NaN, Inf and huge values included,
  to ``<prefix>_init`` and ``<prefix>_step``; checks that on every error neither the state
  nor the output was written, and that NULL pointers are rejected.  Built with
  AddressSanitizer and UndefinedBehaviorSanitizer by the tests.
- :func:`latency_harness_source`: times ``<prefix>_step`` over many iterations and prints
  the median nanoseconds per step over batches.

- :func:`nonfinite_probe_source`: NaN, +Inf and -Inf in each input of init, step (and prepare,
  step_prepared), one at a time; each call must return the non-finite status and write nothing.
  The special values come from bit patterns, so the probe can be compiled with ``-ffast-math``.

The C is ``templates/fuzz*.c.in``, ``templates/probe*.c.in`` and ``templates/latency.c.in``.
"""

from __future__ import annotations

from typing import Sequence

from .render import fragment, render
from .spec import ModuleSpec, c_number

__all__ = ["fuzz_harness_source", "latency_harness_source", "nonfinite_probe_source"]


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
    if prepared and spec.baked:
        raise ValueError("latency harness: a baked module has no prepared step")
    decl = _measurement_decls(spec, y0)
    meas = _meas_args(spec)
    if prepared:
        timed = {"prep_decl": f"  {R} prep[{max(spec.nprep, 1)}];",
                 "prepare": f"  status = {prefix}_prepare(p, prep);\n  if (status) return status;",
                 "step_call": f"{prefix}_step_prepared(t, {meas}, xi, prep, tau)"}
    else:
        timed = {"prep_decl": "", "prepare": "", "step_call": f"{prefix}_step(t, {meas}, xi P_ARG, tau)"}
    return render("latency.c.in", prefix=prefix, PX=P, R=R, decl=decl, meas=meas,
                  iterations=int(iterations), batches=int(batches), **timed)


def _measurement_decls(spec: ModuleSpec, y0: Sequence[float]) -> str:
    """The measurement arrays of a harness, initialised to ``y0`` (the blocks concatenated)."""
    P = spec.prefix.upper()
    if len(y0) != spec.ny:
        raise ValueError(f"harness: y0 has {len(y0)} entries, expected {spec.ny}")
    inits = []
    off = 0
    for b in spec.measurements:
        vals = ", ".join(c_number(v, spec.real) for v in y0[off:off + b.size])
        inits.append(f"{spec.rt.c_type} {b.name}[{P}_N_{b.c_macro}] = {{ {vals} }};")
        off += b.size
    return "\n  ".join(inits)


def nonfinite_probe_source(spec: ModuleSpec, y0: Sequence[float]) -> str:
    """A C program that puts NaN, +Inf and -Inf, one at a time, into the time, the first and last
    entry of each measurement block (at ``y0``), the first and last entry of the state and
    (runtime parameters) every parameter, and checks that init, step, prepare and step_prepared
    each return ``<PREFIX>_ERR_NONFINITE_INPUT`` and write nothing; prints ``cases=N failures=F``
    and exits 0 when there is no failure."""
    prefix = spec.prefix
    P = prefix.upper()
    R = spec.rt.c_type
    wide = R == "double"
    slots = []
    for b in spec.measurements:
        n = len(slots) + 3
        slots += [f"  slots[{n}] = &{b.name}[0];", f"  slots[{n + 1}] = &{b.name}[{P}_N_{b.c_macro} - 1];"]
    p_first = len(slots) + 3
    np_probe = 0 if spec.baked else len(spec.param_defaults)
    if np_probe:
        slots.append(f"  for (i = 0; i < {P}_NP; ++i) slots[{p_first} + i] = &p[i];")
    nprep1 = max(spec.nprep, 1)
    values = dict(prefix=prefix, PX=P, R=R, meas=_meas_args(spec))
    return render("probe.c.in", **values, U="uint64_t" if wide else "uint32_t",
                  nan_bits="0x7FF8000000000000u" if wide else "0x7FC00000u",
                  inf_bits="0x7FF0000000000000u" if wide else "0x7F800000u",
                  minf_bits="0xFFF0000000000000u" if wide else "0xFF800000u",
                  p_note="" if spec.baked else " and each parameter",
                  decl=_measurement_decls(spec, y0), slots="\n".join(slots), nwhere=p_first + np_probe,
                  prep_decl="" if spec.baked else f"  {R} prep[{nprep1}], prep_copy[{nprep1}];\n",
                  prepared_probe="" if spec.baked else fragment("probe_prepared.c.in", **values, p_first=p_first, nprep1=nprep1))
