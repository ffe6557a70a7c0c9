"""Scenario files (TOML): one file describes a whole study; read strictly, written with comments.

The keys are the fields of :class:`~symbolic.params.ScenarioParams` and of its records, so
the reader and the writer derive from the parameter declarations
(:mod:`symbolic.declare`): a new field is read, validated and written with no edit here.
``fjrm-cg scenario --show section4`` prints the Section 4 file with every unit and equation
number as a comment (docs/robot.md "Your own robot").
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from types import MappingProxyType
from typing import Callable

from symbolic import (CONTROLLER_NAMES, ParameterError, RecordKind, ScenarioParams, SinusoidTerm,
                      UnknownControllerError, declarations, default_text, parameter_table, record_from_mapping,
                      record_to_mapping)

from .controllers import known_controller

__all__ = ["BUILTIN_SCENARIOS", "ScenarioFileError", "read_scenario", "read_record_file", "scenario_text",
           "builtin_scenario", "load_toml", "scenario_parameter_table"]


class ScenarioFileError(ParameterError):
    """A scenario or parameter file cannot be read: names the file, the key and what was expected."""


#: Scenarios ``fjrm-cg scenario --show`` knows by name.
BUILTIN_SCENARIOS: MappingProxyType = MappingProxyType({
    "section4": lambda: ScenarioParams.section4(),
    "three-link": lambda: ScenarioParams.section4(links=3),
})


def builtin_scenario(name: str) -> ScenarioParams:
    """A scenario of :data:`BUILTIN_SCENARIOS` by name."""
    make: Callable[[], ScenarioParams] | None = BUILTIN_SCENARIOS.get(name)
    if make is None:
        raise ParameterError(f"scenario --show: {name!r} is not a built-in scenario; allowed: "
                             f"{', '.join(BUILTIN_SCENARIOS)}")
    return make()


#: A scenario or parameter file is at most this large [bytes]: any real one is a few kB.
MAX_FILE_BYTES = 1 << 20


def load_toml(path: Path | str, option: str = "--scenario") -> dict:
    """The parsed TOML of ``path``; any reason it cannot be read is a :class:`ScenarioFileError`."""
    p = Path(path)
    if p.is_dir():
        raise ScenarioFileError(f"{option} {p}: is a directory, expected a TOML file")
    if not p.exists():
        raise ScenarioFileError(f"{option} {p}: file does not exist")
    if not p.is_file():
        raise ScenarioFileError(f"{option} {p}: not a regular file (a device or a pipe?), expected a TOML file")
    try:
        with p.open("rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ScenarioFileError(f"{option} {p}: cannot be read ({exc.strerror})") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioFileError(f"{option} {p}: larger than {MAX_FILE_BYTES} bytes, expected a TOML file")
    raw = raw.removeprefix(b"\xef\xbb\xbf")     # a UTF-8 byte order mark, as some editors write
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioFileError(f"{option} {p}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset "
                                f"{exc.start}); expected a TOML file") from None
    if "\x00" in text:
        raise ScenarioFileError(f"{option} {p}: holds NUL bytes (a binary file?); expected a TOML file")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioFileError(f"{option} {p}: not valid TOML: {exc}") from None


def read_record_file(path: Path | str, cls: type, *, n: int | None = None, option: str = "--params",
                     name_option: bool = True) -> object:
    """A record of type ``cls`` from a TOML file whose top-level keys are its fields; a fault
    is one :class:`ScenarioFileError` naming the file (after ``option`` when ``name_option``),
    the key and what was expected."""
    data = load_toml(path, option)
    try:
        return record_from_mapping(cls, data, "", n)
    except ParameterError as exc:
        where = f"{option} {path}" if name_option else str(path)
        raise ScenarioFileError(f"{where}: {str(exc).removeprefix(': ')}") from None


def read_scenario(path: Path | str, *, option: str = "--scenario") -> ScenarioParams:
    """The :class:`ScenarioParams` of a scenario file, read strictly (see the module docstring),
    its ``controller`` one of the registry's (canonical name); ``option`` is how messages name
    where the path came from."""
    scenario = read_record_file(path, ScenarioParams, option=option, name_option=False)
    try:
        return known_controller(scenario)
    except UnknownControllerError as exc:
        raise ScenarioFileError(f"{path}: {exc}") from None


# ---- writing ----------------------------------------------------------------------------------

def _value(v: object) -> str:
    """A TOML literal (floats by repr, which round-trips exactly)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"non-finite value {v} cannot be written")
        return repr(v)
    if isinstance(v, str):
        # JSON's escapes (\n, \", \\, \uXXXX; every control and non-ASCII character) are
        # valid in a TOML basic string, so any name round-trips.
        return json.dumps(v, ensure_ascii=True)
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def _comment(p, runtime_note: bool, optional: bool = False) -> str:
    parts = [p.doc + (f" [{p.unit}]" if p.unit else "")]
    if p.lower is not None or p.upper is not None:
        parts.append(p.bounds)
    if p.eq and p.eq not in p.doc:
        parts.append(f"eq. {p.eq}" if p.eq.startswith("(") else p.eq)
    if p.runtime and runtime_note:
        parts.append("C runtime parameter")
    if optional:
        parts.append("optional")
    return "; ".join(parts)


#: Sections whose runtime fields are not the C module's (the simulated plant).
_SIMULATED_ONLY = ("actual",)


def _lines(record: object, extra: dict[str, str] | None = None, *, runtime_note: bool = True) -> list[str]:
    out = []
    values = record_to_mapping(record)
    for name, p in declarations(record):
        if isinstance(p.kind, RecordKind):
            continue
        v = values[name]
        comment = (_comment(p, runtime_note, default_text(type(record), name) is not None)
                   + ((extra or {}).get(name, "")))
        if isinstance(v, list) and v and isinstance(v[0], list):      # per-joint sinusoid terms
            out.append(f"# {name}: {comment}; one list per joint")
            out.append(f"{name} = [")
            for i, terms in enumerate(v):
                out.append(f"    {_value(terms)},   # joint {i + 1}")
            out.append("]")
        else:
            out.append(f"{name} = {_value(v)}".ljust(34) + f"  # {comment}")
    return out


def scenario_text(scenario: ScenarioParams, *, title: str | None = None) -> str:
    """The scenario as a TOML file with units, bounds and equation numbers as comments;
    :func:`read_scenario` of the text gives ``scenario`` back exactly."""
    lines = [f"# fjrm-cg scenario file: {title or _value(scenario.name)}",
             "# Check it with `fjrm-cg scenario --check FILE`; every command takes `--scenario FILE`.",
             "# SI units. Per-joint keys take a list with one number per joint (or one number for all).",
             "# Equation numbers are the paper's (Wen et al.); docs/robot.md walks through it.",
             ""]
    lines += _lines(scenario, {"controller": f"; one of: {', '.join(CONTROLLER_NAMES)}"})
    for name, p in declarations(scenario):
        if not isinstance(p.kind, RecordKind):
            continue
        lines += ["", f"[{name}]  # {p.doc} ({p.kind.cls.__name__})"]
        lines += _lines(getattr(scenario, name), runtime_note=name not in _SIMULATED_ONLY)
    return "\n".join(lines) + "\n"


def scenario_parameter_table() -> str:
    """Every key of a scenario file, by section (``fjrm-cg scenario --parameters``; the README's
    parameter table is this output)."""
    by_class: dict[type, list[str]] = {}
    for name, p in declarations(ScenarioParams):
        if isinstance(p.kind, RecordKind):
            optional = default_text(ScenarioParams, name) is not None
            by_class.setdefault(p.kind.cls, []).append(f"[{name}]" + (" (optional section)" if optional else ""))
    sections: list[tuple[str, type]] = [("(top level)", ScenarioParams)]
    sections += [(" and ".join(names), cls) for cls, names in by_class.items()]
    sections.append(("(each term)", SinusoidTerm))
    return parameter_table(sections)
