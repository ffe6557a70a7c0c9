"""An interval evaluator of CasADi SX Functions in ball arithmetic (python-flint's arb).

The Function's algorithm (its instruction list, ``f.instruction_id`` and friends) is replayed
with every value an arb ball: a midpoint and a radius such that the exact real result of the
operation on any reals inside the argument balls lies inside the result ball (arb rounds
outward).  Given input boxes, every output ball then contains the output of the expression
graph at every point of the box, evaluated in exact real arithmetic with the graph's double
constants (a certificate covers that graph, not a rounding of it: docs/verification.md
"Certified bounds").

The forward mode carries dual balls (value, gradient) for the gradients with respect to
chosen inputs.  Rules:

- an operation the evaluator does not know (``OP_CALL``, ``OP_FMOD``, ...) is an error
  (:class:`IntervalError`), never a guess;
- a comparison or a logical operation that may go either way inside the box gives the ball
  [0, 1]; a branch (``if_else``), ``fabs``, ``sign``, ``fmin``, ``fmax``, ``copysign``,
  ``floor`` or ``ceil`` whose choice may switch inside the box takes the union of both choices
  for the value;
- the derivative of every such switch is **poisoned** (NaN) when the switch may flip inside the
  box and its inputs depend on a seeded variable: the function need not be continuous there,
  so no derivative ball encloses its difference quotients (the mean-value form must not be
  used).  A switch decided over the whole box is locally constant: derivative 0 (or the chosen
  branch's).  A switch whose inputs depend on no seeded variable is constant along the seeded
  directions: an undecided ``if_else`` then takes the union of its branch's derivative and 0;
- ``atan2(y, x)`` jumps by 2 pi across its cut {x <= 0, y = 0}: its derivative is poisoned on
  a box that may meet the cut (the value ball is arb's, which covers both sides);
- every rule is fuzzed against mpmath at high precision (tests/verification/test_interval_fuzz.py).

python-flint is an optional dependency (the ``certify`` extra): it is imported inside the
functions that need it, and :func:`require_flint` says so in one line when it is missing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import casadi as ca

__all__ = ["IntervalError", "FlintMissing", "require_flint", "Compiled", "compile_sx", "replay", "ball",
           "interval_ball", "evaluate", "evaluate_dual", "centred_form", "Dual", "SWITCHES", "switches"]


class IntervalError(ValueError):
    """An instruction the evaluator cannot enclose (an unknown operation, an MX Function)."""


class FlintMissing(RuntimeError):
    """python-flint (the ``certify`` extra) is not installed."""


def require_flint():
    """The ``flint`` module, or :class:`FlintMissing` with the one line that says how to get it."""
    try:
        # optional dependency: the certify extra (pip install 'fjrm-cg[certify]')
        import flint
    except ImportError as exc:
        raise FlintMissing("--certify needs python-flint: pip install 'fjrm-cg[certify]' "
                           "(or pip install 'python-flint>=0.6')") from exc
    return flint


def ball(x: float, rad: float = 0.0):
    """An arb ball with midpoint ``x`` (a double, taken exactly) and radius ``rad``."""
    arb = require_flint().arb
    return arb(x) if rad == 0.0 else arb(x, rad)


def interval_ball(lo: float, hi: float):
    """The smallest arb ball (in arb's representation) containing the closed interval [lo, hi]."""
    arb = require_flint().arb
    if not lo <= hi:
        raise ValueError(f"interval_ball: lo = {lo!r} > hi = {hi!r}")
    return arb(lo).union(arb(hi))


# The operation codes, by name (CasADi's casadi.OP_*).
_UNARY = ("NEG", "EXP", "LOG", "SQRT", "SQ", "TWICE", "SIN", "COS", "TAN", "ASIN", "ACOS", "ATAN", "SINH",
          "COSH", "TANH", "ASINH", "ACOSH", "ATANH", "INV", "FABS", "SIGN", "NOT", "EXPM1", "LOG1P", "ASSIGN",
          "FLOOR", "CEIL")
#: The operations that can switch (jump or kink) inside a box: their derivative is poisoned there.
SWITCHES = ("FABS", "SIGN", "NOT", "FLOOR", "CEIL", "FMIN", "FMAX", "LT", "LE", "EQ", "NE", "AND", "OR",
            "IF_ELSE_ZERO", "COPYSIGN", "ATAN2")
_BINARY = ("ADD", "SUB", "MUL", "DIV", "POW", "CONSTPOW", "FMIN", "FMAX", "LT", "LE", "EQ", "NE", "AND", "OR",
           "IF_ELSE_ZERO", "ATAN2", "HYPOT", "COPYSIGN")
_OPS = {getattr(ca, f"OP_{name}"): name for name in _UNARY + _BINARY + ("CONST", "INPUT", "OUTPUT")}


@dataclass(frozen=True)
class Compiled:
    """A Function's instruction list, decoded once: (operation name, inputs, outputs, constant)
    per instruction, with the sizes and sparsities of its inputs and outputs."""

    name: str
    program: tuple[tuple[str, tuple[int, ...], tuple[int, ...], float], ...]
    n_work: int
    in_nz: tuple[tuple[int, ...], ...]      # dense index of each nonzero of each input
    in_numel: tuple[int, ...]
    out_nz: tuple[tuple[int, ...], ...]
    out_numel: tuple[int, ...]


def compile_sx(f: ca.Function) -> Compiled:
    """Decode an SX Function's algorithm; an unknown operation is an :class:`IntervalError`
    naming it (raised here, before any evaluation)."""
    if not f.is_a("SXFunction"):
        raise IntervalError(f"{f.name()}: the interval evaluator takes SX Functions only (got {f.class_name()})")
    prog = []
    n_work = 0
    names = {v: k[3:] for k, v in vars(ca).items() if k.startswith("OP_") and isinstance(v, int)}
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        if op not in _OPS:
            raise IntervalError(f"{f.name()}: instruction {k} is OP_{names.get(op, op)}, which the interval "
                                "evaluator does not enclose")
        name = _OPS[op]
        ins = tuple(int(i) for i in f.instruction_input(k))
        outs = tuple(int(i) for i in f.instruction_output(k))
        const = float(f.instruction_constant(k)) if name == "CONST" else 0.0
        prog.append((name, ins, outs, const))
        work = outs if name != "OUTPUT" else ()
        work += ins if name not in ("INPUT", "CONST") else ()
        if work:
            n_work = max(n_work, max(work) + 1)
    in_nz = tuple(tuple(int(i) for i in f.sparsity_in(i).find()) for i in range(f.n_in()))
    out_nz = tuple(tuple(int(i) for i in f.sparsity_out(i).find()) for i in range(f.n_out()))
    return Compiled(name=f.name(), program=tuple(prog), n_work=n_work, in_nz=in_nz,
                    in_numel=tuple(f.numel_in(i) for i in range(f.n_in())), out_nz=out_nz,
                    out_numel=tuple(f.numel_out(i) for i in range(f.n_out())))


def switches(f) -> tuple[str, ...]:
    """The switching operations (:data:`SWITCHES`) in the graph of ``f``, in order of first use."""
    c = _as_compiled(f)
    return tuple(dict.fromkeys(name for name, *_ in c.program if name in SWITCHES))


def _as_compiled(f) -> Compiled:
    return f if isinstance(f, Compiled) else compile_sx(f)


# ---- plain balls ----------------------------------------------------------------------------------

def _cmp(arb, a, b, op: str):
    if op == "LT":
        yes, no = a < b, a >= b
    elif op == "LE":
        yes, no = a <= b, a > b
    elif op == "EQ":
        yes, no = (a == b), (a != b)
    else:
        yes, no = (a != b), (a == b)
    if yes:
        return arb(1)
    if no:
        return arb(0)
    return arb(0).union(arb(1))


def _decided(arb, c):
    """1 or 0 when the condition ball is certainly nonzero or certainly zero, else None."""
    if c.is_zero():
        return 0
    if not c.contains(0):
        return 1
    return None


def _unary(arb, name: str, a):
    if name == "NEG":
        return -a
    if name == "ASSIGN":
        return a
    if name == "SQ":
        return a * a if not a.contains(0) else _square(arb, a)
    if name == "TWICE":
        return 2 * a
    if name == "INV":
        return 1 / a
    if name == "FABS":
        if a >= 0:
            return a
        if a <= 0:
            return -a
        return arb(0).union(a.abs_upper())
    if name == "SIGN":
        if a > 0:
            return arb(1)
        if a < 0:
            return arb(-1)
        if a.is_zero():
            return arb(0)
        return arb(-1).union(arb(1))
    if name == "NOT":
        d = _decided(arb, a)
        return arb(0).union(arb(1)) if d is None else arb(1 - d)
    if name in ("FLOOR", "CEIL"):
        if not a.is_finite():
            return arb("nan")
        lo, hi = _ends(arb, a)
        f = (lambda v: v.floor()) if name == "FLOOR" else (lambda v: v.ceil())
        return f(lo).union(f(hi))
    if name == "EXPM1":
        return a.expm1()
    if name == "LOG1P":
        return a.log1p()
    return getattr(a, name.lower())()


def _ends(arb, a):
    """The exact end points of the ball a, as exact arb values."""
    return a.lower(), a.upper()


def _square(arb, a):
    """a^2 for a ball that contains 0: [0, max|a|^2] (tighter than a * a)."""
    return arb(0).union(a.abs_upper() ** 2)


def _binary(arb, name: str, a, b):
    if name == "ADD":
        return a + b
    if name == "SUB":
        return a - b
    if name == "MUL":
        return a * b
    if name == "DIV":
        return a / b
    if name in ("POW", "CONSTPOW"):
        if b.is_exact() and b.is_integer():
            k = int(b.unique_fmpz())
            if k == 2:
                return _square(arb, a) if a.contains(0) else a * a
            if k >= 0:
                return a ** k
        return a ** b
    if name == "FMIN":
        return a.min(b)
    if name == "FMAX":
        return a.max(b)
    if name in ("LT", "LE", "EQ", "NE"):
        return _cmp(arb, a, b, name)
    if name in ("AND", "OR"):
        da, db = _decided(arb, a), _decided(arb, b)
        if name == "AND":
            if da == 0 or db == 0:
                return arb(0)
            if da == 1 and db == 1:
                return arb(1)
        else:
            if da == 1 or db == 1:
                return arb(1)
            if da == 0 and db == 0:
                return arb(0)
        return arb(0).union(arb(1))
    if name == "IF_ELSE_ZERO":
        d = _decided(arb, a)
        if d == 1:
            return b
        if d == 0:
            return arb(0)
        return arb(0).union(b)
    if name == "ATAN2":
        return arb.atan2(a, b)
    if name == "HYPOT":
        return (a * a + b * b).sqrt()
    if name == "COPYSIGN":
        if b >= 0:
            return _unary(arb, "FABS", a)
        if b < 0:
            return -_unary(arb, "FABS", a)
        m = _unary(arb, "FABS", a)
        return m.union(-m)
    raise IntervalError(f"no rule for OP_{name}")    # unreachable: _OPS lists the rules


def replay(c: Compiled, args: Sequence[Sequence], unary, binary, const) -> list[list]:
    """Walk the instruction list of ``c`` once with values of any arithmetic: ``const(k)`` makes a
    constant from the double ``k``, ``unary(name, a)`` and ``binary(name, a, b)`` apply operation
    ``name`` (the names of ``_OPS``).  The one instruction walker of the ball evaluator here and
    the exact rational one (:mod:`verification.exact`).

    Returns
    -------
    list of lists
        The nonzeros of each output, in order (``None`` for a nonzero no instruction wrote).
    """
    if len(args) != len(c.in_nz):
        raise ValueError(f"{c.name}: {len(args)} inputs given, {len(c.in_nz)} expected")
    for i, (a, n) in enumerate(zip(args, c.in_numel)):
        if len(a) != n:
            raise ValueError(f"{c.name}: input {i} has {len(a)} entries, {n} expected")
    w = [None] * c.n_work
    outs = [[None] * len(nz) for nz in c.out_nz]
    for name, ins, o, k in c.program:
        if name == "CONST":
            w[o[0]] = const(k)
        elif name == "INPUT":
            w[o[0]] = args[ins[0]][c.in_nz[ins[0]][ins[1]]]
        elif name == "OUTPUT":
            outs[o[0]][o[1]] = w[ins[0]]
        elif len(ins) == 1 or name in _UNARY:
            w[o[0]] = unary(name, w[ins[0]])
        else:
            w[o[0]] = binary(name, w[ins[0]], w[ins[1]])
    return outs


def _dense(c: Compiled, outs, zero) -> list[list]:
    res = []
    for nz, n, vals in zip(c.out_nz, c.out_numel, outs):
        full = [zero] * n
        for j, v in zip(nz, vals):
            full[j] = v if v is not None else zero
        res.append(full)
    return res


def evaluate(f, args: Sequence[Sequence]) -> list[list]:
    """Every output of ``f`` (dense, column-major) as arb balls, for inputs given as sequences
    of arb balls (one per entry, column-major); each ball contains the exact value of the
    expression graph for every input inside the input balls.

    Parameters
    ----------
    f : casadi.Function or Compiled
        An SX Function (compiled by :func:`compile_sx` when it is not yet).
    args : sequence of sequences of arb
    """
    c = _as_compiled(f)
    arb = require_flint().arb
    outs = replay(c, args, lambda n, a: _unary(arb, n, a), lambda n, a, b: _binary(arb, n, a, b), lambda k: arb(k))
    return _dense(c, outs, arb(0))


# ---- dual balls -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Dual:
    """A value ball and its gradient balls (one per seeded variable; ``None``: zero)."""

    v: object
    d: tuple | None


def _poison(arb, a: Dual, b: Dual | None = None) -> tuple | None:
    m = len(a.d) if a.d is not None else (len(b.d) if b is not None and b.d is not None else 0)
    if m == 0:
        return None
    return tuple(arb("nan") for _ in range(m))


def _lin(da, ca_, db=None, cb=None):
    """ca_ da + cb db for gradient tuples (None is zero)."""
    if da is None and db is None:
        return None
    if db is None:
        return tuple(ca_ * x for x in da)
    if da is None:
        return tuple(cb * x for x in db)
    return tuple(ca_ * x + cb * y for x, y in zip(da, db))


def _dual_unary(arb, name: str, a: Dual) -> Dual:
    v = _unary(arb, name, a.v)
    x = a.v
    if name in ("NOT", "SIGN", "FLOOR", "CEIL"):     # piecewise constant: 0 where decided, else a jump
        if name == "NOT":
            flips = _decided(arb, x) is None
        elif name == "SIGN":
            flips = x.contains(0) and not x.is_zero()
        else:
            flips = not (v.is_exact() and v.is_finite())   # one integer over the whole box
        return Dual(v, _poison(arb, a) if flips else None)
    if a.d is None:
        return Dual(v, None)
    if name == "NEG":
        return Dual(v, _lin(a.d, arb(-1)))
    if name == "ASSIGN":
        return Dual(v, a.d)
    if name == "FABS":
        if x > 0:
            return Dual(v, a.d)
        if x < 0:
            return Dual(v, _lin(a.d, arb(-1)))
        return Dual(v, _poison(arb, a))
    deriv = {
        "SQ": lambda: 2 * x, "TWICE": lambda: arb(2), "INV": lambda: -1 / (x * x), "EXP": lambda: v,
        "EXPM1": lambda: v + 1, "LOG": lambda: 1 / x, "LOG1P": lambda: 1 / (1 + x), "SQRT": lambda: 1 / (2 * v),
        "SIN": lambda: x.cos(), "COS": lambda: -x.sin(), "TAN": lambda: 1 + v * v,
        "ASIN": lambda: 1 / (1 - x * x).sqrt(), "ACOS": lambda: -1 / (1 - x * x).sqrt(),
        "ATAN": lambda: 1 / (1 + x * x), "SINH": lambda: x.cosh(), "COSH": lambda: x.sinh(),
        "TANH": lambda: 1 - v * v, "ASINH": lambda: 1 / (x * x + 1).sqrt(), "ACOSH": lambda: 1 / (x * x - 1).sqrt(),
        "ATANH": lambda: 1 / (1 - x * x),
    }[name]()
    return Dual(v, _lin(a.d, deriv))


def _dual_binary(arb, name: str, a: Dual, b: Dual) -> Dual:
    v = _binary(arb, name, a.v, b.v)
    x, y = a.v, b.v
    if name in ("LT", "LE", "EQ", "NE", "AND", "OR"):   # 0/1: constant where decided, a jump where not
        return Dual(v, None if _decided(arb, v) is not None else _poison(arb, a, b))
    if name == "ADD":
        return Dual(v, _lin(a.d, arb(1), b.d, arb(1)))
    if name == "SUB":
        return Dual(v, _lin(a.d, arb(1), b.d, arb(-1)))
    if name == "MUL":
        return Dual(v, _lin(a.d, y, b.d, x))
    if name == "DIV":
        return Dual(v, _lin(a.d, 1 / y, b.d, -v / y))
    if name in ("POW", "CONSTPOW"):
        db = None
        if b.d is not None:
            db = b.d if not all(g.is_zero() for g in b.d) else None
        dx = y * (x ** (y - 1)) if not (y.is_exact() and y.is_integer()) else \
            (y * _binary(arb, "POW", x, y - 1) if int(y.unique_fmpz()) != 0 else arb(0))
        return Dual(v, _lin(a.d, dx, db, v * x.log() if db is not None else None))
    if name in ("FMIN", "FMAX"):
        first = (x <= y) if name == "FMIN" else (x >= y)
        second = (x > y) if name == "FMIN" else (x < y)
        if first:
            return Dual(v, a.d)
        if second:
            return Dual(v, b.d)
        return Dual(v, _poison(arb, a, b))
    if name == "IF_ELSE_ZERO":
        d = _decided(arb, x)
        if d == 1:
            return Dual(v, b.d)
        if d == 0:
            return Dual(v, None)
        if a.d is not None:       # the condition moves with a seeded variable: a jump inside the box
            return Dual(v, _poison(arb, a, b))
        # the condition is constant along the seeded directions: either branch's derivative
        return Dual(v, None if b.d is None else tuple(g.union(arb(0)) for g in b.d))
    if name == "ATAN2":       # atan2(a, b): d = (b da - a db)/(a^2 + b^2); here x = a, y = b
        if x.contains(0) and not y > 0:
            return Dual(v, _poison(arb, a, b))      # the box may meet the cut {second <= 0, first = 0}
        r = x * x + y * y
        return Dual(v, _lin(a.d, y / r, b.d, -x / r))
    if name == "HYPOT":
        return Dual(v, _lin(a.d, x / v, b.d, y / v))
    if name == "COPYSIGN":
        if (x > 0 or x < 0) and (y >= 0 or y < 0):
            s = arb(1) if ((x > 0) == (y >= 0)) else arb(-1)
            return Dual(v, _lin(a.d, s))
        return Dual(v, _poison(arb, a, b))
    raise IntervalError(f"no derivative rule for OP_{name}")


def evaluate_dual(f, args: Sequence[Sequence], seeds: Sequence[tuple[int, int]]) -> tuple[list[list], list[list]]:
    """Outputs of ``f`` and their gradients with respect to the input entries ``seeds``
    ((input index, entry index) pairs), in dual balls over the input balls ``args``.

    Returns
    -------
    values : list of lists of arb, as :func:`evaluate`
    gradients : list of lists of tuples of arb, one tuple (len(seeds),) per output entry; a
        derivative whose branch may switch inside the box is NaN (poisoned: no enclosure).
    """
    c = _as_compiled(f)
    arb = require_flint().arb
    m = len(seeds)
    where = {s: k for k, s in enumerate(seeds)}
    dargs = []
    for i, a in enumerate(args):
        row = []
        for j, x in enumerate(a):
            k = where.get((i, j))
            row.append(Dual(x, None if k is None else tuple(arb(1) if kk == k else arb(0) for kk in range(m))))
        dargs.append(row)
    outs = replay(c, dargs, lambda n, a: _dual_unary(arb, n, a), lambda n, a, b: _dual_binary(arb, n, a, b),
                lambda k: Dual(arb(k), None))
    zero = Dual(arb(0), None)
    dense = _dense(c, outs, zero)
    values = [[d.v for d in row] for row in dense]
    grads = [[d.d if d.d is not None else tuple(arb(0) for _ in range(m)) for d in row] for row in dense]
    return values, grads


def centred_form(f, lo: Sequence[float], hi: Sequence[float], *, output: int = 0,
                 point_gradient: bool = False) -> list:
    """The mean-value (centred) enclosure of output ``output`` of a one-input Function over the
    box [lo, hi]: f(c) + sum_k df/dx_k(box) [lo_k - c_k, hi_k - c_k], c the box's centre.

    Tighter than plain interval evaluation on small boxes (its excess width is second order).
    ``point_gradient`` uses df/dx at c instead of over the box: that drops the remainder of
    the Taylor expansion, which is wrong (it does not enclose); it exists so that the tests can
    show that the containment test catches a dropped remainder.
    """
    c = _as_compiled(f)
    arb = require_flint().arb
    n = len(lo)
    centre = [0.5 * (a + b) for a, b in zip(lo, hi)]
    fc = evaluate(c, [[arb(x) for x in centre]])[output]
    box = [[arb(x) for x in centre]] if point_gradient else [[interval_ball(a, b) for a, b in zip(lo, hi)]]
    _, grads = evaluate_dual(c, box, [(0, k) for k in range(n)])
    out = []
    for j, v in enumerate(fc):
        acc = v
        for k in range(n):
            acc = acc + grads[output][j][k] * (interval_ball(lo[k], hi[k]) - arb(centre[k]))
        out.append(acc)
    return out
