"""Scenario files (TOML): one file describes a whole study; read strictly, written with comments.

The keys are the fields of :class:`~symbolic.params.ScenarioParams` and of its records, so
the reader and the writer derive from the parameter declarations
(:mod:`symbolic.declare`): a new field is read, validated and written with no edit here.
``fjrm-cg scenario --show section4`` prints the Section 4 file with every unit and equation
number as a comment (docs/robot.md "Your own robot").

A URDF arm (:class:`~symbolic.ArmParams`) takes a ``[robot]`` section instead of ``[nominal]``:
its keys are ArmParams's declared fields but the tree, which is read from ``urdf`` (relative
to the scenario file, or ``package://example-robot-data/...``); its ``[actual]`` holds
:data:`ARM_ACTUAL_KEYS` (docs/robot.md "From a URDF to a running controller").
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import json
import logging
import math
import tomllib
from pathlib import Path
from types import MappingProxyType
from typing import Callable, Mapping

import numpy as np

from codegen.spec import c_comment_problem, entry_identifier
from symbolic import (CONTROLLER_NAMES, ArmParams, Param, ParameterError, RecordKind, ScenarioParams,
                      SinusoidTerm, UnknownControllerError, declarations, default_text, parameter_table,
                      build_plant, build_reference, record_from_mapping)
from symbolic.declare import TrajectoryKind

from ..controllers import known_controller
from ..errors import ScenarioFileError
from .input_file import UTF8_BOM, read_input_file
from .urdf import read_urdf

__all__ = ["BUILTIN_SCENARIOS", "ScenarioFileError", "read_scenario", "read_record_file", "scenario_text",
           "builtin_scenario", "load_toml", "scenario_parameter_table", "resolve_urdf", "scenario_summary",
           "reference_limit_problems", "start_inertias", "ARM_ACTUAL_KEYS", "portable"]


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
    try:
        raw = read_input_file(p, what="a TOML file", max_bytes=MAX_FILE_BYTES, where=f"{option} {p}")
    except ParameterError as exc:
        raise ScenarioFileError(str(exc)) from None
    raw = raw.removeprefix(UTF8_BOM)     # a UTF-8 byte order mark, as some editors write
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


def _in_file(where: str, exc: ParameterError) -> ScenarioFileError:
    """``exc`` as one line naming the file ``where`` (the key path follows it)."""
    return ScenarioFileError(f"{where}: {str(exc).removeprefix(': ')}")


def read_record_file(path: Path | str, cls: type, *, n: int | None = None, option: str = "--params",
                     name_option: bool = True) -> object:
    """A record of type ``cls`` from a TOML file whose top-level keys are its fields; a fault
    is one :class:`ScenarioFileError` naming the file (after ``option`` when ``name_option``),
    the key and what was expected."""
    data = load_toml(path, option)
    try:
        return record_from_mapping(cls, data, "", n)
    except ParameterError as exc:
        raise _in_file(f"{option} {path}" if name_option else str(path), exc) from None


def read_scenario(path: Path | str, *, option: str = "--scenario") -> ScenarioParams:
    """The :class:`ScenarioParams` of a scenario file, read strictly (see the module docstring),
    its ``controller`` one of the registry's (canonical name); ``option`` is how messages name
    where the path came from.  A file with a ``[robot]`` section (instead of ``[nominal]``)
    describes a URDF arm (:class:`~symbolic.ArmParams`): its URDF is read relative to the
    file's folder, and a fault in the URDF is one line naming the scenario file, the URDF and
    the link or joint."""
    data = load_toml(path, option)
    try:
        data = _with_trajectory(data, Path(path).parent)
        if isinstance(data, Mapping) and "robot" in data:
            scenario = _arm_scenario(data, Path(path).parent)
        else:
            scenario = record_from_mapping(ScenarioParams, data, "", None)
    except ParameterError as exc:
        raise _in_file(str(path), exc) from None
    if isinstance(data, Mapping) and "gains" not in data:
        # the default is the paper's Section 4 gains, tuned for its plant alone (issue 30 item 6: silent)
        log.warning("%s: no [gains]: the paper's Section 4 gains apply, chosen for its plant; fjrm-cg tune "
                    "--scenario %s chooses gains for this one (docs/robot.md \"Tuning\")", path, path)
    try:
        return known_controller(scenario)
    except UnknownControllerError as exc:
        raise ScenarioFileError(f"{path}: {exc}") from None


#: Rows of a reference CSV at most: the spline through them is compiled into the simulator's C
#: (measured: 1e6 rows made 221 MB of C, 2.26 GB and 140 s before this cap), so 200,000 rows
#: (200 s at 1 ms) is the most a run takes.
MAX_TRAJECTORY_ROWS = 200_000
#: Bytes of a reference CSV at most, checked before it is read: 200,000 rows of 8 joints written
#: with 17 digits are about 30 MB.
MAX_TRAJECTORY_BYTES = 48 << 20
#: Rows above which reading the CSV says once that a large spline will be compiled.
LARGE_TRAJECTORY_ROWS = 20_000
#: The smallest time step between two rows [s]: a spline through 1 us steps of a robot's
#: trajectory is noise, and scipy's spline fails (a traceback) on steps near 5e-324.
MIN_TRAJECTORY_SPACING = 1e-6

log = logging.getLogger("fjrm_cg.scenario")


def read_trajectory_csv(path: Path, where: str) -> list[list[float]]:
    """The rows of a reference CSV: a header line (``t`` and one name per joint), then numbers,
    comma-separated; a UTF-8 byte order mark (a spreadsheet's export) is dropped.

    A fault is one ParameterError naming the file and the line, never quoting the file's
    content: not a regular file, over :data:`MAX_TRAJECTORY_BYTES` or
    :data:`MAX_TRAJECTORY_ROWS`, not UTF-8, a bad header, a row of another length, a value that
    is not a finite number, or t not increasing by at least :data:`MIN_TRAJECTORY_SPACING`.
    More than :data:`LARGE_TRAJECTORY_ROWS` rows are read with one warning."""
    raw = read_input_file(path, what="a CSV file (t, q_d per joint)", max_bytes=MAX_TRAJECTORY_BYTES,
                          where=f"{where}: {path}")
    try:
        text = raw.removeprefix(UTF8_BOM).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{where}: {path}: not UTF-8 text (at byte offset {exc.start}); expected a CSV file") \
            from None
    lines = [(k, ln) for k, ln in enumerate(text.splitlines(), start=1) if ln.strip()]
    if not lines:
        raise ParameterError(f"{where}: {path} is empty (expected a header line t,q1,...,qn and rows)")
    first, header_line = lines[0]
    header = [h.strip() for h in header_line.split(",")]
    if len(header) < 2 or header[0] != "t":
        raise ParameterError(f"{where}: {path} line {first}: the header must be t, then one name per joint "
                             f"(it has {len(header)} field(s), the first " + ("is not 't')" if header[0] != "t" else "alone)"))
    if len(lines) - 1 > MAX_TRAJECTORY_ROWS:
        raise ParameterError(f"{where}: {path}: {len(lines) - 1:,} rows, at most {MAX_TRAJECTORY_ROWS:,}")
    if len(lines) - 1 > LARGE_TRAJECTORY_ROWS:
        log.warning("%s: %s: %d rows: the spline through them is compiled into the simulator's C, about %.0f MB "
                    "of C and %.0f s of gcc (measured 221 MB and 140 s for 1e6 rows); resample the trajectory "
                    "coarser to build faster", where, path, len(lines) - 1, 221e-6 * (len(lines) - 1),
                    140e-6 * (len(lines) - 1))
    rows: list[list[float]] = []
    for k, line in lines[1:]:
        cells = line.split(",")
        if len(cells) != len(header):
            raise ParameterError(f"{where}: {path} line {k}: {len(cells)} values, expected {len(header)} "
                                 f"(t and {len(header) - 1} joint(s))")
        row = []
        for j, cell in enumerate(cells, start=1):
            try:
                value = float(cell)
            except ValueError:
                raise ParameterError(f"{where}: {path} line {k}, column {j}: not a number") from None
            if not math.isfinite(value):
                raise ParameterError(f"{where}: {path} line {k}, column {j}: every value must be finite")
            row.append(value)
        if rows and not row[0] - rows[-1][0] >= MIN_TRAJECTORY_SPACING:
            raise ParameterError(f"{where}: {path} line {k}: t = {row[0]:.17g} s: must exceed the previous line's "
                                 f"{rows[-1][0]:.17g} s by at least {MIN_TRAJECTORY_SPACING:g} s")
        rows.append(row)
    return rows


def _with_trajectory(data: object, folder: Path) -> object:
    """``data`` with a ``[reference]`` ``csv`` read into its ``samples`` (the file's rows)."""
    if not isinstance(data, Mapping):
        return data
    ref = data.get("reference")
    if not isinstance(ref, Mapping) or "csv" not in ref:
        return data
    if "samples" in ref:
        raise ParameterError("reference.csv: and reference.samples both given (the csv's rows are the samples)")
    name = ref["csv"]
    if not isinstance(name, str) or not name:
        raise ParameterError(f"reference.csv: expected a file name (a non-empty string), got {name!r}")
    rows = read_trajectory_csv(folder / name, "reference.csv")
    return {**data, "reference": {**ref, "samples": rows}}


# ---- URDF arms: [robot] and its [actual] ------------------------------------------------------

#: The prefix of a URDF the installed example-robot-data wheel ships.
PACKAGE_PREFIX = "package://example-robot-data/"
#: Where that wheel keeps its robots (below its install prefix).
_ROBOTS_FOLDER = "share/example-robot-data/robots/"
#: The keys of an arm scenario's ``[actual]``: ArmParams fields; the rest is the ``[robot]``'s.
ARM_ACTUAL_KEYS = ("urdf", "mass_factors", "inertia_factors")
#: The ArmParams fields that are no key: the tree is read from the URDF.
_NOT_KEYS = ("tree",)


def portable(scenario: ScenarioParams, folder: Path) -> ScenarioParams:
    """``scenario`` with an arm's URDF path made absolute against ``folder``, the folder of the
    file that named it (a scenario written elsewhere, as ``tune`` writes its tuned.toml, still
    finds it); a package:// path and a planar chain unchanged."""
    if not isinstance(scenario.nominal, ArmParams) or scenario.nominal.urdf.startswith(PACKAGE_PREFIX):
        return scenario
    changes = {}
    for name in ("nominal", "actual"):
        arm = getattr(scenario, name)
        changes[name] = dataclasses.replace(arm, urdf=str((folder / arm.urdf).resolve()))
    return dataclasses.replace(scenario, **changes)


def resolve_urdf(name: str, folder: Path, where: str = "robot.urdf") -> Path:
    """The file a scenario's ``urdf = name`` means: ``package://example-robot-data/<path>`` is
    ``<path>`` below the robots folder of the installed example-robot-data package, any
    other name a path relative to the scenario's ``folder`` (or absolute).

    Raises
    ------
    ParameterError
        ``where``: another package, the package not installed, or not holding the file.
    """
    if not name.startswith("package://"):
        path = Path(name).expanduser()
        return path if path.is_absolute() else folder / path
    if not name.startswith(PACKAGE_PREFIX) or name == PACKAGE_PREFIX:
        raise ParameterError(f"{where} = {name!r}: package:// paths name a file of example-robot-data: "
                             f"{PACKAGE_PREFIX}<path below its {_ROBOTS_FOLDER}>")
    rest = name.removeprefix(PACKAGE_PREFIX)
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise ParameterError(f"{where} = {name!r}: the example-robot-data package is not installed "
                             "(pip install example-robot-data)") from None
    wanted = _ROBOTS_FOLDER + rest
    for f in dist.files or ():
        text = f.as_posix()
        if text == wanted or text.endswith("/" + wanted):
            return Path(dist.locate_file(f))
    raise ParameterError(f"{where} = {name!r}: example-robot-data {dist.version} ships no robots/{rest}")


def _read_table(cls: type, data: object, where: str, n: int | None, given: Mapping[str, object],
                keys: tuple[str, ...]) -> object:
    """A record of type ``cls`` from a table holding its declared fields ``keys`` (strictly, as
    :func:`~symbolic.record_from_mapping`), the fields ``given`` supplied by the caller (read
    from elsewhere: a URDF's tree, the plants of a ``[robot]``)."""
    if not isinstance(data, Mapping):
        raise ParameterError(f"{where}: expected a table, got {type(data).__name__}")
    unknown = sorted(set(data) - set(keys))
    if unknown:
        raise ParameterError(f"{where}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(keys)}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    missing = [k for k in keys if k not in data and k in fields and k not in given
               and fields[k].default is dataclasses.MISSING]
    if missing:
        raise ParameterError(f"{where}: missing key(s) {', '.join(missing)}")
    kwargs = dict(given)
    for name, p in declarations(cls):
        if name in data and name not in given:
            kwargs[name] = p.kind.read(f"{where}.{name}" if where else name, data[name], p, n)
    try:
        return cls(**kwargs)
    except ParameterError as exc:
        text, owner = str(exc), f"{cls.__name__}."
        if text.startswith(owner):
            text = (f"{where}." if where else "") + text[len(owner):]
        elif where:
            text = f"{where}: {text}"
        raise ParameterError(text) from None


def _robot_keys() -> tuple[str, ...]:
    return tuple(name for name, _ in declarations(ArmParams) if name not in _NOT_KEYS)


def _tree(where: str, table: Mapping, folder: Path, base: ArmParams | None = None):
    """The kinematic tree of the table's ``urdf`` on its (or ``base``'s) joints and links."""
    def value(name: str):
        p = dict(declarations(ArmParams))[name]
        if name in table:
            return p.kind.coerce(where, name, p.kind.read(f"{where}.{name}", table[name], p, None), p)
        return getattr(base, name) if base is not None else None
    urdf = value("urdf")
    path = resolve_urdf(urdf, folder, f"{where}.urdf")
    joints = value("joints")
    try:
        tree = read_urdf(path, joints, base_link=value("base_link"), tip_link=value("tip_link"))
    except ParameterError as exc:      # names the URDF and the link or joint
        raise ParameterError(f"{where}.urdf = {urdf!r}: {exc}") from None
    return tree, len(joints)


def _arm_scenario(data: Mapping, folder: Path) -> ScenarioParams:
    """The scenario of a file with a ``[robot]`` section."""
    if "nominal" in data:
        raise ParameterError("robot, nominal: a scenario has one of them ([robot]: a URDF arm, "
                             "[nominal]: a planar chain)")
    names = tuple("robot" if k == "nominal" else k for k, _ in declarations(ScenarioParams))
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ParameterError(f"unknown key(s) {', '.join(unknown)}; allowed: {', '.join(names)}")
    if "actual" not in data:
        raise ParameterError("missing key(s) actual")
    robot, keys = data["robot"], _robot_keys()
    if not isinstance(robot, Mapping):
        raise ParameterError(f"robot: expected a table, got {type(robot).__name__}")
    unknown = sorted(set(robot) - set(keys))
    if unknown:
        raise ParameterError(f"robot: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(keys)}")
    missing = [k for k in ("urdf", "joints") if k not in robot]
    if missing:
        raise ParameterError(f"robot: missing key(s) {', '.join(missing)}")
    tree, n = _tree("robot", robot, folder)
    check_joint_names(robot["joints"])
    nominal = _read_table(ArmParams, robot, "robot", n, {"tree": tree}, keys)
    actual = _arm_actual(data["actual"], nominal, folder)
    rest = {k: v for k, v in data.items() if k not in ("robot", "actual")}
    return _read_table(ScenarioParams, rest, "", nominal.n, {"nominal": nominal, "actual": actual},
                       tuple(k for k in names if k not in ("robot", "actual")))


#: Characters no joint name may hold: a name becomes a C macro suffix (codegen.spec.entry_identifier),
#: an FMI variable name (``q.<name>``, quoted when it is no identifier), a CSV column of the
#: trajectory and a word of the C header's comments, and these break one of them.
JOINT_NAME_FORBIDDEN = "'\"\\,"


def joint_name_problem(name: object) -> str | None:
    """Why ``name`` cannot be a joint's name in the generated C, FMUs and CSV files, or None:
    printable ASCII without spaces, quotes, backslashes or commas, and without ``*/``, ``/*``
    or ``??`` (docs/reliability.md "Faults tried")."""
    if not isinstance(name, str) or not name:
        return "must be a non-empty string"
    if any(not 33 <= ord(c) < 127 for c in name):
        return "holds a character outside printable ASCII, or a space"
    bad = sorted({c for c in name if c in JOINT_NAME_FORBIDDEN})
    if bad:
        return f"holds {' and '.join(repr(c) for c in bad)}"
    return c_comment_problem(name)


def check_joint_names(names: object) -> None:
    """Refuse, as one ParameterError naming the joint, the active joint names the C, FMU and CSV
    writers cannot carry (:func:`joint_name_problem`), or two whose C macros would be one
    (``arm-1`` and ``arm_1`` both ``ARM_1``): checked once, when the scenario is read, so that
    ``codegen`` never fails on them."""
    if not isinstance(names, (list, tuple)):
        return                    # the record's own check names the type
    seen: dict[str, str] = {}
    for k, name in enumerate(names):
        problem = joint_name_problem(name)
        if problem:
            shown = name.encode("ascii", "backslashreplace").decode() if isinstance(name, str) else name
            raise ParameterError(f"robot.joints[{k}] = {shown!r}: {problem}; a joint name becomes a C macro, an FMI "
                                 "variable and a CSV column (rename the joint in the URDF)")
        macro = entry_identifier(name)
        if macro in seen:
            raise ParameterError(f"robot.joints[{k}] = {name!r}: its C macro suffix {macro} is that of joint "
                                 f"{seen[macro]!r} too (rename one in the URDF)")
        seen[macro] = name


def _arm_actual(table: object, nominal: ArmParams, folder: Path) -> ArmParams:
    """The simulated arm of an ``[actual]`` table: the ``[robot]``'s, with its own URDF (the
    same joints and links) and per-link mass and inertia factors; a key left out is the
    ``[robot]``'s."""
    if not isinstance(table, Mapping):
        raise ParameterError(f"actual: expected a table, got {type(table).__name__}")
    unknown = sorted(set(table) - set(ARM_ACTUAL_KEYS))
    if unknown:
        raise ParameterError(f"actual: unknown key(s) {', '.join(unknown)}; allowed in the [actual] of a [robot] "
                             f"scenario: {', '.join(ARM_ACTUAL_KEYS)}")
    tree = _tree("actual", table, folder, nominal)[0] if "urdf" in table else nominal.tree
    given = {name: getattr(nominal, name) for name in _robot_keys() if name not in table}
    return _read_table(ArmParams, table, "actual", nominal.n, {"tree": tree, **given}, ARM_ACTUAL_KEYS)


def scenario_summary(scenario: ScenarioParams) -> str:
    """What ``scenario --check`` says of a valid scenario's plant: for an arm its URDF, joints
    and the links they move (fixed children merged in); for a planar chain its links."""
    arm = scenario.nominal
    if not isinstance(arm, ArmParams):
        return f"{scenario.n} links (a planar chain)"
    links = arm.links()
    return (f"{arm.n} joints of {arm.tree.name} ({arm.urdf}): "
            + ", ".join(f"{j} -> {link}" for j, link in zip(links.joint_names, links.link_names))
            + f"; base link {arm.tree.root}")


def start_inertias(scenario: ScenarioParams) -> str:
    """The nominal M_ii at q_d(0) [kg m^2 or kg] and the rotor inertias Jm [kg m^2], as the gain
    recipe of docs/robot.md "Gains for your arm" scales K1 and K2 with them."""
    qd0 = np.asarray(build_reference(scenario.reference)(0.0)[0], dtype=float).ravel()
    d = np.diag(np.asarray(build_plant(scenario.nominal).M(qd0), dtype=float))
    fmt = lambda v: ", ".join(f"{x:.4g}" for x in v)      # noqa: E731
    return f"M_ii at q_d(0): {fmt(d)} kg m^2; Jm: {fmt(scenario.nominal.motor_inertias)} kg m^2"


#: Samples per second of the reference for :func:`reference_limit_problems` (q_d of a few Hz).
_REFERENCE_CHECK_RATE = 1000.0


def task_lines(needs) -> list[str]:
    """One line per joint of a task's needs (a :class:`verification.task_needs.TaskNeeds`), as
    ``scenario --check`` and ``tune`` print them (docs/robot.md "Does your arm fit?")."""
    out = []
    for j in needs.joints:
        limit = ("no limit" if j.limit is None else
                 f"of its limit {j.limit:.4g} N m ({100 * j.margin:.0f}% margin)")
        budget = "" if j.motor_acc_budget is None else f" of the limit's {j.motor_acc_budget:.4g}"
        start = ("the start on the reference" if j.start_velocity_gap == 0 else
                 f"the start {j.start_velocity_gap:.4g} rad/s off the reference, forcing about {j.forced_error:.3g} rad "
                 f"of error (ka {j.ka:g})")
        out.append(f"{j.joint}: the task needs {j.tau_peak:.4g} N m at t = {j.tau_peak_t:.4g} s (RMS {j.tau_rms:.3g}) "
                   f"{limit}; motor acceleration {j.motor_acc_peak:.4g}{budget} rad/s^2; {start}")
    return out


def torque_limit_source(scenario: ScenarioParams) -> str:
    """The torque limits in force and where they come from, in words (``scenario --check``): the
    URDF's effort limits become them when ``[actuators]`` gives none, which once went unsaid."""
    limit = scenario.torque_limit
    if limit is None:
        return "none (unlimited, as in the paper; give [actuators] torque_limit for a real drive)"
    shown = ", ".join(f"{v:.4g}" for v in limit)
    if scenario.actuators.torque_limit is not None:
        return f"{shown} N m ([actuators] torque_limit)"
    return f"{shown} N m (the URDF's effort limits; [actuators] torque_limit replaces them)"


def reference_limit_problems(scenario: ScenarioParams) -> list[str]:
    """Where the scenario's reference q_d(t), sampled on [0, T] at 1 kHz, leaves the arm's
    position limits (the URDF's, or the scenario's overrides): one line per joint that does,
    naming the joint, its limits, and the first time and value outside; empty for a planar
    chain (no limits) or a reference within them."""
    arm = scenario.nominal
    if not isinstance(arm, ArmParams):
        return []
    links = arm.links()
    lower, upper = np.asarray(links.limits.lower, float), np.asarray(links.limits.upper, float)
    t = np.linspace(0.0, scenario.T, int(scenario.T * _REFERENCE_CHECK_RATE) + 1)
    qd = np.asarray(build_reference(scenario.reference).map(t.size)(t)[0], dtype=float)     # (n, K)
    out = []
    for j, name in enumerate(links.joint_names):
        bad = np.flatnonzero((qd[j] < lower[j]) | (qd[j] > upper[j]))
        if bad.size:
            k = int(bad[0])
            out.append(f"the reference leaves joint {j + 1} ({name})'s position limits [{lower[j]:g}, {upper[j]:g}] "
                       f"rad: q_d = {qd[j, k]:.6g} at t = {t[k]:.6g} s ({bad.size / t.size:.0%} of [0, T])")
    return out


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


def _term_units(terms: Param) -> str:
    """The units of a sinusoid term's keys where the user edits them (issue 22: a frequency
    meant in Hz was read as rad/s): the amplitude in the unit of the sum, the rest declared."""
    parts = []
    for name, p in declarations(SinusoidTerm):
        unit = terms.unit if name == "amplitude" else p.unit
        text = f"{name} [{unit}]" if unit else name
        if p.alias is not None:
            text += f" (or {p.alias.key} [{p.alias.unit}])"
        parts.append(text)
    return "{" + ", ".join(parts) + "}"


def _lines(record: object, extra: dict[str, str] | None = None, *, runtime_note: bool = True,
           only: tuple[str, ...] | None = None, required: tuple[str, ...] = ()) -> list[str]:
    """The ``key = value  # comment`` lines of the declared fields of ``record`` (``only``
    those); a field left at None (an optional one whose default is "the URDF's" or derived) is
    written as a comment, so that the user sees where to give it."""
    out = []
    for name, p in declarations(record):
        if isinstance(p.kind, RecordKind) or (only is not None and name not in only):
            continue
        if getattr(record, name) is None:
            out.append(f"# {name} = ...".ljust(34) + f"  # {_comment(p, runtime_note, True)}")
            continue
        if isinstance(p.kind, TrajectoryKind) and getattr(record, "csv", None) is not None:
            continue                  # a CSV's rows: the file is named, not copied in
        v = p.kind.write(getattr(record, name))
        optional = name not in required and default_text(type(record), name) is not None
        comment = _comment(p, runtime_note, optional) + ((extra or {}).get(name, ""))
        if isinstance(v, list) and v and isinstance(v[0], list):      # per-joint sinusoid terms
            out.append(f"# {name}: {comment}; one list per joint, each term {_term_units(p)}")
            out.append(f"{name} = [")
            for i, terms in enumerate(v):
                out.append(f"    {_value(terms)},   # joint {i + 1}")
            out.append("]")
        else:
            out.append(f"{name} = {_value(v)}".ljust(34) + f"  # {comment}")
    return out


#: What the [robot] section's urdf comment adds to the declaration's doc.
_URDF_NOTE = f"; a path relative to this file's folder, or {PACKAGE_PREFIX}<path below its robots/ folder>"


def _arm_sections(scenario: ScenarioParams) -> list[str]:
    """The ``[robot]`` and ``[actual]`` sections of an arm scenario."""
    nominal, actual = scenario.nominal, scenario.actual
    if nominal.urdf == "-":
        raise ValueError("the arm's urdf is '-' (not read from a file): a scenario file names its URDF")
    kept = {name: getattr(actual, name) for name in ARM_ACTUAL_KEYS}
    if dataclasses.replace(nominal, tree=actual.tree, **kept) != actual or (
            actual.urdf == nominal.urdf and actual.tree != nominal.tree):
        raise ValueError("the actual arm differs from the nominal one in more than its URDF and its mass and "
                         f"inertia factors: a scenario file's [actual] holds only {', '.join(ARM_ACTUAL_KEYS)}")
    lines = ["", f"[robot]  # {declared_doc('nominal')}: a URDF arm (ArmParams)"]
    lines += _lines(nominal, {"urdf": _URDF_NOTE}, required=("urdf",))
    lines += ["", f"[actual]  # {declared_doc('actual')}: the [robot]'s with these keys (the others are the "
              "[robot]'s)"]
    lines += _lines(actual, {"urdf": "; another URDF, with the same joints and links"}, runtime_note=False,
                    only=tuple(k for k in ARM_ACTUAL_KEYS if k != "urdf" or actual.urdf != nominal.urdf))
    return lines


def declared_doc(name: str) -> str:
    return dict(declarations(ScenarioParams))[name].doc


def scenario_text(scenario: ScenarioParams, *, title: str | None = None, omit: tuple[str, ...] = ()) -> str:
    """The scenario as a TOML file with units, bounds and equation numbers as comments;
    :func:`read_scenario` of the text gives ``scenario`` back exactly (an arm's text names its
    URDF as ``scenario.nominal.urdf`` does: a relative path reads back from the same folder).
    The sections ``omit`` names are left out, so that their defaults apply when it is read
    (a scenario without ``[gains]`` has the paper's, and says so)."""
    lines = [f"# fjrm-cg scenario file: {title or _value(scenario.name)}",
             "# Check it with `fjrm-cg scenario --check FILE`; every command takes `--scenario FILE`.",
             "# SI units. Per-joint keys take a list with one number per joint (or one number for all).",
             "# Equation numbers are the paper's (Wen et al.); docs/robot.md walks through it.",
             ""]
    lines += _lines(scenario, {"controller": f"; one of: {', '.join(CONTROLLER_NAMES)}"})
    arm = isinstance(scenario.nominal, ArmParams)
    for name, p in declarations(scenario):
        if not isinstance(p.kind, RecordKind):
            continue
        if arm and name in ("nominal", "actual"):
            if name == "nominal":
                lines += _arm_sections(scenario)
            continue
        if name in omit:
            lines += ["", f"# [{name}] not given: {p.doc}"]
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
    arm_actual = "[actual] with [robot]"
    sections[2:2] = [("[robot] (a URDF arm, instead of [nominal])", ArmParams), (arm_actual, ArmParams)]
    rows = []
    for row in parameter_table(sections).splitlines():
        section, key = row.split(" | ")[0].removeprefix("| "), row.split("`")[1] if "`" in row else ""
        if section == arm_actual:
            if key not in ARM_ACTUAL_KEYS:
                continue                 # the rest of an arm's [actual] is its [robot]'s
            cells = row.split(" | ")
            row = " | ".join(cells[:5] + ["`the [robot]'s`"] + cells[6:])
        if section == sections[2][0] and key == "urdf":
            row = row.replace(' | `"-"` | ', " |  | ")   # required in a file (the "-" of arms built in Python)
        rows.append(row)
    return "\n".join(rows)
