"""Parameter declarations: each field of a parameter record is declared once, here derived from.

A record field is declared with :func:`param`, which stores a :class:`Param` in the
field's metadata: its :class:`Kind` (a real number, a per-joint vector, a count, a span,
per-joint sinusoid terms, a nested record, a text), a one-line doc, unit, paper equation,
bounds and their strictness, and whether it is an entry of the controller's runtime
parameter vector.  Everything else is derived from these declarations:

- validation (:class:`Record`, run by ``__post_init__``), with messages that name the
  field and its allowed range;
- the runtime parameter vector's blocks, docs and bound guard
  (:class:`~symbolic.controller.ParamVector`) and its defaults (:func:`runtime_values`),
  hence the C header offsets, their comments and the manifest;
- the strict reading of a mapping (a parsed TOML table) into a record
  (:func:`record_from_mapping`) and the writing of a record back (:func:`record_to_mapping`);
- the symbols of the gain conditions (``verification.conditions``) and the README's
  parameter table (:func:`parameter_table`).

Pure functions, no I/O.
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Mapping, Sequence

from .errors import ParameterError

__all__ = ["Kind", "REAL", "PER_JOINT", "COUNT", "COUNTS", "MAX_COUNTS", "SPAN", "TermsKind", "TEXT", "RecordKind", "VectorKind", "ChoiceKind", "TrajectoryKind", "OptionalRealKind", "NamesKind", "OptionalNameKind", "Alias",
           "Param", "param", "declared", "declarations", "Record", "runtime_values",
           "record_from_mapping", "record_to_mapping", "parameter_table",
           "vector_doc", "RecordSymbols"]


def _number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _as_float(where: str, value: object) -> float:
    """A parsed TOML number as a float; an integer beyond the double range is an error."""
    try:
        return float(value)  # type: ignore[arg-type]
    except OverflowError:
        raise ParameterError(f"{where}: {str(value)[:20]}... is too large for a double (|x| < 1.8e308)") from None


def _type_name(value: object) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    if isinstance(value, (set, frozenset)):
        return "a set"
    if _number(value):
        return "a number"
    return type(value).__name__


class Kind:
    """How a declared field is stored, checked, read and written (one object per kind)."""

    name = "kind"
    #: Entries in the runtime parameter vector for ``n`` joints (None: not a vector entry).
    per_joint = False

    def size(self, n: int) -> int:
        return n if self.per_joint else 1

    def coerce(self, owner: str, name: str, value: object, p: "Param") -> object:
        """The stored value of a field given ``value`` (in Python), or ParameterError."""
        raise NotImplementedError

    def joints(self, value: object) -> int | None:
        """The number of joints a stored value has (None: not per joint)."""
        return None

    def read(self, where: str, value: object, p: "Param", n: int | None) -> object:
        """The Python value for a parsed TOML value (strict types), or ParameterError."""
        raise NotImplementedError

    def write(self, value: object) -> object:
        """The TOML value of a stored value."""
        return value

    def expected(self, p: "Param", n: int | None) -> str:
        return self.name

    def entries(self, value: object) -> list[float]:
        """The runtime vector entries of a stored value."""
        return [float(value)] if not self.per_joint else [float(v) for v in value]  # type: ignore[union-attr]


def _sequence(label: str, value: object, what: str) -> tuple:
    """``value`` as a tuple if it is an ordered sequence (list, tuple, array); strings, tables
    and sets are not (a string would be split into characters, a set has no order)."""
    if isinstance(value, (str, bytes, Mapping, set, frozenset)) or not hasattr(value, "__len__"):
        raise ParameterError(f"{label}: expected {what}, got {value!r}")
    try:
        return tuple(value)  # type: ignore[arg-type]
    except TypeError:
        raise ParameterError(f"{label}: expected {what}, got {value!r}") from None


def _bound_text(p: "Param") -> str:
    lo = None if p.lower is None else f"{'>' if p.lower_strict else '>='} {p.lower:g}"
    hi = None if p.upper is None else f"{'<' if p.upper_strict else '<='} {p.upper:g}"
    if lo and hi:
        return (f"in {'(' if p.lower_strict else '['}{p.lower:g}, {p.upper:g}{')' if p.upper_strict else ']'}")
    return lo or hi or "finite"


def _check_bounds(label: str, v: float, p: "Param") -> None:
    if not math.isfinite(v):
        raise ParameterError(f"{label} = {v}: must be finite")
    ok_lo = p.lower is None or (v > p.lower if p.lower_strict else v >= p.lower)
    ok_hi = p.upper is None or (v < p.upper if p.upper_strict else v <= p.upper)
    if not (ok_lo and ok_hi):
        raise ParameterError(f"{label} = {v}: must be {_bound_text(p)}")


class _Real(Kind):
    name = "a number"

    def coerce(self, owner, name, value, p):
        if isinstance(value, bool) or isinstance(value, str):
            raise ParameterError(f"{owner}.{name}: expected a number, got {value!r}")
        try:
            v = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ParameterError(f"{owner}.{name}: expected a number, got {value!r}") from None
        _check_bounds(f"{owner}.{name}", v, p)
        return v

    def read(self, where, value, p, n):
        if not _number(value):
            raise ParameterError(f"{where}: expected a number ({_bound_text(p)}), got {_type_name(value)}")
        return _as_float(where, value)

    def expected(self, p, n):
        return f"a number, {_bound_text(p)}"


class OptionalRealKind(_Real):
    """A number, or None (a default that the record derives from other fields)."""

    name = "a number or None"

    def coerce(self, owner, name, value, p):
        return None if value is None else super().coerce(owner, name, value, p)

    def entries(self, value):
        if value is None:
            raise ValueError("an unset optional number has no runtime entry (the record derives it)")
        return [float(value)]


class _PerJoint(Kind):
    name = "a list of numbers, one per joint"
    per_joint = True

    def coerce(self, owner, name, value, p):
        out = _sequence(f"{owner}.{name}", value, "a sequence of numbers, one per joint")
        vals = []
        for i, v in enumerate(out):
            if isinstance(v, (bool, str)):
                raise ParameterError(f"{owner}.{name}[{i}]: expected a number, got {v!r}")
            try:
                fv = float(v)
            except (TypeError, ValueError):
                raise ParameterError(f"{owner}.{name}[{i}]: expected a number, got {v!r}") from None
            vals.append(fv)
        for i, fv in enumerate(vals):      # entries count from 0 as in the file's list; joints from 1
            _check_bounds(f"{owner}.{name}[{i}] (joint {i + 1})", fv, p)
        return tuple(vals)

    def joints(self, value):
        return len(value)  # type: ignore[arg-type]

    def read(self, where, value, p, n):
        if _number(value):          # a scalar is broadcast to every joint
            if n is None:
                raise ParameterError(f"{where}: expected a list of numbers, one per joint (this key fixes the "
                                     "number of joints, so it cannot be one number for all), got a number")
            return (_as_float(where, value),) * n
        if not isinstance(value, list):
            raise ParameterError(f"{where}: expected {self.expected(p, n)}, got {_type_name(value)}")
        for i, v in enumerate(value):
            if not _number(v):
                raise ParameterError(f"{where}[{i}]: expected a number, got {_type_name(v)}")
        if n is None and not value:
            raise ParameterError(f"{where}: expected a list of numbers, one per joint (at least one joint), "
                                 "got an empty list")
        if n is not None and len(value) != n:
            raise ParameterError(f"{where}: expected {self.expected(p, n)}, got a list of {len(value)}")
        return tuple(_as_float(f"{where}[{i}]", v) for i, v in enumerate(value))

    def write(self, value):
        return list(value)  # type: ignore[call-overload]

    def expected(self, p, n):
        if n is None:
            return f"a list of numbers, one per joint, each {_bound_text(p)}"
        return f"a list of {n} numbers, one per joint, {_bound_text(p)} (or one number for all)"


class _Count(Kind):
    name = "an integer"

    def coerce(self, owner, name, value, p):
        if (isinstance(value, bool) or not isinstance(value, int) or (p.lower is not None and value < p.lower)
                or (p.upper is not None and value > p.upper)):
            raise ParameterError(f"{owner}.{name} = {value!r}: must be {self.expected(p, None)}")
        return value

    def read(self, where, value, p, n):
        if isinstance(value, bool) or not isinstance(value, int):
            got = f"{value!r} (not an integer)" if isinstance(value, float) else _type_name(value)
            raise ParameterError(f"{where}: expected {self.expected(p, n)}, got {got}")
        return value

    def expected(self, p, n):
        return f"an integer >= {p.lower:g}" + (f" and <= {p.upper:g}" if p.upper is not None else "")

    def entries(self, value):
        return [float(value)]  # type: ignore[arg-type]


class _Span(Kind):
    name = "a list [low, high]"

    def coerce(self, owner, name, value, p):
        raw = _sequence(f"{owner}.{name}", value, "a sequence (low, high)")
        if any(isinstance(v, (bool, str)) for v in raw):
            raise ParameterError(f"{owner}.{name}: expected two numbers (low, high), got {value!r}")
        try:
            span = tuple(float(v) for v in raw)
        except (TypeError, ValueError):
            raise ParameterError(f"{owner}.{name}: expected two numbers (low, high), got {value!r}") from None
        for i, v in enumerate(span):
            if not math.isfinite(v):
                raise ParameterError(f"{owner}.{name}[{i}] = {v}: must be finite")
        if len(span) != 2 or not span[0] <= span[1]:
            raise ParameterError(f"{owner}.{name} = {span}: must be (low, high) with low <= high")
        return span

    def read(self, where, value, p, n):
        if not isinstance(value, list) or len(value) != 2:
            raise ParameterError(f"{where}: expected a list of two numbers [low, high], got {_type_name(value)}")
        for i, v in enumerate(value):
            if not _number(v):
                raise ParameterError(f"{where}[{i}]: expected a number, got {_type_name(v)}")
        return tuple(_as_float(f"{where}[{i}]", v) for i, v in enumerate(value))

    def write(self, value):
        return list(value)  # type: ignore[call-overload]

    def expected(self, p, n):
        return "a list [low, high] with low <= high"


class _Text(Kind):
    name = "a string"

    def coerce(self, owner, name, value, p):
        if not isinstance(value, str) or not value:
            raise ParameterError(f"{owner}.{name} = {value!r}: must be a non-empty string")
        return value

    def read(self, where, value, p, n):
        if not isinstance(value, str):
            raise ParameterError(f"{where}: expected a string, got {_type_name(value)}")
        return value

    def expected(self, p, n):
        return "a string"


class TrajectoryKind(Kind):
    """Rows [t, v_1, ..., v_n] of a sampled trajectory: at least four, t strictly increasing,
    every entry finite (a CSV's, or a TOML list of lists)."""

    name = "a list of rows [t, value per joint], t strictly increasing"

    def coerce(self, owner, name, value, p):
        if value is None:       # an optional trajectory not given
            return None
        rows = _sequence(f"{owner}.{name}", value, "a sequence of rows [t, value per joint]")
        out = []
        for k, row in enumerate(rows):
            r = _sequence(f"{owner}.{name}[{k}]", row, "a row [t, value per joint]")
            if any(isinstance(v, (bool, str)) for v in r):
                raise ParameterError(f"{owner}.{name}[{k}]: expected numbers, got {list(r)!r}")
            try:
                fr = tuple(float(v) for v in r)
            except (TypeError, ValueError):
                raise ParameterError(f"{owner}.{name}[{k}]: expected numbers, got {list(r)!r}") from None
            out.append(fr)
        if len(out) < 4:
            raise ParameterError(f"{owner}.{name}: has {len(out)} rows, at least 4 needed (a cubic spline)")
        width = len(out[0])
        for k, r in enumerate(out):
            if len(r) != width or width < 2:
                raise ParameterError(f"{owner}.{name}[{k}] (row {k + 1}): has {len(r)} entries, expected {max(width, 2)} "
                                     "(t, then one value per joint)")
            if not all(math.isfinite(v) for v in r):
                raise ParameterError(f"{owner}.{name}[{k}] (row {k + 1}): {list(r)}: every entry must be finite")
            if k and not r[0] > out[k - 1][0]:
                raise ParameterError(f"{owner}.{name}[{k}] (row {k + 1}): t = {r[0]:g} s: must be greater than the "
                                     f"previous row's {out[k - 1][0]:g} s")
        return tuple(out)

    def read(self, where, value, p, n):
        if not isinstance(value, list):
            raise ParameterError(f"{where}: expected {self.name}, got {_type_name(value)}")
        return self.coerce(where.rsplit(".", 1)[0], where.rsplit(".", 1)[-1], value, p)

    def write(self, value):
        return [list(r) for r in value]  # type: ignore[union-attr]


class ChoiceKind(_Text):
    """One of a fixed set of names (a scheme of a registry)."""

    def __init__(self, choices: Sequence[str]) -> None:
        self.choices = tuple(choices)
        self.name = "one of: " + ", ".join(self.choices)

    def coerce(self, owner, name, value, p):
        if value not in self.choices:
            raise ParameterError(f"{owner}.{name} = {value!r}: must be {self.name}")
        return value

    def read(self, where, value, p, n):
        if not isinstance(value, str) or value not in self.choices:
            got = repr(value) if isinstance(value, str) else _type_name(value)
            raise ParameterError(f"{where}: expected {self.name}, got {got}")
        return value

    def expected(self, p, n):
        return self.name


class VectorKind(Kind):
    """A fixed-length vector of finite numbers (a point, an axis, rpy angles, an inertia's six entries)."""

    def __init__(self, size: int) -> None:
        self.length = size
        self.name = f"a list of {size} numbers"

    def coerce(self, owner, name, value, p):
        if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != self.length:
            raise ParameterError(f"{owner}.{name}: expected {self.length} numbers, got {value!r}")
        out = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(float(v)):
                raise ParameterError(f"{owner}.{name}: expected {self.length} finite numbers, got {value!r}")
            out.append(float(v))
        return tuple(out)


    def read(self, where, value, p, n):
        if not isinstance(value, list) or not all(_number(v) for v in value):
            raise ParameterError(f"{where}: expected {self.name}, got {_type_name(value)}")
        return self.coerce(where.rsplit(".", 1)[0], where.rsplit(".", 1)[-1], value, p)

    def write(self, value):
        return list(value)  # type: ignore[call-overload]

    def size(self, n: int) -> int:
        return self.length

    def entries(self, value):
        return [float(v) for v in value]  # type: ignore[union-attr]


class OptionalNameKind(Kind):
    """A name, or None; ``what`` says what it names where a file gives it (``"a link's name"``)."""

    name = "a string or None"

    def __init__(self, what: str = "a name") -> None:
        self.what = what

    def coerce(self, owner, name, value, p):
        if value is not None and (not isinstance(value, str) or not value):
            raise ParameterError(f"{owner}.{name} = {value!r}: must be a non-empty string or None")
        return value

    def read(self, where, value, p, n):
        if not isinstance(value, str) or not value:
            raise ParameterError(f"{where}: expected {self.what} (a non-empty string), got {value!r}")
        return value

    def expected(self, p, n):
        return f"{self.what} (a string)"


class NamesKind(Kind):
    """Distinct non-empty names, in order (the active joints of an arm)."""

    name = "a list of distinct names"

    def coerce(self, owner, name, value, p):
        out = _sequence(f"{owner}.{name}", value, "a sequence of names")
        for i, v in enumerate(out):
            if not isinstance(v, str) or not v:
                raise ParameterError(f"{owner}.{name}[{i}] = {v!r}: must be a non-empty string")
        seen = set()
        for v in out:
            if v in seen:
                raise ParameterError(f"{owner}.{name}: '{v}' is listed twice")
            seen.add(v)
        if not out:
            raise ParameterError(f"{owner}.{name}: name at least one")
        return tuple(out)

    def joints(self, value):
        return len(value)  # type: ignore[arg-type]

    def read(self, where, value, p, n):
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise ParameterError(f"{where}: expected a list of names (strings), got {_type_name(value)}")
        return tuple(value)

    def write(self, value):
        return list(value)  # type: ignore[call-overload]


class TermsKind(Kind):
    """Per joint, a sequence of term records (a sum of sinusoids: ``symbolic.params.TERMS``
    holds its ``SinusoidTerm``), each a TOML table of the term's fields."""

    name = "per joint, a list of terms {amplitude, frequency, phase}"
    per_joint = True

    def __init__(self, term: type) -> None:
        self.term = term

    def coerce(self, owner, name, value, p):
        term_name = self.term.__name__
        what = f"one sequence of {term_name} per joint"
        out = tuple(_sequence(f"{owner}.{name}[{i}]", terms, f"a sequence of {term_name}")
                    for i, terms in enumerate(_sequence(f"{owner}.{name}", value, what)))
        for i, terms in enumerate(out):
            for k, term in enumerate(terms):
                if not isinstance(term, self.term):
                    raise ParameterError(f"{owner}.{name}[{i}][{k}]: expected {term_name}, got {term!r}")
        if len(out) < 1:
            raise ParameterError(f"{owner}.{name}: need at least one joint")
        return out

    def joints(self, value):
        return len(value)  # type: ignore[arg-type]

    def read(self, where, value, p, n):
        if not isinstance(value, list):
            raise ParameterError(f"{where}: expected {self.expected(p, n)}, got {_type_name(value)}")
        if n is not None and len(value) != n:
            raise ParameterError(f"{where}: expected {self.expected(p, n)}, got a list of {len(value)}")
        if n is None and not value:
            raise ParameterError(f"{where}: expected {self.expected(p, n)} (at least one joint), got an empty list")
        out = []
        for i, terms in enumerate(value):
            if not isinstance(terms, list):
                raise ParameterError(f"{where}[{i}]: expected a list of terms {{amplitude, frequency, phase}}, "
                                     f"got {_type_name(terms)}")
            out.append(tuple(record_from_mapping(self.term, term, f"{where}[{i}][{k}]", None)
                             for k, term in enumerate(terms)))
        return tuple(out)

    def write(self, value):
        return [[record_to_mapping(t) for t in terms] for terms in value]  # type: ignore[union-attr]

    def expected(self, p, n):
        count = "one list per joint" if n is None else f"{n} lists, one per joint,"
        return f"{count} of terms {{amplitude, frequency, phase}}"


class RecordKind(Kind):
    """A nested record (a TOML table)."""

    name = "a table"

    def __init__(self, cls: type, *, optional: bool = False) -> None:
        self.cls = cls
        self.optional = optional      # None allowed: the owner fills in a default of its own

    def coerce(self, owner, name, value, p):
        if value is None and self.optional:
            return None
        if not isinstance(value, self.cls):
            raise ParameterError(f"{owner}.{name}: expected a {self.cls.__name__}, got {value!r}")
        return value

    def joints(self, value):
        return getattr(value, "n", None)

    def read(self, where, value, p, n):
        return record_from_mapping(self.cls, value, where, n)

    def write(self, value):
        return record_to_mapping(value)

    def expected(self, p, n):
        return f"a table ({self.cls.__name__})"


REAL: Kind = _Real()
PER_JOINT: Kind = _PerJoint()
COUNT: Kind = _Count()
SPAN: Kind = _Span()
TEXT: Kind = _Text()


@dataclass(frozen=True)
class Param:
    """The declaration of one record field.

    Attributes
    ----------
    kind : Kind
    doc : str
        One line, as it appears in the C header and the docs (without the unit).
    unit : str
        SI unit, "" when dimensionless or mixed.
    eq : str
        The paper's equations that use it, e.g. "(49)"; "" for none.
    lower, upper : float or None
        Bounds; ``lower_strict``/``upper_strict`` say whether they are excluded.
    runtime : bool
        An entry of the controller's runtime parameter vector (C ``p``).
    exact : bool
        A plant quantity the controller is taken to know exactly (K, Jm, g): its
        runtime entry is documented without "nominal".
    c_name : str
        The suffix of its C macro (``FJRM_<NAME>_P_<c_name>``); "" for the upper-cased field
        name.  Set where two names differ only in case (K1 and k1), a trap for C users.
    alias : Alias or None
        Another key a file may give the value under, in another unit (``frequency_hz``).
    """

    kind: Kind
    doc: str
    unit: str = ""
    eq: str = ""
    lower: float | None = None
    upper: float | None = None
    lower_strict: bool = True
    upper_strict: bool = True
    runtime: bool = False
    exact: bool = False
    c_name: str = ""
    alias: "Alias | None" = None

    @property
    def bounds(self) -> str:
        return _bound_text(self)


@dataclass(frozen=True)
class Alias:
    """A second key for a field in files: ``key`` in ``unit``, the field's value being the
    file's times ``factor`` (``frequency_hz`` [Hz] for ``frequency`` [rad/s]: 2 pi)."""

    key: str
    unit: str
    factor: float


def param(kind: Kind, default: Any = dataclasses.MISSING, **meta: Any) -> Any:
    """A dataclass field declared by a :class:`Param` (``meta`` are its attributes)."""
    return dataclasses.field(default=default, metadata=MappingProxyType({"param": Param(kind=kind, **meta)}))


def declarations(cls_or_record: object) -> tuple[tuple[str, Param], ...]:
    """(name, Param) of every declared field, in declaration order."""
    return tuple((f.name, f.metadata["param"]) for f in dataclasses.fields(cls_or_record)  # type: ignore[arg-type]
                 if "param" in f.metadata)


def declared(cls_or_record: object, name: str) -> Param:
    """The declaration of field ``name``."""
    for k, p in declarations(cls_or_record):
        if k == name:
            return p
    raise KeyError(f"{name!r} is not a declared field of {getattr(cls_or_record, '__name__', cls_or_record)}")


class Record:
    """Base of the frozen parameter records: ``__post_init__`` validates every declared field
    (type, finiteness, bounds) and the per-joint lengths, then runs ``_check`` (the
    record's cross-field rules).  The number of joints n is that of the first per-joint field."""

    def __post_init__(self) -> None:
        owner = type(self).__name__
        n: int | None = None
        first = ""
        for name, p in declarations(self):
            value = getattr(self, name)
            if value is None and p.kind.per_joint:      # an optional per-joint field (default filled in)
                continue
            value = p.kind.coerce(owner, name, value, p)
            object.__setattr__(self, name, value)
            count = p.kind.joints(value)
            if count is None or isinstance(p.kind, RecordKind):
                continue
            if n is None:
                if count < 1:
                    raise ParameterError(f"{owner}.{name}: need at least 1 joint, got 0")
                n, first = count, name
            elif count != n:
                raise ParameterError(f"{owner}.{name}: has {count} entries, expected {n} (one per joint, as {first})")
        self._check()

    def _check(self) -> None:
        """Cross-field rules of the record (override)."""


def runtime_values(record: object) -> list[float]:
    """The runtime-vector entries of ``record``, in declaration order (the order of
    :meth:`~symbolic.ParamVector.of`)."""
    out: list[float] = []
    for name, p in declarations(record):
        if p.runtime:
            out += p.kind.entries(getattr(record, name))
    return out


def vector_doc(p: Param, *, plant: bool = False) -> str:
    """The one-line comment of a runtime block (C header, docs): doc, unit; plant quantities
    the controller only has a model of are marked "nominal"."""
    text = ("nominal " if plant and not p.exact else "") + p.doc
    return f"{text} [{p.unit}]" if p.unit else text


def _resolve_aliases(decl: Mapping[str, Param], data: Mapping, where: str) -> Mapping:
    """``data`` with every declared alias key replaced by its field (the value converted); both
    keys given is an error naming them."""
    out = dict(data)
    for name, p in decl.items():
        a = p.alias
        if a is None or a.key not in out:
            continue
        sub = f"{where}.{a.key}" if where else a.key
        if name in out:
            raise ParameterError(f"{sub}: give {name} [{p.unit}] or {a.key} [{a.unit}], not both")
        value = out.pop(a.key)
        if not _number(value):
            raise ParameterError(f"{sub}: expected a number [{a.unit}], got {_type_name(value)}")
        out[name] = _as_float(sub, value) * a.factor
    return out


def record_from_mapping(cls: type, data: object, where: str, n: int | None) -> Any:
    """A record of type ``cls`` from a parsed TOML table, strictly.

    ``where`` names the table in messages (``file: key``); ``n`` is the number of joints
    (None: take it from the table's first per-joint field).  Unknown keys, missing keys
    without a default, wrong types and wrong lengths raise :class:`ParameterError` naming the
    key and what was expected; ranges are then checked by the record itself.
    """
    if not isinstance(data, Mapping):
        raise ParameterError(f"{where}: expected a table, got {_type_name(data)}")
    decl = dict(declarations(cls))
    data = _resolve_aliases(decl, data, where)
    unknown = sorted(set(data) - set(decl))
    if unknown:
        raise ParameterError(f"{where}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(decl)}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    missing = [k for k in decl if k not in data and fields[k].default is dataclasses.MISSING
               and fields[k].default_factory is dataclasses.MISSING]     # type: ignore[misc]
    if missing:
        raise ParameterError(f"{where}: missing key(s) {', '.join(missing)}")
    kwargs: dict[str, object] = {}
    for name, p in decl.items():
        if name not in data:
            continue
        sub = f"{where}.{name}" if where else name
        value = p.kind.read(sub, data[name], p, n)
        if n is None and (p.kind.per_joint or isinstance(p.kind, RecordKind)):
            n = p.kind.joints(value)    # the first per-joint field fixes n for the rest
        kwargs[name] = value
    try:
        return cls(**kwargs)
    except ParameterError as exc:
        # "PlantParams.masses[0] = ..." from the record becomes "nominal.masses[0] = ...": the key
        text = str(exc)
        owner = f"{cls.__name__}."
        if text.startswith(owner):
            text = (f"{where}." if where else "") + text[len(owner):]
        elif where:
            text = f"{where}: {text}"
        raise ParameterError(text) from None


def record_to_mapping(record: object) -> dict[str, object]:
    """The inverse of :func:`record_from_mapping` (every declared field, optional ones included;
    a field left at None, which a file leaves out, is not written)."""
    return {name: p.kind.write(getattr(record, name)) for name, p in declarations(record)
            if getattr(record, name) is not None}


def _allowed(p: Param) -> str:
    if p.kind.per_joint and not isinstance(p.kind, (RecordKind, TermsKind)):
        return f"one number per joint, {p.bounds}"
    if isinstance(p.kind, TermsKind):
        return "per joint, a list of {amplitude, frequency, phase}"
    return p.kind.expected(p, None)


def default_text(cls: type, name: str) -> str | None:
    """How a file may leave a field out.

    Parameters
    ----------
    cls : a record class.
    name : one of its declared fields.

    Returns
    -------
    str or None
        None if the field is required; else its default as a file would write it, or, for a
        per-joint field the record fills in itself, ``"filled in (see meaning)"``.
    """
    f = {f.name: f for f in dataclasses.fields(cls)}[name]
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:     # type: ignore[misc]
        value = f.default_factory()                          # type: ignore[misc]
    else:
        return None
    if value is None:
        return "filled in (see meaning)"
    written = declared(cls, name).kind.write(value)
    return json.dumps(written) if not isinstance(written, dict) else "its defaults"


def parameter_table(sections: Sequence[tuple[str, type]]) -> str:
    """A Markdown table of every declared field of each ``(section, record class)`` (the
    README's parameter table); nested records are listed by their own sections."""
    lines = ["| section | key | unit | equations | allowed | default (blank: required) | C runtime ([nominal] only) "
             "| meaning |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for section, cls in sections:
        for name, p in declarations(cls):
            if isinstance(p.kind, RecordKind):
                continue
            cell = lambda t: t.replace("|", "\\|")  # noqa: E731  (|e_i| in a Markdown cell)
            default = default_text(cls, name)
            lines.append(f"| {section} | `{name}` | {p.unit or '-'} | {p.eq or '-'} | {cell(_allowed(p))} | "
                         f"{'' if default is None else f'`{default}`'} | {'yes' if p.runtime else 'no'} | "
                         f"{cell(p.doc)} |")
    return "\n".join(lines)


class RecordSymbols:
    """The runtime (symbolic) values of a parameter record's fields, by attribute: what a law
    reads as ``g.K1`` or ``plant.masses``; ``n`` is the number of joints."""

    def __init__(self, values: Mapping[str, object], n: int, **structural: object) -> None:
        self._values = MappingProxyType({**values, **structural, "n": n})

    def __getattr__(self, name: str) -> object:
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(f"no parameter {name!r} (have: {', '.join(self._values)})") from None


#: Encoder counts per revolution at most: 2^40 gives a resolution of 5.7e-12 rad, still 1,000
#: times the spacing of doubles near 2 pi (8.9e-16), so the rounding stays exact.
MAX_COUNTS = 2**40


class _CountsKind(Kind):
    """Encoder counts per revolution, one integer per joint, or None (no encoder: exact)."""

    name = "a list of integers, one per joint"
    per_joint = True

    def coerce(self, owner, name, value, p):
        if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
            raise ParameterError(f"{owner}.{name}: expected a sequence of integers, one per joint, got {value!r}")
        out = tuple(value)
        if not out:
            raise ParameterError(f"{owner}.{name}: need at least 1 joint, got 0")
        for i, v in enumerate(out):
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or not 1 <= v <= MAX_COUNTS:
                raise ParameterError(f"{owner}.{name}[{i}] (joint {i + 1}) = {v!r}: must be an integer from 1 to "
                                     f"{MAX_COUNTS:,} (counts per revolution)")
        return tuple(int(v) for v in out)

    def joints(self, value):
        return len(value)  # type: ignore[arg-type]

    def read(self, where, value, p, n):
        """A TOML list of integers (or one integer for every joint); None is the absent key."""
        if isinstance(value, int) and not isinstance(value, bool):     # one count for every joint
            if n is None:
                raise ParameterError(f"{where}: expected a list of integers, one per joint, got one integer")
            value = [value] * n
        if not isinstance(value, list):
            raise ParameterError(f"{where}: expected {self.expected(p, n)}, got {_type_name(value)}")
        if n is not None and len(value) != n:
            raise ParameterError(f"{where}: expected {self.expected(p, n)}, got a list of {len(value)}")
        return self.coerce(where.rpartition(".")[0] or where, where.rpartition(".")[2], value, p)

    def write(self, value):
        return list(value)  # type: ignore[call-overload]

    def expected(self, p, n):
        return f"a list of integers from 1 to {MAX_COUNTS:,}, one per joint"


COUNTS: Kind = _CountsKind()
