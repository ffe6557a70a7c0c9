"""The floating-point type of generated C: a registry of :class:`Real` types (double, float),
the C literal of a number in each, and the text transform that makes CasADi's generated code
single precision throughout (float literals, ``expf``/``sinf``/..., no promotion to double).

CasADi's ``casadi_real`` option changes the storage type only: its code keeps double
literals and calls ``exp`` on floats, which ``-Wdouble-promotion -Wfloat-conversion`` reject.
:func:`convert_kernels` rewrites both, and declares the libm functions the code calls, so the
kernels build without any C library header (``include_math=False``; docs/deployment.md "Deployment").
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from .errors import CodegenError
from .render import render

__all__ = ["Real", "REALS", "real_type", "LIBM_FUNCTIONS", "libm_calls", "libm_declarations",
           "convert_kernels"]

#: The C99 libm functions CasADi's generated code may call, with their arity.
LIBM_FUNCTIONS = MappingProxyType({
    "exp": 1, "expm1": 1, "log": 1, "log1p": 1, "sqrt": 1, "sin": 1, "cos": 1, "tan": 1, "asin": 1,
    "acos": 1, "atan": 1, "sinh": 1, "cosh": 1, "tanh": 1, "asinh": 1, "acosh": 1, "atanh": 1,
    "erf": 1, "erfinv": 1, "floor": 1, "ceil": 1, "fabs": 1, "pow": 2, "atan2": 2, "fmin": 2,
    "fmax": 2, "fmod": 2, "copysign": 2, "hypot": 2, "log10": 1, "log2": 1, "exp2": 1, "cbrt": 1,
    "round": 1, "trunc": 1,
})

#: The template of each function a :class:`Real`'s ``fpu_math`` makes one FPU instruction.
FPU_TEMPLATES = MappingProxyType({"sqrtf": "fpu_sqrtf.c.in"})

_CALL = re.compile(r"(?<![\w.])(" + "|".join(sorted(LIBM_FUNCTIONS, key=len, reverse=True)) + r")\(")
#: CasADi prints a constant with %.16e, or as an integer with a trailing dot (``2.*a``, ``a=0.;``).
_LITERAL = re.compile(r"(?<![\w.])(\d\.\d{16}e[+-]\d{2,3}|\d+\.)(?![\w.])")


_COND = re.compile(r"\((a\d+)\?")
_NOT = re.compile(r"\(!(a\d+)\)")
_ANY_DOUBLE = re.compile(r"(?<![\w.])(\d+\.\d*|\.\d+)([eE][+-]?\d+)?(?![\w.])")


@dataclass(frozen=True)
class Real:
    """A floating-point type of the generated module.

    Attributes
    ----------
    name : the registry key and ``--real`` value (``double``, ``float``).
    c_type : the C type.
    libm_suffix : suffix of the libm functions of this type (``f`` for ``expf``).
    dtype : the numpy dtype of the same type.
    prefix_suffix : appended to a module's prefix, so that modules of both types link into one program.
    own_math : the libm functions (double names) the kernels of this type compute with the
        generator's own code (``templates/mathf.c.in``: ``sin`` -> ``casadi_mathf_sin``) rather
        than call from the target's C library.
    fpu_math : the libm functions (double names) that are one FPU instruction where the target
        has one, the C library's function elsewhere (``templates/fpu_<name>f.c.in``: ``sqrt`` ->
        ``casadi_fpu_sqrtf``, VSQRT.F32 on a Cortex-M4F or M7); still listed as libm calls.
    """

    name: str
    c_type: str
    libm_suffix: str
    literal_suffix: str
    dtype: type
    prefix_suffix: str
    own_math: tuple[str, ...] = ()
    fpu_math: tuple[str, ...] = ()

    def literal(self, v: float) -> str:
        """A C literal of this type that round-trips ``v`` rounded to the type (shortest repr)."""
        x = self.dtype(v)
        if not np.isfinite(x):
            raise CodegenError(f"cannot write {float(v)!r} as a C {self.c_type} constant (not finite in {self.c_type})")
        if self.dtype is np.float64:
            text = repr(float(x))
            if "e" not in text and "." not in text:
                text += ".0"
            return text
        text = np.format_float_scientific(x, unique=True)
        return text + self.literal_suffix

    def libm(self, name: str) -> str:
        """The libm function ``name`` of this type (``exp`` -> ``expf``)."""
        return name + self.libm_suffix


#: The floating-point types a module can be generated in, by name.
REALS = MappingProxyType({r.name: r for r in (
    Real(name="double", c_type="double", libm_suffix="", literal_suffix="", dtype=np.float64, prefix_suffix=""),
    Real(name="float", c_type="float", libm_suffix="f", literal_suffix="f", dtype=np.float32,
         prefix_suffix="_f32", own_math=("cos", "exp", "expm1", "sin"), fpu_math=("sqrt",)),
)})


def real_type(name: str) -> Real:
    """The :class:`Real` called ``name``; :class:`CodegenError` naming the allowed ones otherwise."""
    try:
        return REALS[name]
    except KeyError:
        raise CodegenError(f"real type {name!r}: allowed {', '.join(REALS)}") from None


def libm_calls(text: str) -> tuple[str, ...]:
    """The libm functions (double names) called in C ``text``, sorted."""
    return tuple(sorted({m.group(1) for m in _CALL.finditer(text)}))


def libm_declarations(names: tuple[str, ...], real: Real) -> str:
    """C prototypes of the libm functions ``names`` in ``real``'s type."""
    t = real.c_type
    return "".join(f"{t} {real.libm(name)}({', '.join([t] * LIBM_FUNCTIONS[name])});\n" for name in names)


_TRIG = re.compile(r"^  (a\d+)=casadi_mathf_(sin|cos)\((a\d+)\);$")
_ASSIGNED = re.compile(r"^  (a\d+)=")
_READ = re.compile(r"^  a\d+=(arg\[\d+\]\[\d+\]);$")


def fuse_sincos(text: str) -> str:
    """Kernel code with the own math's ``casadi_mathf_sin`` and ``casadi_mathf_cos`` of one value
    in one call: the first of the two, ``a5=casadi_mathf_sin(a2);``, becomes
    ``a5=casadi_mathf_sincos(a2, &fjrm_sc0);`` (or ``fjrm_sc0=casadi_mathf_sincos(a2, &a5);``
    for a cos first) after a declaration of ``fjrm_sc0``, and the second takes the other result,
    ``a9=fjrm_sc0;``.  The same bits (``casadi_mathf_sincos`` takes both functions' branches) for
    one reduction instead of two: the nominal model, eq. (1), takes both of each joint angle
    (issue 35).  Within straight-line code: a line that is not one assignment forgets the
    calls seen; a value is the same while no assignment to its local comes between, or when
    both locals were read from the same input entry (``codegen.pipeline.reread_inputs``)."""
    lines = text.splitlines(keepends=True)
    value: dict[str, tuple] = {}                   # local -> what it holds: an input entry, or (local, version)
    count = 0
    seen: dict[tuple, int] = {}                    # (value, sin|cos) -> line
    pairs: list[tuple[int, int]] = []
    for k, line in enumerate(lines):
        body = line.rstrip("\n")
        m = _TRIG.match(body)
        if m is not None:
            key = value.setdefault(m.group(3), ("local", m.group(3), -1))
            other = seen.pop((key, "cos" if m.group(2) == "sin" else "sin"), None)
            if other is not None:
                pairs.append((other, k))
            else:
                seen[(key, m.group(2))] = k
        a = _ASSIGNED.match(body)
        if a is not None:
            entry = _READ.match(body)
            count += 1
            value[a.group(1)] = ("input", entry.group(1)) if entry is not None else ("local", a.group(1), count)
            continue
        if not body.startswith("  res["):
            seen.clear()
            value.clear()
    for n, (first, second) in enumerate(pairs):
        f, s = _TRIG.match(lines[first].rstrip("\n")), _TRIG.match(lines[second].rstrip("\n"))
        tmp = f"fjrm_sc{n}"
        if f.group(2) == "sin":
            call = f"  {f.group(1)}=casadi_mathf_sincos({f.group(3)}, &{tmp});\n"
        else:
            call = f"  {tmp}=casadi_mathf_sincos({f.group(3)}, &{f.group(1)});\n"
        lines[first] = f"  casadi_real {tmp};\n" + call
        lines[second] = f"  {s.group(1)}={tmp};\n"
    return "".join(lines)


def convert_kernels(text: str, real: Real) -> tuple[str, tuple[str, ...]]:
    """CasADi-generated kernel code (generated with ``include_math=False``) in ``real``'s type:
    literals and libm calls converted, the functions of ``real.own_math`` computed by the
    generator's own code (``templates/mathf.c.in``, inserted once), and the libm functions it
    still calls declared after the ``casadi_int`` definition.  Returns (text, the libm functions
    still called, double names)."""
    calls = libm_calls(text)
    own = tuple(name for name in calls if name in real.own_math)
    fpu = tuple(name for name in calls if name in real.fpu_math)
    libm = tuple(name for name in calls if name not in own)
    # CasADi's if_else tests a real as a condition; say "!= 0" so that no real is converted to
    # a truth value (clang's -Wfloat-conversion); NaN is "true" either way, so nothing changes.
    text = _COND.sub(lambda m: f"({m.group(1)}!=0?", text)
    text = _NOT.sub(lambda m: f"({m.group(1)}==0)", text)
    if real.libm_suffix or own or fpu:
        text = _CALL.sub(lambda m: (f"casadi_mathf_{m.group(1)}" if m.group(1) in own else
                                    f"casadi_fpu_{real.libm(m.group(1))}" if m.group(1) in fpu else
                                    real.libm(m.group(1))) + "(", text)
    if "sin" in own and "cos" in own:
        text = fuse_sincos(text)
    if real.literal_suffix:
        text = _LITERAL.sub(lambda m: real.literal(float(m.group(1))), text)
        left = _ANY_DOUBLE.search(text)
        if left is not None:     # a constant form this transform does not know: refuse, never promote
            raise CodegenError(f"convert_kernels: cannot convert the constant {left.group(0)!r} to {real.c_type}")
    anchor = "#ifndef casadi_int\n#define casadi_int long long int\n#endif\n"
    if anchor not in text:
        raise CodegenError("convert_kernels: the casadi_int definition was not found in the generated code")
    decl = ("\n/* libm functions the kernels call, declared here so that no C library header is needed\n"
            " * (bare-metal targets); link with the target's libm (docs/deployment.md). */\n"
            + libm_declarations(tuple(name for name in libm if name not in fpu), real))
    for name in fpu:
        decl += render(FPU_TEMPLATES[real.libm(name)])
    if own:
        if real.c_type != "float":
            raise CodegenError(f"convert_kernels: the generator's own math is single precision, not {real.c_type}")
        decl += render("mathf.c.in")
    return text.replace(anchor, anchor + decl, 1), libm
