"""A stateful, allocation-free C module for a discrete-time controller.

From a :class:`ModuleSpec` (CasADi kernels plus names and sizes) this writes:

- ``<prefix>_kernels.c/.h``: the CasADi-generated kernels (init, step, parameter check);
- ``<prefix>.h``/``<prefix>.c``: the public C API: ``<prefix>_init`` and ``<prefix>_step``
  with status codes, size macros, parameter index macros and defaults; the caller owns
  every buffer, nothing is allocated, printed or kept in mutable globals;
- optionally a closed-loop demo (``<prefix>_demo.c`` and ``<prefix>_plant.c/.h``) that
  integrates a plant between samples and prints a CSV;
- a ``Makefile`` (static library and demo) and ``manifest.json``.

The generator is deterministic (no time stamps, sorted keys): the same spec gives
byte-identical files.  It knows nothing about robots: names, sizes and documentation
come from the spec.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import casadi as ca

from .pipeline import STRICT_FLAGS, CodegenError, CompileError, build, find_compiler, generate

__all__ = [
    "Block",
    "DemoSpec",
    "ModuleSpec",
    "STATUS_CODES",
    "MODULE_FLAGS",
    "generate_module",
    "module_files",
    "build_module",
    "build_with_make",
    "compare_dirs",
]

#: Flags the Makefile and :func:`build_module` use: strict ISO C99, warnings as errors, -O2.
MODULE_FLAGS = STRICT_FLAGS + ("-O2",)

#: (suffix, value, meaning) of the status codes every generated module returns.
STATUS_CODES = (
    ("OK", 0, "success: outputs and state were written"),
    ("ERR_NULL", 1, "a pointer argument is NULL; nothing was written"),
    ("ERR_NONFINITE_INPUT", 2, "an input (time, measurement, state or parameter) is NaN or Inf; "
                               "nothing was written"),
    ("ERR_BAD_PARAM", 3, "a parameter that must be positive is not; nothing was written"),
    ("ERR_GUARD", 4, "the guard was violated (see the guard description); nothing was written"),
    ("ERR_NONFINITE_OUTPUT", 5, "the computed output or next state is not finite; nothing was written"),
    ("ERR_KERNEL", 6, "the generated kernel reported an error; nothing was written"),
)


@dataclass(frozen=True)
class Block:
    """A named vector argument: ``name`` (a C identifier), ``size``, and a one-line doc."""

    name: str
    size: int
    doc: str


@dataclass(frozen=True)
class DemoSpec:
    """A closed-loop demo: ``plant_step(x, u, t, h) -> x_next`` integrates the plant one step h
    with the controller output u held; the measurement is the plant state itself."""

    plant_step: ca.Function
    x0: tuple[float, ...]
    horizon: float            # [s]
    max_substep: float        # plant steps per sample: ceil(Ts / max_substep)
    print_period: float       # one CSV row per this period [s]
    columns: tuple[str, ...]  # CSV column names of the plant state (t and the outputs are added)


@dataclass(frozen=True)
class ModuleSpec:
    """Everything the C module generator needs.

    Attributes
    ----------
    prefix : C identifier prefix of every symbol (e.g. ``fjrm_dnismco``).
    title : one line for the header comment.
    measurements : blocks concatenated (in order) into the kernels' measurement vector y.
    state, output, guard : blocks of the internal state, the output and the guard vector.
    guard_doc : what a guard violation means (ERR_GUARD is returned when any guard <= 0).
    params : blocks of the parameter vector.
    param_defaults : default parameter values (baked in when ``baked``).
    positive_params : names of the parameter blocks that must be > 0.
    sample_time_param : the parameter block that holds the sample time Ts [s].
    init : ``(t0, y, p) -> xi0``.
    step : ``(t, y, xi, p) -> (u, xi_next, guard)``.
    param_check : ``(p) -> pg``; every pg_i must be > 0.
    baked : parameters compiled in as constants (the API then takes no p).
    demo : optional closed-loop demo.
    """

    prefix: str
    title: str
    measurements: tuple[Block, ...]
    state: Block
    output: Block
    guard: Block
    guard_doc: str
    params: tuple[Block, ...]
    param_defaults: tuple[float, ...]
    positive_params: tuple[str, ...]
    sample_time_param: str
    init: ca.Function
    step: ca.Function
    param_check: ca.Function
    baked: bool = False
    demo: DemoSpec | None = None

    def __post_init__(self) -> None:
        if not self.prefix.isidentifier():
            raise CodegenError(f"ModuleSpec.prefix = {self.prefix!r}: must be a C identifier")
        np_ = sum(b.size for b in self.params)
        if len(self.param_defaults) != np_:
            raise CodegenError(f"ModuleSpec.param_defaults: has {len(self.param_defaults)} values, "
                               f"expected {np_} (the parameter blocks' total)")
        ny = sum(b.size for b in self.measurements)
        checks = [(self.init, (1, ny, np_), (self.state.size,)),
                  (self.step, (1, ny, self.state.size, np_),
                   (self.output.size, self.state.size, self.guard.size)),
                  (self.param_check, (np_,), None)]
        for f, ins, outs in checks:
            got = tuple(f.numel_in(i) for i in range(f.n_in()))
            if got != ins:
                raise CodegenError(f"ModuleSpec: {f.name()} inputs have sizes {got}, expected {ins}")
            if outs is not None:
                got = tuple(f.numel_out(i) for i in range(f.n_out()))
                if got != outs:
                    raise CodegenError(f"ModuleSpec: {f.name()} outputs have sizes {got}, expected {outs}")
        if self.sample_time_param not in {b.name for b in self.params}:
            raise CodegenError(f"ModuleSpec.sample_time_param = {self.sample_time_param!r}: "
                               "not a parameter block")

    @property
    def ny(self) -> int:
        return sum(b.size for b in self.measurements)

    @property
    def np(self) -> int:
        return sum(b.size for b in self.params)

    def param_offset(self, name: str) -> int:
        off = 0
        for b in self.params:
            if b.name == name:
                return off
            off += b.size
        raise KeyError(name)


def _num(v: float) -> str:
    """A C double literal that round-trips (shortest repr), deterministic."""
    text = repr(float(v))
    if text in ("inf", "-inf", "nan"):
        raise CodegenError(f"cannot write {text} as a C constant")
    if "e" not in text and "." not in text:
        text += ".0"
    return text


def _bake(f: ca.Function, p0: ca.DM, name: str) -> ca.Function:
    """``f`` with its last input replaced by the constant ``p0``; a dummy last input keeps the
    kernel signature, so the C wrapper is the same in both modes."""
    ins = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in() - 1)]
    dummy = ca.SX.sym("p_unused", 0)
    outs = f(*ins, p0)
    outs = list(outs) if isinstance(outs, (list, tuple)) else [outs]
    return ca.Function(name, ins + [dummy], outs, [f.name_in(i) for i in range(f.n_in() - 1)] + ["p"],
                       [f.name_out(i) for i in range(f.n_out())], {"cse": True})


def _kernels(spec: ModuleSpec) -> tuple[ca.Function, ca.Function, ca.Function]:
    """The three kernels with their C names; parameters substituted when baked."""
    px = spec.prefix
    if spec.baked:
        p0 = ca.DM(spec.param_defaults)
        return (_bake(spec.init, p0, f"{px}_k_init"), _bake(spec.step, p0, f"{px}_k_step"),
                ca.Function(f"{px}_k_pcheck", [ca.SX.sym("p", 0)], [ca.DM.ones(1)], ["p"], ["pg"]))
    return (_renamed(spec.init, f"{px}_k_init"), _renamed(spec.step, f"{px}_k_step"),
            _renamed(spec.param_check, f"{px}_k_pcheck"))


def _doc_lines(text: str, indent: str = " * ") -> str:
    return "\n".join(indent + line if line else indent.rstrip() for line in text.splitlines())


def _header(spec: ModuleSpec, kernels: Sequence[ca.Function]) -> str:
    P = spec.prefix.upper()
    px = spec.prefix
    meas_args = ", ".join(f"const double *{b.name}" for b in spec.measurements)
    p_arg = "" if spec.baked else ", const double *p"
    lines = [
        f"/* {px}.h: {spec.title}",
        " *",
        " * Generated by fjrm-cg from CasADi expressions; do not edit (regenerate instead).",
        " * ISO C99. The caller owns every buffer; the module never allocates, never prints and",
        " * keeps no mutable global state, so any number of controllers may run in one process.",
        " * Work arrays live on the stack (see " + f"{P}_STACK_BYTES).",
        " */",
        f"#ifndef {P}_H",
        f"#define {P}_H",
        "",
        "#ifdef __cplusplus",
        'extern "C" {',
        "#endif",
        "",
        "/* ---- sizes ---- */",
    ]
    for b in spec.measurements:
        lines.append(f"#define {P}_N_{b.name.upper()} {b.size}  /* {b.doc} */")
    lines += [
        f"#define {P}_NY {spec.ny}  /* all measurements */",
        f"#define {P}_NX {spec.state.size}  /* internal state {spec.state.name}: {spec.state.doc} */",
        f"#define {P}_NU {spec.output.size}  /* output {spec.output.name}: {spec.output.doc} */",
        f"#define {P}_NG {spec.guard.size}  /* guard {spec.guard.name}: {spec.guard.doc} */",
        f"#define {P}_NP {spec.np}  /* runtime parameters" + (" (baked in: the API takes none)" if spec.baked else "") + " */",
        f"#define {P}_PARAMS_BAKED {1 if spec.baked else 0}",
        "",
        "/* ---- status codes (return values of the functions below) ---- */",
    ]
    for suffix, value, meaning in STATUS_CODES:
        if suffix == "ERR_GUARD":
            meaning = f"{spec.guard_doc}; nothing was written"
        lines.append(f"#define {P}_{suffix} {value}  /* {meaning} */")
    lines += ["", "/* ---- parameter vector: offset of each block, and the defaults ---- */"]
    off = 0
    for b in spec.params:
        lines.append(f"#define {P}_P_{b.name} {off}  /* {b.doc} ({b.size} entr{'y' if b.size == 1 else 'ies'}) */")
        off += b.size
    lines.append(f"#define {P}_SAMPLE_TIME_DEFAULT {_num(spec.param_defaults[spec.param_offset(spec.sample_time_param)])}  "
                 f"/* default {spec.sample_time_param} [s] */")
    lines.append(f"/* Positive parameter blocks (else {P}_ERR_BAD_PARAM): {', '.join(spec.positive_params)} */")
    defaults = ", ".join(_num(v) for v in spec.param_defaults)
    lines += [
        f"#define {P}_P_DEFAULTS {{ {defaults} }}",
        "",
        "/* Work memory each call puts on the stack, in bytes (upper bound). */",
        f"#define {P}_STACK_BYTES {_stack_bytes(spec, kernels)}",
        "",
        "/* Initial internal state from the first measurement.",
        " *   t0       time of the first sample [s]",
    ]
    for b in spec.measurements:
        lines.append(f" *   {b.name:<8} [{P}_N_{b.name.upper()}] {b.doc}")
    if not spec.baked:
        lines.append(f" *   p        [{P}_NP] parameters ({P}_P_DEFAULTS for the defaults)")
    lines += [
        f" *   {spec.state.name:<8} [{P}_NX] out: the initial internal state",
        f" * Returns {P}_OK, or an error code (then {spec.state.name} is not written). */",
        f"int {px}_init(double t0, {meas_args}{p_arg}, double *{spec.state.name});",
        "",
        "/* One controller sample at time t: computes the output from the measurement and the",
        f" * internal state, and advances the internal state by one sample time ({spec.sample_time_param}).",
        f" *   {spec.state.name:<8} [{P}_NX] in: the state at t; out: the state at t + {spec.sample_time_param}",
        f" *   {spec.output.name:<8} [{P}_NU] out: {spec.output.doc}",
        f" * Returns {P}_OK, or an error code; on error neither {spec.state.name} nor {spec.output.name}",
        " * is written, so the caller may keep the last output or stop safely. */",
        f"int {px}_step(double t, {meas_args}, double *{spec.state.name}{p_arg}, double *{spec.output.name});",
        "",
        f"/* Copy the default parameters into p[{P}_NP]. */",
        f"void {px}_default_params(double *p);",
        "",
        "/* A constant English description of a status code. */",
        f"const char *{px}_status_string(int status);",
        "",
        "#ifdef __cplusplus",
        "}",
        "#endif",
        "",
        f"#endif /* {P}_H */",
        "",
    ]
    return "\n".join(lines)


def _stack_bytes(spec: ModuleSpec, kernels: Sequence[ca.Function]) -> int:
    w = max(k.sz_w() for k in kernels)
    iw = max(k.sz_iw() for k in kernels)
    arg = max(k.sz_arg() for k in kernels)
    res = max(k.sz_res() for k in kernels)
    doubles = w + spec.ny + 2 * spec.state.size + spec.output.size + spec.guard.size + max(spec.np, 1)
    return 8 * doubles + 8 * (iw + arg + res) + 64


def _source(spec: ModuleSpec, kernels: Sequence[ca.Function]) -> str:
    P = spec.prefix.upper()
    px = spec.prefix
    k_pcheck = kernels[2]
    sz = {name: max(1, max(getattr(k, f"sz_{name}")() for k in kernels))
          for name in ("arg", "res", "iw", "w")}
    meas_args = ", ".join(f"const double *{b.name}" for b in spec.measurements)
    p_arg = "" if spec.baked else ", const double *p"
    xi = spec.state.name
    u = spec.output.name
    null_meas = " || ".join(f"!{b.name}" for b in spec.measurements)
    copy_meas = []
    off = 0
    for b in spec.measurements:
        copy_meas.append(f"  for (i = 0; i < {b.size}; ++i) y[{off} + i] = {b.name}[i];")
        off += b.size
    finite_meas = " || ".join(f"!all_finite({b.name}, {b.size})" for b in spec.measurements)
    p_null = " || !p" if not spec.baked else ""
    p_finite = f" || !all_finite(p, {P}_NP)" if not spec.baked else ""
    p_ptr = "p" if not spec.baked else "0"
    status_cases = "\n".join(
        f"    case {P}_{suffix}: return \"{(spec.guard_doc if suffix == 'ERR_GUARD' else meaning)}\";"
        for suffix, _, meaning in STATUS_CODES)
    return f"""/* {px}.c: {spec.title}
 *
 * Generated by fjrm-cg; do not edit (regenerate instead). See {px}.h for the API.
 */
#include <math.h>

#include "{px}.h"
#include "{px}_kernels.h"

#define K_SZ_ARG {sz['arg']}
#define K_SZ_RES {sz['res']}
#define K_SZ_IW {sz['iw']}
#define K_SZ_W {sz['w']}

static const double default_params[{P}_NP] = {P}_P_DEFAULTS;

static int all_finite(const double *v, int n) {{
  int i;
  for (i = 0; i < n; ++i) {{
    if (!isfinite(v[i])) return 0;
  }}
  return 1;
}}

/* Every pg_i must be > 0 (also false for NaN). */
static int params_ok(const double *p) {{
  const casadi_real *arg[K_SZ_ARG];
  casadi_real *res[K_SZ_RES];
  casadi_int iw[K_SZ_IW];
  casadi_real w[K_SZ_W];
  double pg[{k_pcheck.numel_out(0)}];
  int i;
  arg[0] = p;
  res[0] = pg;
  if ({px}_k_pcheck(arg, res, iw, w, 0)) return 0;
  for (i = 0; i < {k_pcheck.numel_out(0)}; ++i) {{
    if (!(pg[i] > 0.0)) return 0;
  }}
  return 1;
}}

void {px}_default_params(double *p) {{
  int i;
  if (!p) return;
  for (i = 0; i < {P}_NP; ++i) p[i] = default_params[i];
}}

const char *{px}_status_string(int status) {{
  switch (status) {{
{status_cases}
    default: return "unknown status code";
  }}
}}

int {px}_init(double t0, {meas_args}{p_arg}, double *{xi}) {{
  const casadi_real *arg[K_SZ_ARG];
  casadi_real *res[K_SZ_RES];
  casadi_int iw[K_SZ_IW];
  casadi_real w[K_SZ_W];
  double y[{P}_NY];
  double xi_new[{P}_NX];
  int i;
  if ({null_meas}{p_null} || !{xi}) return {P}_ERR_NULL;
  if (!isfinite(t0) || {finite_meas}{p_finite}) return {P}_ERR_NONFINITE_INPUT;
{"  if (!params_ok(p)) return " + P + "_ERR_BAD_PARAM;" if not spec.baked else "  (void)params_ok;"}
{chr(10).join(copy_meas)}
  arg[0] = &t0;
  arg[1] = y;
  arg[2] = {p_ptr};
  res[0] = xi_new;
  if ({px}_k_init(arg, res, iw, w, 0)) return {P}_ERR_KERNEL;
  if (!all_finite(xi_new, {P}_NX)) return {P}_ERR_NONFINITE_OUTPUT;
  for (i = 0; i < {P}_NX; ++i) {xi}[i] = xi_new[i];
  return {P}_OK;
}}

int {px}_step(double t, {meas_args}, double *{xi}{p_arg}, double *{u}) {{
  const casadi_real *arg[K_SZ_ARG];
  casadi_real *res[K_SZ_RES];
  casadi_int iw[K_SZ_IW];
  casadi_real w[K_SZ_W];
  double y[{P}_NY];
  double xi_new[{P}_NX];
  double u_new[{P}_NU];
  double g[{P}_NG];
  int i;
  if ({null_meas} || !{xi}{p_null} || !{u}) return {P}_ERR_NULL;
  if (!isfinite(t) || {finite_meas} || !all_finite({xi}, {P}_NX){p_finite}) {{
    return {P}_ERR_NONFINITE_INPUT;
  }}
{"  if (!params_ok(p)) return " + P + "_ERR_BAD_PARAM;" if not spec.baked else ""}
{chr(10).join(copy_meas)}
  arg[0] = &t;
  arg[1] = y;
  arg[2] = {xi};
  arg[3] = {p_ptr};
  res[0] = u_new;
  res[1] = xi_new;
  res[2] = g;
  if ({px}_k_step(arg, res, iw, w, 0)) return {P}_ERR_KERNEL;
  for (i = 0; i < {P}_NG; ++i) {{
    if (!(g[i] > 0.0)) return {P}_ERR_GUARD;
  }}
  if (!all_finite(u_new, {P}_NU) || !all_finite(xi_new, {P}_NX)) return {P}_ERR_NONFINITE_OUTPUT;
  for (i = 0; i < {P}_NX; ++i) {xi}[i] = xi_new[i];
  for (i = 0; i < {P}_NU; ++i) {u}[i] = u_new[i];
  return {P}_OK;
}}
"""


def _demo_source(spec: ModuleSpec) -> str:
    assert spec.demo is not None
    d = spec.demo
    P = spec.prefix.upper()
    px = spec.prefix
    nxp = len(d.x0)
    meas_ptrs = []
    off = 0
    for b in spec.measurements:
        meas_ptrs.append(f"x + {off}")
        off += b.size
    meas = ", ".join(meas_ptrs)
    p_arg = "" if spec.baked else ", p"
    ts_expr = (f"{P}_SAMPLE_TIME_DEFAULT" if spec.baked else f"p[{P}_P_{spec.sample_time_param}]")
    header = ",".join(("t",) + d.columns + tuple(f"{spec.output.name}{i + 1}" for i in range(spec.output.size)))
    x0 = ", ".join(_num(v) for v in d.x0)
    return f"""/* {px}_demo.c: closed-loop demo of {px}, generated by fjrm-cg; do not edit.
 *
 * Usage: {px}_demo [T]   (horizon in seconds, default {_num(d.horizon)})
 * Integrates the plant by RK4 between controller samples (output held), calls
 * {px}_step once per sample, and prints a CSV row every {_num(d.print_period)} s to stdout.
 * Exit status: 0 on success, otherwise the controller's status code.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "{px}.h"
#include "{px}_plant.h"

#define NXP {nxp}

static void plant_step(double *x, const double *u, double t, double h) {{
  const casadi_real *arg[4];
  casadi_real *res[1];
  casadi_int iw[{max(1, d.plant_step.sz_iw())}];
  casadi_real w[{max(1, d.plant_step.sz_w())}];
  double x_next[NXP];
  int i;
  arg[0] = x;
  arg[1] = u;
  arg[2] = &t;
  arg[3] = &h;
  res[0] = x_next;
  {px}_plant_step(arg, res, iw, w, 0);
  for (i = 0; i < NXP; ++i) x[i] = x_next[i];
}}

int main(int argc, char **argv) {{
  double x[NXP] = {{ {x0} }};
  double xi[{P}_NX];
  double p[{P}_NP];
  double u[{P}_NU];
  double T = {_num(d.horizon)};
  double Ts, h;
  long k, steps, every, sub, j;
  int status, i;
  if (argc > 1) T = atof(argv[1]);
  {px}_default_params(p);
  Ts = {ts_expr};
  sub = (long)ceil(Ts / {_num(d.max_substep)} - 1e-9);
  if (sub < 1) sub = 1;
  h = Ts / (double)sub;
  steps = (long)floor(T / Ts + 0.5);
  every = (long)floor({_num(d.print_period)} / Ts + 0.5);
  if (every < 1) every = 1;
  status = {px}_init(0.0, {meas}{p_arg}, xi);
  if (status != {P}_OK) {{
    fprintf(stderr, "init failed: %s\\n", {px}_status_string(status));
    return status;
  }}
  printf("{header}\\n");
  for (k = 0; k < steps; ++k) {{
    double t = (double)k * Ts;
    status = {px}_step(t, {meas}, xi{p_arg}, u);
    if (status != {P}_OK) {{
      fprintf(stderr, "step failed at t = %.17g s: %s\\n", t, {px}_status_string(status));
      return status;
    }}
    if (k % every == 0) {{
      printf("%.17g", t);
      for (i = 0; i < NXP; ++i) printf(",%.17g", x[i]);
      for (i = 0; i < {P}_NU; ++i) printf(",%.17g", u[i]);
      printf("\\n");
    }}
    for (j = 0; j < sub; ++j) plant_step(x, u, t + (double)j * h, h);
  }}
  return 0;
}}
"""


def _makefile(spec: ModuleSpec) -> str:
    px = spec.prefix
    flags = " ".join(MODULE_FLAGS)
    demo = spec.demo is not None
    lines = [
        f"# Makefile for {px}, generated by fjrm-cg; do not edit.",
        "# make            builds the static library (and the demo); BUILD=dir puts outputs there.",
        "CC ?= gcc",
        f"CFLAGS ?= {flags}",
        "AR ?= ar",
        "BUILD ?= .",
        "",
        f"LIB = $(BUILD)/lib{px}.a",
    ]
    if demo:
        lines.append(f"DEMO = $(BUILD)/{px}_demo")
    lines += [
        "",
        "all: $(LIB)" + (" $(DEMO)" if demo else ""),
        "",
        f"$(BUILD)/{px}.o: {px}.c {px}.h {px}_kernels.h",
        "\t$(CC) $(CFLAGS) -c $< -o $@",
        "",
        f"$(BUILD)/{px}_kernels.o: {px}_kernels.c {px}_kernels.h",
        "\t$(CC) $(CFLAGS) -c $< -o $@",
        "",
        f"$(LIB): $(BUILD)/{px}.o $(BUILD)/{px}_kernels.o",
        "\t$(AR) rcs $@ $^",
        "",
    ]
    if demo:
        lines += [
            f"$(BUILD)/{px}_plant.o: {px}_plant.c {px}_plant.h",
            "\t$(CC) $(CFLAGS) -c $< -o $@",
            "",
            f"$(BUILD)/{px}_demo.o: {px}_demo.c {px}.h {px}_plant.h",
            "\t$(CC) $(CFLAGS) -c $< -o $@",
            "",
            f"$(DEMO): $(BUILD)/{px}_demo.o $(BUILD)/{px}_plant.o $(LIB)",
            "\t$(CC) $(CFLAGS) -o $@ $^ -lm",
            "",
        ]
    lines += [
        "clean:",
        "\trm -f $(BUILD)/*.o $(LIB)" + (" $(DEMO)" if demo else ""),
        "",
        ".PHONY: all clean",
        "",
    ]
    return "\n".join(lines)


def _expression_hash(spec: ModuleSpec, kernels: Sequence[ca.Function]) -> str:
    h = hashlib.sha256()
    for k in kernels:
        h.update(k.serialize().encode())
    if spec.demo is not None:
        h.update(spec.demo.plant_step.serialize().encode())
    h.update(json.dumps([list(spec.param_defaults), spec.baked]).encode())
    return h.hexdigest()


def module_files(spec: ModuleSpec) -> list[str]:
    """Names of the files :func:`generate_module` writes, sorted."""
    px = spec.prefix
    names = [f"{px}.h", f"{px}.c", f"{px}_kernels.c", f"{px}_kernels.h", "Makefile", "manifest.json"]
    if spec.demo is not None:
        names += [f"{px}_demo.c", f"{px}_plant.c", f"{px}_plant.h"]
    return sorted(names)


def generate_module(spec: ModuleSpec, out_dir: Path | str) -> Path:
    """Write the module's files into ``out_dir`` (created) and return ``out_dir``.

    Everything is generated in a temporary folder first and then moved into place, so a
    failure leaves no half-written module.  Files of earlier generations that this spec no
    longer produces are left alone.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    kernels = _kernels(spec)
    px = spec.prefix
    with tempfile.TemporaryDirectory(dir=out) as tmp_s:
        tmp = Path(tmp_s)
        generate(kernels, tmp, f"{px}_kernels")
        (tmp / f"{px}.h").write_text(_header(spec, kernels))
        (tmp / f"{px}.c").write_text(_source(spec, kernels))
        (tmp / "Makefile").write_text(_makefile(spec))
        if spec.demo is not None:
            generate([_renamed(spec.demo.plant_step, f"{px}_plant_step")], tmp, f"{px}_plant")
            (tmp / f"{px}_demo.c").write_text(_demo_source(spec))
        files = {name: hashlib.sha256((tmp / name).read_bytes()).hexdigest()
                 for name in module_files(spec) if name != "manifest.json"}
        manifest = {
            "generator": "fjrm-cg",
            "prefix": px,
            "title": spec.title,
            "casadi_version": ca.__version__,
            "compiler_flags": list(MODULE_FLAGS),
            "expression_hash": _expression_hash(spec, kernels),
            "baked": spec.baked,
            "sizes": {"ny": spec.ny, "nx": spec.state.size, "nu": spec.output.size,
                      "ng": spec.guard.size, "np": spec.np,
                      "measurements": [[b.name, b.size] for b in spec.measurements]},
            "parameters": {"blocks": [[b.name, b.size] for b in spec.params],
                           "defaults": list(spec.param_defaults),
                           "positive": list(spec.positive_params),
                           "sample_time": spec.sample_time_param},
            "status_codes": {f"{px.upper()}_{s}": v for s, v, _ in STATUS_CODES},
            "kernels": [k.name() for k in kernels],
            "files": files,
        }
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
        for name in module_files(spec):
            os.replace(tmp / name, out / name)
    return out


def _renamed(f: ca.Function, name: str) -> ca.Function:
    ins = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    outs = f(*ins)
    outs = list(outs) if isinstance(outs, (list, tuple)) else [outs]
    return ca.Function(name, ins, outs, [f.name_in(i) for i in range(f.n_in())],
                       [f.name_out(i) for i in range(f.n_out())], {"cse": True})


def build_module(src_dir: Path | str, out_file: Path | str, *, prefix: str,
                 flags: Sequence[str] = MODULE_FLAGS, extra_sources: Sequence[str] = (),
                 compiler: str = "gcc") -> Path:
    """Compile the module's API and kernels (and ``extra_sources``) into a shared library."""
    src = Path(src_dir)
    sources = [src / f"{prefix}.c", src / f"{prefix}_kernels.c", *[src / s for s in extra_sources]]
    return build(sources, out_file, flags=flags, compiler=compiler)


def build_with_make(src_dir: Path | str, build_dir: Path | str, *, make: str = "make") -> Path:
    """Run the generated Makefile with ``BUILD=build_dir``; returns ``build_dir``."""
    exe = shutil.which(make)
    if exe is None:
        raise CodegenError(f"{make!r} not found on PATH")
    find_compiler()
    build = Path(build_dir).resolve()
    build.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run([exe, "-C", str(Path(src_dir)), f"BUILD={build}"], capture_output=True,
                          text=True, check=False)
    if proc.returncode != 0:
        raise CompileError(f"make in {src_dir} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return build


def compare_dirs(expected: Path | str, actual: Path | str, names: Sequence[str]) -> list[str]:
    """Names among ``names`` whose bytes differ between the two folders (or are missing)."""
    out = []
    for name in names:
        a, b = Path(expected) / name, Path(actual) / name
        if not a.is_file() or not b.is_file() or a.read_bytes() != b.read_bytes():
            out.append(name)
    return out
