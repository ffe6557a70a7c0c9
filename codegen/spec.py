"""What the C module generator needs: the :class:`ModuleSpec` (kernels, names, sizes, docs),
its status codes and flags, and the C literal of a number."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca

from .errors import CodegenError
from .hoist import split_parametric
from .pipeline import STRICT_FLAGS
from .precision import Real, real_type

__all__ = ["Block", "DemoSpec", "ModuleSpec", "STATUS_CODES", "MODULE_FLAGS", "c_number", "kernel_names",
           "prepared_kernel_names", "c_comment_problem", "c_comment_text"]

#: Flags the Makefile and :func:`build_module` use: strict ISO C99, warnings as errors, no implicit
#: promotion or narrowing of reals (the float module must stay float), -O2.
MODULE_FLAGS = STRICT_FLAGS + ("-Wdouble-promotion", "-Wfloat-conversion", "-O2")

#: (suffix, value, meaning) of the status codes every generated module returns.
STATUS_CODES = (
    ("OK", 0, "success: the call's outputs were written"),
    ("ERR_NULL", 1, "a pointer argument is NULL; nothing was written"),
    ("ERR_NONFINITE_INPUT", 2, "an input (time, measurement, state or parameter) is NaN or Inf; "
                               "nothing was written"),
    ("ERR_BAD_PARAM", 3, "a parameter is outside its declared bounds (see the header); nothing was written"),
    ("ERR_GUARD", 4, "the guard was violated (see the guard description); nothing was written"),
    ("ERR_NONFINITE_OUTPUT", 5, "the computed output or next state is not finite; nothing was written"),
    ("ERR_KERNEL", 6, "the generated kernel reported an error; nothing was written"),
)


def kernel_names(prefix: str) -> tuple[str, str, str]:
    """The C names of a module's init, step and parameter-check kernels."""
    return f"{prefix}_k_init", f"{prefix}_k_step", f"{prefix}_k_pcheck"


def c_comment_problem(text: str) -> str | None:
    """Why ``text`` cannot stand inside a C99 block comment or string literal as it is, or None:
    it must be printable ASCII (and newlines), without ``*/`` or ``/*`` (which would end or nest
    the comment) and without ``??`` (trigraphs, read even in comments under ``-std=c99``)."""
    bad = sorted({c for c in text if not (c == "\n" or 32 <= ord(c) < 127)})
    if bad:
        return f"holds characters outside printable ASCII ({', '.join(repr(c) for c in bad[:3])})"
    for seq in ("*/", "/*", "??"):
        if seq in text:
            return f"holds {seq!r}"
    return None


def c_comment_text(text: str) -> str:
    """``text`` made safe for :func:`c_comment_problem`: other characters become ``?``, and
    ``*/``, ``/*``, ``??`` are broken by a space (for names a user chose, e.g. a scenario's)."""
    out = "".join(c if c == "\n" or 32 <= ord(c) < 127 else "?" for c in text)
    for seq, safe in (("*/", "* /"), ("/*", "/ *"), ("??", "? ?")):
        while seq in out:
            out = out.replace(seq, safe)
    return out


def prepared_kernel_names(prefix: str) -> tuple[str, str]:
    """The C names of the prepare kernel ``(p) -> prep`` and of the step on ``prep``."""
    return f"{prefix}_k_prepare", f"{prefix}_k_stepp"


@dataclass(frozen=True)
class Block:
    """A named vector argument: ``name`` (a C identifier), ``size``, a one-line doc (the C
    header's comment, as it is), the suffix of its C macros (``macro``; default the
    upper-cased name) and the unit of its entries (``unit``, e.g. ``rad/s``; "" for none: the
    FMUs' unit attributes)."""

    name: str
    size: int
    doc: str
    macro: str = ""
    unit: str = ""

    @property
    def c_macro(self) -> str:
        return self.macro or self.name.upper()


@dataclass(frozen=True)
class DemoSpec:
    """A closed-loop demo: ``plant_step(x, u, t, h) -> x_next`` integrates the plant one step h
    with the controller output u held; the measurement is the plant state itself.  The demo
    prints a CSV row at t = 0, ``print_period``, ..., the horizon (both ends included): the
    header ``columns``, and the values ``row(t, x, u)`` computes from the time, the plant state
    and the controller output at t (what the columns mean is the spec's, not the generator's)."""

    plant_step: ca.Function
    x0: tuple[float, ...]
    horizon: float            # [s]
    max_substep: float        # plant steps per sample: ceil(Ts / max_substep)
    print_period: float       # one CSV row per this period [s]
    columns: tuple[str, ...]  # the CSV header: one C identifier per entry of row's output
    row: ca.Function          # (t, x, u) -> the CSV row at t, named <prefix>_row


@dataclass(frozen=True)
class ModuleSpec:
    """Everything the C module generator needs.

    Attributes
    ----------
    prefix : C identifier prefix of every symbol (e.g. ``fjrm_dnismco``).
    title : one line for the header comment.
    param_check_labels : the bound each output entry of ``param_check`` checks (``"K1[1] > 0"``),
        which ``<prefix>_param_problem`` returns; default ``"parameter check i > 0"``.
    description : more of the header comment (what the module was made for, what is compiled in);
        also in the manifest.
    measurements : blocks concatenated (in order) into the kernels' measurement vector y.
    state, output, guard : blocks of the internal state, the output and the guard vector.
    guard_doc : what a guard violation means (ERR_GUARD is returned when any guard <= 0).
    params : blocks of the parameter vector.
    param_defaults : default parameter values (baked in when ``baked``).
    param_bounds : the bound of each bounded parameter block, e.g. ``"K1 > 0"``, ``"gravity >= 0"``
        (what ``param_check`` enforces; documented in the header).
    sample_time_param : the parameter block that holds the sample time Ts [s].
    init : ``(t0, y, p) -> xi0``, named ``<prefix>_k_init``.
    step : ``(t, y, xi, p) -> (u, xi_next, guard)``, named ``<prefix>_k_step``.
    param_check : ``(p) -> pg``, named ``<prefix>_k_pcheck``; every pg_i must be > 0.
    baked : parameters compiled in as constants (the API then takes no p): the same kernels,
        with the defaults and their prepared block (:attr:`prepared_defaults`) as constant
        arrays, so that a baked module computes bit for bit what a runtime one does with the
        defaults.
    demo : optional closed-loop demo.
    real : the floating-point type of storage and arithmetic (a key of
        ``codegen.precision.REALS``); the prefix should say it (``..._f32``) so that modules
        of both types link into one program.

    With runtime parameters the step is split (:func:`codegen.hoist.split_parametric`) into a
    prepare kernel ``(p) -> prep``, computing every parameter-only subexpression once, and a
    step kernel on ``prep``; :attr:`kernels` lists what is generated.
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
    param_bounds: tuple[str, ...]
    sample_time_param: str
    init: ca.Function
    step: ca.Function
    param_check: ca.Function
    baked: bool = False
    demo: DemoSpec | None = None
    real: str = "double"
    description: str = ""
    param_check_labels: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.prefix.isidentifier():
            raise CodegenError(f"ModuleSpec.prefix = {self.prefix!r}: must be a C identifier")
        np_ = sum(b.size for b in self.params)
        if len(self.param_defaults) != np_:
            raise CodegenError(f"ModuleSpec.param_defaults: has {len(self.param_defaults)} values, "
                               f"expected {np_} (the parameter blocks' total)")
        ny = sum(b.size for b in self.measurements)
        np_in = np_
        checks = [(self.init, (1, ny, np_in), (self.state.size,)),
                  (self.step, (1, ny, self.state.size, np_in),
                   (self.output.size, self.state.size, self.guard.size)),
                  (self.param_check, (np_in,), None)]
        for f, name in zip((self.init, self.step, self.param_check), kernel_names(self.prefix)):
            if f.name() != name:
                raise CodegenError(f"ModuleSpec: kernel {f.name()!r} must be named {name!r}")
        if self.demo is not None and self.demo.plant_step.name() != f"{self.prefix}_plant_step":
            raise CodegenError(f"ModuleSpec.demo.plant_step: must be named {self.prefix}_plant_step")
        if self.demo is not None:
            self._check_demo_row(self.demo)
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
        real_type(self.real)
        for field_name in ("title", "description"):
            problem = c_comment_problem(getattr(self, field_name))
            if problem:
                raise CodegenError(f"ModuleSpec.{field_name}: {problem} (it goes into the C files' comments)")
        for label in self.param_check_labels:       # they become C string literals
            if c_comment_problem(label) or '"' in label or "\\" in label or "\n" in label:
                raise CodegenError(f"ModuleSpec.param_check_labels: {label!r}: printable ASCII without quotes, "
                                   "backslashes, '*/' or '??' expected")
        if self.param_check_labels and len(self.param_check_labels) != self.param_check.numel_out(0):
            raise CodegenError(f"ModuleSpec.param_check_labels: {len(self.param_check_labels)} labels, expected "
                               f"{self.param_check.numel_out(0)} (one per param_check output)")
        seen: dict[str, str] = {}
        for b in self.params:     # C users must not meet macros that differ only in case
            key = b.c_macro.upper()
            if not b.c_macro.isidentifier() or key in seen:
                raise CodegenError(f"ModuleSpec.params: block {b.name!r} has the C macro suffix {b.c_macro!r}, "
                                   + (f"which clashes with block {seen[key]!r}; give one a distinct macro"
                                      if key in seen else "not an identifier"))
            seen[key] = b.name

    def _check_demo_row(self, demo: DemoSpec) -> None:
        """The demo's row kernel takes (t, x, u) and gives one value per column; the columns
        are C identifiers (they stand in a C string and comment and in a CSV header as they are)."""
        row, name = demo.row, f"{self.prefix}_row"
        ins = (1, len(demo.x0), self.output.size)
        got = tuple(row.numel_in(i) for i in range(row.n_in()))
        if row.name() != name or got != ins or row.n_out() != 1 or row.numel_out(0) != len(demo.columns):
            raise CodegenError(f"ModuleSpec.demo.row: must be named {name}, take (t, x, u) of sizes {ins} and give "
                               f"one value per column ({len(demo.columns)}); it is {row.name()} with inputs {got}")
        bad = [c for c in demo.columns if not (c.isascii() and c.isidentifier())]
        if bad or len(set(demo.columns)) != len(demo.columns):
            raise CodegenError(f"ModuleSpec.demo.columns: distinct ASCII C identifiers expected"
                               + (f", not {bad[0]!r}" if bad else " (a name repeats)"))

    @property
    def rt(self) -> Real:
        """The :class:`~codegen.precision.Real` of the module."""
        return real_type(self.real)

    @cached_property
    def prepared(self) -> tuple[ca.Function, ca.Function]:
        """(prepare, step on prep): the step split at its parameter input."""
        return split_parametric(self.step, self.step.name_in()[-1],
                                prepare_name=prepared_kernel_names(self.prefix)[0],
                                fast_name=prepared_kernel_names(self.prefix)[1])

    @property
    def kernels(self) -> tuple[ca.Function, ...]:
        """The generated kernels, in both modes: (init, prepare, step on prep, param_check)."""
        return (self.init, *self.prepared, self.param_check)

    @property
    def nprep(self) -> int:
        """Entries of the prepared parameter block."""
        return self.prepared[0].numel_out(0)

    @cached_property
    def prepared_defaults(self) -> tuple[float, ...]:
        """The prepared block of the default parameters (CasADi's virtual machine, double)."""
        return tuple(float(v) for v in ca.DM(self.prepared[0](ca.DM(self.param_defaults))).full().ravel())


    @property
    def ny(self) -> int:
        return sum(b.size for b in self.measurements)

    @property
    def np(self) -> int:
        return sum(b.size for b in self.params)

    @property
    def param_offsets(self) -> tuple[int, ...]:
        """The offset in p of each parameter block, in the order of :attr:`params`."""
        offsets, off = [], 0
        for b in self.params:
            offsets.append(off)
            off += b.size
        return tuple(offsets)

    def param_offset(self, name: str) -> int:
        for b, off in zip(self.params, self.param_offsets):
            if b.name == name:
                return off
        raise KeyError(name)

    @property
    def status_codes(self) -> tuple[tuple[str, int, str], ...]:
        """:data:`STATUS_CODES` with this module's meaning of ERR_GUARD (from :attr:`guard_doc`):
        what the header's macros and ``<prefix>_status_string`` say."""
        return tuple((suffix, value, f"{self.guard_doc}; nothing was written" if suffix == "ERR_GUARD" else meaning)
                     for suffix, value, meaning in STATUS_CODES)


def c_number(v: float, real: str = "double") -> str:
    """A C literal of type ``real`` that round-trips (shortest repr), deterministic."""
    return real_type(real).literal(v)
