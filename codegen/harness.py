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

- :func:`mathf_ulp_source`, :func:`mathf_ulp`: the error in ulp of the float module's own
  ``sinf``, ``cosf``, ``expf``, ``expm1f`` (``templates/mathf.c.in``) over a range of floats,
  every one of them or every n-th, against the C library's double functions; a zero result is
  compared by its sign bit too.

The C is ``templates/fuzz*.c.in``, ``templates/probe*.c.in``, ``templates/latency.c.in`` and
``templates/mathf_ulp.c.in``.
"""

from __future__ import annotations

import math
import struct
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .errors import CodegenError
from .render import fragment, render
from .pipeline import STRICT_FLAGS
from .spec import ModuleSpec, c_number

__all__ = ["fuzz_harness_source", "latency_harness_source", "nonfinite_probe_source", "MATHF_FUNCTIONS",
           "MathfError", "mathf_ulp_source", "mathf_ulp"]

#: The float module's own functions (``templates/mathf.c.in``) and the double function each is
#: measured against.
MATHF_FUNCTIONS = {"sin": "sin", "cos": "cos", "exp": "exp", "expm1": "expm1"}


def _bits(x: float) -> int:
    return struct.unpack("<I", struct.pack("<f", np.float32(x)))[0]


def mathf_ulp_source(name: str, lo: float, hi: float, stride: int = 1) -> str:
    """The C program measuring ``name`` (a key of :data:`MATHF_FUNCTIONS`) over the floats from
    ``lo`` to ``hi`` of one sign (both >= 0, or both <= 0; by bit pattern), every ``stride``-th;
    ``lo = hi = -0.0`` measures -0 alone (the sign bit of a zero decides only there)."""
    if name not in MATHF_FUNCTIONS:
        raise CodegenError(f"mathf_ulp: {name!r} is none of {', '.join(MATHF_FUNCTIONS)}")
    if lo * hi < 0:
        raise CodegenError(f"mathf_ulp: [{lo}, {hi}] spans both signs: measure each half")
    a, b = sorted((_bits(abs(lo)), _bits(abs(hi))))
    # -0.0 < 0 is false: a range of -0 alone is told by its sign bit, or it would measure +0
    if lo < 0 or hi < 0 or (lo == hi == 0.0 and math.copysign(1.0, lo) < 0):
        # the negative half: the same magnitudes, sign bit set
        a, b = a | 0x8000_0000, b | 0x8000_0000
    return render("mathf_ulp.c.in", fn=name, ref=MATHF_FUNCTIONS[name], lo=f"0x{a:08X}", hi=f"0x{b:08X}",
                  stride=int(stride), mathf=fragment("mathf.c.in"))


@dataclass(frozen=True)
class MathfError:
    """One function's measured error over a range of floats (``mathf_ulp``)."""

    function: str
    lo: float
    hi: float
    stride: int
    count: int                 # floats evaluated
    max_ulp: float             # the largest error [ulp of the exact result]
    worst_x: float             # where
    correctly_rounded: int     # results equal to the double reference rounded to float (a zero's sign too)
    wrong_class: int           # results NaN, infinite or finite where the reference's rounding is not
    wrong_zero_sign: int       # zeros of the other sign than the reference's rounding (+0 for -0, or the reverse)


def mathf_ulp(name: str, lo: float, hi: float, stride: int = 1, *, compiler: str = "gcc") -> MathfError:
    """Compile :func:`mathf_ulp_source` (``-O2``, the strict flags, without ``-ffast-math``) and
    run it: the error of ``name`` over [lo, hi] (one sign)."""
    with tempfile.TemporaryDirectory() as tmp:
        src, exe = Path(tmp) / "ulp.c", Path(tmp) / "ulp"
        src.write_text(mathf_ulp_source(name, lo, hi, stride))
        proc = subprocess.run([compiler, *STRICT_FLAGS, "-O2", str(src), "-o", str(exe), "-lm"],
                              capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise CodegenError(f"mathf_ulp: the harness did not compile:\n{proc.stderr}")
        out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    return MathfError(function=name, lo=lo, hi=hi, stride=stride, count=int(out[0]), max_ulp=float(out[1]),
                      worst_x=float.fromhex(out[2]), correctly_rounded=int(out[3]), wrong_class=int(out[4]),
                      wrong_zero_sign=int(out[5]))


def _decl(spec: ModuleSpec) -> str:
    P = spec.prefix.upper()
    return " ".join(f"double {b.name}[{P}_N_{b.name.upper()}];" for b in spec.measurements)


def _meas_args(spec: ModuleSpec) -> str:
    return ", ".join(b.name for b in spec.measurements)


def fuzz_harness_source(spec: ModuleSpec, *, iterations: int, seed: int,
                        t_range: tuple[float, float] = (0.0, 10.0),
                        ranges: Sequence[tuple[float, float]] | None = None,
                        wide_state: float = 1.0) -> str:
    """A C program that exits 0 when every call behaved; prints a status histogram.

    Time from U(t_range), each measurement block from U(ranges[k]) (default (-1, 1)), the
    state from U(-1, 1) (times ``wide_state`` in one call of eight: a history out of its
    range), parameters from their defaults times U(0.5, 2), so that every call has other
    limits; a share of all values is replaced by NaN, +-Inf, +-1e308, 1e200, a denormal or 0.
    A limited module's LIMITED flag with OK is a success (everything written); the histogram
    counts the status without it and ``limited=`` the calls that carried it.  With an
    :attr:`~codegen.spec.ModuleSpec.output_bound` every success is checked against it
    (``bounded=`` such calls, ``over_bound=`` the outputs past it, each a failure).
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
                  limited=int(spec.limited), wide_state=c_number(float(wide_state)), bound=_fuzz_bound(spec),
                  t_lo=c_number(t_range[0]), t_hi=c_number(t_range[1]), fill=fill, meas=meas,
                  prepared=_fuzz_prepared(spec), null_first=null_first, null_last=null_last)


def _fuzz_bound(spec: ModuleSpec) -> str:
    """The check of a success against the output bound, |u_i| <= the bound block of the call's
    p (the defaults in a baked module); nothing without a bound."""
    if spec.output_bound is None:
        return ""
    return fragment("fuzz_bound.c.in", PX=spec.prefix.upper(), p="p0" if spec.baked else "p",
                    off=spec.param_offset(spec.output_bound))


def _fuzz_prepared(spec: ModuleSpec) -> str:
    """The fuzz loop's second half with runtime parameters: prepare on the same p, then
    step_prepared from the state before the step; the same status and bits as the step, and
    nothing written on error by either call."""
    if spec.baked:
        return ""
    return fragment("fuzz_prepared.c.in", px=spec.prefix, PX=spec.prefix.upper(), meas=_meas_args(spec),
                    nprep1=spec.prep_size)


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
        timed = {"prep_decl": f"  {R} prep[{spec.prep_size}];",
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
    nprep1 = spec.prep_size
    values = dict(prefix=prefix, PX=P, R=R, meas=_meas_args(spec))
    return render("probe.c.in", **values, U="uint64_t" if wide else "uint32_t",
                  nan_bits="0x7FF8000000000000u" if wide else "0x7FC00000u",
                  inf_bits="0x7FF0000000000000u" if wide else "0x7F800000u",
                  minf_bits="0xFFF0000000000000u" if wide else "0xFF800000u",
                  p_note="" if spec.baked else " and each parameter",
                  decl=_measurement_decls(spec, y0), slots="\n".join(slots), nwhere=p_first + np_probe,
                  prep_decl="" if spec.baked else f"  {R} prep[{nprep1}], prep_copy[{nprep1}];\n",
                  prepared_probe="" if spec.baked else fragment("probe_prepared.c.in", **values, p_first=p_first, nprep1=nprep1))
