"""The ``mujoco`` command's study (issue 34, docs/mujoco.md): the scenario's generated C
controller on the MuJoCo model of its actual plant, in C, against the project's sampled-data
loop.

- The model check: M(q) and C(q, dq) dq + G(q) of MuJoCo's model against the project's
  (eq. (1)) at seeded configurations, and the rotor and spring terms of eq. (2).
- The loop: the module's demo program with its plant a MuJoCo step
  (:mod:`codegen.c_mujoco`), linked against the wheel's libmujoco: the runtime reference and
  the controller in C at the scenario's Ts, the disturbance tau_d(t) and the Coulomb friction
  of the scenario added at every stage of MuJoCo's RK4 step, the torque clamped by the
  actuators' ctrlrange.
- The agreement: its rows against the module's own demo (the project's sampled-data loop in C,
  which ``crosscheck`` holds to the CasADi loop at 0 ulp) over the same rows.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from codegen.c_mujoco import MujocoPlant, build_mujoco_loop, mujoco_program, write_mujoco_loop
from codegen.module import MODULE_FLAGS
from codegen.pipeline import build
from symbolic import ArmParams, Controller, ParameterError, ScenarioParams, build_disturbance, build_plant
from verification.compare import Comparison

from .cmodule import controller_module_spec, generate_controller_module
from ..io.input_file import read_input_file
from ..io.outputs import trajectory_columns, write_text_atomic
from ..io.scenario_file import resolve_urdf
from ..io.urdf import MAX_URDF_BYTES
from ..run.demo_run import DemoRun
from ..run.metrics import SimulationResult, result_from_rows
from ..run.mujoco_model import MujocoEffects, MujocoModel, mujoco_model
from ..report.document import Bullets, Document, Heading, Paragraph, table
from ..run.progress import SILENT, Reporter, Stages

__all__ = ["TRAJECTORY_RAD", "TAIL_REL", "MODEL_RTOL", "MODEL_SEED", "MODEL_POINTS", "MujocoRun", "MujocoReport",
           "model_checks", "LoopPrograms", "build_loops", "run_loops", "rows_result", "agreement_checks", "arm_urdf_text",
           "mujoco_study", "mujoco_document", "ROBUSTNESS_GRID", "RobustnessRow", "robustness", "robustness_document"]

#: The agreement of issue 34 item 2: the MuJoCo loop's link angles within 1e-9 rad of the
#: project's sampled-data loop at every row (the two integrate the same RK4 steps; what is left
#: is the engines' arithmetic: 5e-15 rad measured on the Panda over 10 s).
TRAJECTORY_RAD = 1e-9
#: ... and each joint's tail max|e| within 1e-6 of the project's, relative.
TAIL_REL = 1e-6
#: M(q) and the bias forces of two engines in double: a few ulp of the largest entry, 1e-12
#: relative leaves ~1e3 ulp (2e-15 measured).
MODEL_RTOL = 1e-12
#: The seed and the number of the model check's configurations (q, dq, qm uniform, stated).
MODEL_SEED, MODEL_POINTS = 34, 20


def _mujoco_paths() -> tuple[Path, Path]:
    """(include folder, libmujoco) of the installed mujoco wheel."""
    import mujoco  # the optional mujoco extra
    root = Path(mujoco.__file__).resolve().parent
    libraries = sorted(root.glob("libmujoco.so*")) + sorted(root.glob("libmujoco*.dylib"))
    if not libraries or not (root / "include" / "mujoco" / "mujoco.h").is_file():
        raise ParameterError(f"mujoco: the wheel at {root} has no libmujoco or no include/mujoco/mujoco.h to link "
                             "the C loop against")
    return root / "include", libraries[0]


def _addresses(m, names: tuple[str, ...]) -> tuple[list[int], list[int]]:
    """(qpos addresses, dof addresses) of the joints ``names`` of the compiled model ``m``."""
    import mujoco  # the optional mujoco extra
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name) for name in names]
    return [int(m.jnt_qposadr[i]) for i in ids], [int(m.jnt_dofadr[i]) for i in ids]


def _full_inertia(m, d) -> np.ndarray:
    """The dense (nv, nv) inertia matrix after mj_forward."""
    import mujoco  # the optional mujoco extra
    full = np.zeros((m.nv, m.nv))
    try:
        mujoco.mj_fullM(m, d, full)             # the later 3.x: (m, d, dst)
    except TypeError:
        mujoco.mj_fullM(m, full, d.qM)          # the earlier 3.x: (m, dst, M)
    return full


#: The model check's quantities, each a record: name, and how it is compared.
_MODEL_CHECKS = (("M", "M(q), eq. (1)"), ("h", "C(q, dq) dq + G(q), eq. (1)"), ("rotor", "rotor inertias diag(Jm), eq. (2)"),
                 ("spring", "spring forces K (qm - q), eq. (1)-(2)"))


def _not_compared(why: str) -> list[Comparison]:
    """Every model check failed, not compared, saying ``why``."""
    nan = float("nan")
    return [Comparison(name=f"model {label}: MuJoCo vs the project's model", method=f"not compared: {why}",
                       max_abs=nan, max_rel=nan, max_ulp=nan, tolerance=MODEL_RTOL, passed=False)
            for _, label in _MODEL_CHECKS]


def model_checks(scenario: ScenarioParams, model: MujocoModel, *, points: int = MODEL_POINTS,
                 seed: int = MODEL_SEED) -> list[Comparison]:
    """MuJoCo's M(q), bias forces, rotor inertias and spring forces against the project's
    model of eq. (1)-(2), at ``points`` seeded states: q, qm uniform in [-pi, pi] rad (the
    URDF's limits are not the model's), dq uniform in [-2, 2] rad/s, the rotors at rest.  A
    model MuJoCo cannot load, or without a joint the loop reads, fails every check."""
    import mujoco  # the optional mujoco extra
    try:
        m = mujoco.MjModel.from_xml_string(model.xml)
    except ValueError as exc:
        return _not_compared(f"MuJoCo cannot load the model: {str(exc).splitlines()[0]}")
    missing = [name for name in (*model.links, *model.motors) if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name) < 0]
    if missing:
        return _not_compared(f"the model has no joint {', '.join(missing)}")
    d = mujoco.MjData(m)
    n = model.n
    plant = build_plant(scenario.actual)
    link_q, link_v = _addresses(m, model.links)
    motor_q, motor_v = _addresses(m, model.motors)
    rng = np.random.default_rng(seed)
    got = {key: [] for key, _ in _MODEL_CHECKS}
    want = {key: [] for key in got}
    K = np.asarray(scenario.actual.stiffness, dtype=float)
    for _ in range(points):
        q, dq, qm = rng.uniform(-np.pi, np.pi, n), rng.uniform(-2.0, 2.0, n), rng.uniform(-np.pi, np.pi, n)
        d.qpos[:], d.qvel[:] = 0.0, 0.0
        d.qpos[link_q], d.qvel[link_v], d.qpos[motor_q] = q, dq, qm
        mujoco.mj_forward(m, d)
        full = _full_inertia(m, d)
        got["M"].append(full[np.ix_(link_v, link_v)])
        want["M"].append(np.asarray(plant.M(q)))
        got["h"].append(d.qfrc_bias[link_v])
        want["h"].append(np.asarray(plant.C(q, dq)) @ dq + np.asarray(plant.G(q)).ravel())
        # the rotor block is diag(Jm), uncoupled from the links (eq. (2))
        got["rotor"].append(np.concatenate([full[np.ix_(motor_v, motor_v)].ravel(),
                                            full[np.ix_(link_v, motor_v)].ravel()]))
        want["rotor"].append(np.concatenate([np.diag(scenario.actual.motor_inertias).ravel(), np.zeros(n * n)]))
        # the tendon's spring: K (qm - q) on the links, K (q - qm) on the rotors
        got["spring"].append(np.concatenate([d.qfrc_passive[link_v], d.qfrc_passive[motor_v]]))
        want["spring"].append(np.concatenate([K * (qm - q), K * (q - qm)]))
    out = []
    for key, label in _MODEL_CHECKS:
        a, r = np.concatenate([np.ravel(v) for v in got[key]]), np.concatenate([np.ravel(v) for v in want[key]])
        diff = float(np.max(np.abs(a - r)))
        scale = max(float(np.max(np.abs(r))), np.finfo(float).tiny)
        out.append(Comparison(name=f"model {label}: MuJoCo vs the project's model",
                              method=f"{points} states, seed {seed}: q, qm ~ U(-pi, pi), dq ~ U(-2, 2), dqm = 0; "
                                     "MuJoCo mj_fullM, qfrc_bias, qfrc_passive",
                              max_abs=diff, max_rel=diff / scale, max_ulp=float("nan"), tolerance=MODEL_RTOL,
                              passed=bool(np.isfinite(diff) and diff / scale <= MODEL_RTOL)))
    return out


@dataclass(frozen=True)
class MujocoRun:
    """The two loops' rows (each column by name, the module demo's CSV) and their wall times."""

    mujoco: dict[str, np.ndarray]
    project: dict[str, np.ndarray]
    mujoco_wall_s: float
    project_wall_s: float
    mujoco_status: int
    project_status: int
    mujoco_stderr: str
    project_stderr: str


def _forces(scenario: ScenarioParams, prefix: str) -> ca.Function:
    """``<prefix>_mujoco_forces(t, x) -> tau_d(t) - F(dq)``: what eq. (1) adds on the links and
    MuJoCo's model has not (the disturbance, the Coulomb friction friction_i sign(dq_i))."""
    n = scenario.n
    t, x = ca.SX.sym("t"), ca.SX.sym("x", 4 * n)
    f = build_disturbance(scenario.disturbance)(t) - build_plant(scenario.actual).F(x[n:2 * n])
    return ca.Function(f"{prefix}_mujoco_forces", [t, x], [f], ["t", "x"], ["f"])


def _run(exe: Path, T: float, cwd: Path) -> tuple[dict[str, np.ndarray], float, int, str]:
    started = time.perf_counter()
    with DemoRun(exe, T, cwd=cwd) as run:
        table = run.table()
    return table, time.perf_counter() - started, int(run.status), run.stderr


@dataclass(frozen=True)
class LoopPrograms:
    """The two programs of a scenario's controller: the loop through a MuJoCo model (it loads
    ``model.xml`` from the folder it runs in) and the module's demo, the project's loop."""

    mujoco: Path
    project: Path


def build_loops(controller: Controller, scenario: ScenarioParams, model: MujocoModel, work: Path) -> LoopPrograms:
    """Generate ``controller``'s module (with its demo) into ``work/module`` and the MuJoCo
    loop, reading the plant by ``model``'s joint and actuator names, into ``work/loop``; build
    both programs.  The MuJoCo loop loads any model file with those names: the robustness grid
    builds it once."""
    include_dir, library = _mujoco_paths()
    spec = controller_module_spec(controller, scenario)
    module = generate_controller_module(controller, scenario, work / "module")
    state = tuple((j, kind) for names, kind in ((model.links, "qpos"), (model.links, "qvel"), (model.motors, "qpos"),
                                                 (model.motors, "qvel")) for j in names)
    plant = MujocoPlant(model_file="model.xml", state=state, actuators=model.motors,
                        forces=_forces(scenario, spec.prefix), force_joints=model.links)
    write_mujoco_loop(spec, plant, work / "loop")
    loop_exe = build_mujoco_loop(spec, module, work / "loop", work / "loop" / mujoco_program(spec),
                                 include_dir=include_dir, library=library)
    px = spec.prefix
    demo_exe = build([module / f"{px}_demo.c", module / f"{px}.c", module / f"{px}_kernels.c", module / f"{px}_plant.c"],
                     module / f"{px}_demo", flags=MODULE_FLAGS, program=True, includes=(module,))
    return LoopPrograms(mujoco=loop_exe, project=demo_exe)


def run_loops(controller: Controller, scenario: ScenarioParams, model: MujocoModel, model_file: Path,
              work: Path) -> MujocoRun:
    """:func:`build_loops` into ``work``, then each program over the scenario's T; the MuJoCo
    one in the folder of ``model_file``, which must be named ``model.xml``."""
    if model_file.name != "model.xml":
        raise ValueError(f"run_loops: the loop loads model.xml, not {model_file.name}")
    programs = build_loops(controller, scenario, model, work)
    mj, mj_wall, mj_status, mj_err = _run(programs.mujoco, scenario.T, model_file.parent)
    pr, pr_wall, pr_status, pr_err = _run(programs.project, scenario.T, work)
    return MujocoRun(mujoco=mj, project=pr, mujoco_wall_s=mj_wall, project_wall_s=pr_wall, mujoco_status=mj_status,
                     project_status=pr_status, mujoco_stderr=mj_err, project_stderr=pr_err)


def rows_result(scenario: ScenarioParams, controller: str, table: dict[str, np.ndarray], wall_s: float) -> SimulationResult:
    """A loop's rows as ``simulate``'s result record (metrics and envelopes over the rows)."""
    n = scenario.n
    cols = trajectory_columns(n)
    assert list(table) == cols, (list(table), cols)
    block = lambda names: np.stack([table[c] for c in names], axis=1)      # noqa: E731
    q = [f"q{i + 1}" for i in range(n)]
    y = block(q + [f"dq{i + 1}" for i in range(n)] + [f"qm{i + 1}" for i in range(n)] + [f"dqm{i + 1}" for i in range(n)])
    return result_from_rows(scenario, controller, table["t"], y, block([f"q_d{i + 1}" for i in range(n)]),
                            block([f"dq_d{i + 1}" for i in range(n)]), block([f"tau{i + 1}" for i in range(n)]),
                            wall_s=wall_s, compile_s=0.0)


def agreement_checks(scenario: ScenarioParams, mujoco: SimulationResult, project: SimulationResult) -> list[Comparison]:
    """The trajectory (link and motor angles at every row, absolute, :data:`TRAJECTORY_RAD`)
    and each joint's tail max|e| (relative, :data:`TAIL_REL`) of the MuJoCo loop against the
    project's.  Over the rows both loops ran: a loop that stopped before the other (at the
    constraint) fails the trajectory checks, its rows still compared."""
    out = []
    rows = min(mujoco.t.size, project.t.size)
    same_times = rows > 0 and bool(np.array_equal(mujoco.t[:rows], project.t[:rows]))
    method = (f"{rows} rows every {project.metrics.dt:g} s over T = {scenario.T:g} s, the controller at "
              f"Ts = {scenario.Ts:g} s; the project's loop is the module's demo (RK4 between samples)")
    if mujoco.t.size != project.t.size:
        method += (f"; the loops ran {mujoco.t.size} and {project.t.size} rows (MuJoCo's, the project's): the rows "
                   "both ran are compared, and a loop that stopped before the other fails")
    n = scenario.n
    for label, cols in (("link angles q", slice(0, n)), ("motor angles qm", slice(2 * n, 3 * n))):
        a, r = mujoco.y[:rows, cols], project.y[:rows, cols]
        diff = float(np.max(np.abs(a - r))) if same_times else float("nan")
        out.append(Comparison(name=f"trajectory {label}: MuJoCo loop vs the project's sampled-data loop",
                              method=method if same_times else "not compared: the loops' rows differ in time",
                              max_abs=diff, max_rel=diff / max(float(np.max(np.abs(r))), 1e-300) if same_times else diff,
                              max_ulp=float("nan"), tolerance=TRAJECTORY_RAD,
                              passed=bool(same_times and mujoco.t.size == project.t.size and np.isfinite(diff)
                                          and diff <= TRAJECTORY_RAD)))
    a, r = np.asarray(mujoco.metrics.tail_max_abs_e), np.asarray(project.metrics.tail_max_abs_e)
    rel = float(np.max(np.abs(a - r) / np.maximum(np.abs(r), 1e-300)))
    out.append(Comparison(name="tail max|e| per joint: MuJoCo loop vs the project's sampled-data loop",
                          method=f"t >= T/2 of the rows; MuJoCo {', '.join(f'{v:.6e}' for v in a)} rad, the "
                                 f"project's {', '.join(f'{v:.6e}' for v in r)} rad",
                          max_abs=float(np.max(np.abs(a - r))), max_rel=rel, max_ulp=float("nan"), tolerance=TAIL_REL,
                          passed=bool(np.isfinite(rel) and rel <= TAIL_REL)))
    return out


@dataclass(frozen=True)
class MujocoReport:
    """What ``fjrm-cg mujoco`` found (mujoco.json).

    Attributes
    ----------
    checks : the model checks, then the agreement checks (:class:`~verification.compare.Comparison`);
        with effects, the model checks alone (of the model without them: the loop's plant is
        not the project's, so its rows are compared in ``tails``, not checked).
    undone : what MuJoCo's URDF importer changed in the plant and the model reset.
    effects : the physics added to the MuJoCo model beyond eq. (1)-(2).
    tails : per joint, (the MuJoCo loop's tail max|e|, the project's) [rad]; empty without rows.
    result : the MuJoCo loop's run as ``simulate``'s record (its rows, metrics, envelopes).
    mujoco_wall_s, project_wall_s : each program's wall time over T, its build excluded [s].
    """

    scenario: str
    controller: str
    T: float
    Ts: float
    model_file: Path
    model_xml: str = dataclasses.field(repr=False)
    links: tuple[str, ...]
    undone: tuple[str, ...]
    effects: MujocoEffects
    checks: tuple[Comparison, ...]
    tails: tuple[tuple[float, float], ...]
    result: SimulationResult | None
    mujoco_wall_s: float
    project_wall_s: float
    failure: str = ""

    @property
    def passed(self) -> bool:
        return not self.failure and all(c.passed for c in self.checks)

    def as_dict(self) -> dict:
        return {"scenario": self.scenario, "controller": self.controller, "T": self.T, "Ts": self.Ts,
                "passed": self.passed, "failure": self.failure or None, "model": self.model_file.name,
                "importer_changes_undone": list(self.undone), "effects": self.effects.as_dict(),
                "effects_described": self.effects.describe(), "checks": [c.as_dict() for c in self.checks],
                "tail_max_abs_e": {"mujoco": [a for a, _ in self.tails], "project": [b for _, b in self.tails]},
                "wall_s": {"mujoco_loop": self.mujoco_wall_s, "project_loop": self.project_wall_s}}


def arm_urdf_text(scenario: ScenarioParams, folder: Path) -> str | None:
    """The text of the URDF an arm scenario names (relative to ``folder``, the scenario file's),
    read as every input file is (:func:`~fjrm_cg.io.input_file.read_input_file`); None for a
    planar chain."""
    arm = scenario.actual
    if not isinstance(arm, ArmParams):
        return None
    path = resolve_urdf(arm.urdf, folder, "actual.urdf")
    raw = read_input_file(path, what="a URDF file", max_bytes=MAX_URDF_BYTES)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ParameterError(f"{path}: not UTF-8 text; expected a URDF file") from None


def _last_line(err: str, status: int) -> str:
    return (err.strip().splitlines() or [f"status {status}"])[-1]


def _failure(runs: MujocoRun) -> str:
    """Why the run is not whole ("" when both loops ran to T): a loop that stopped, or both (the
    controller then does not hold the arm in either engine, which is no disagreement of theirs)."""
    mj, pr = runs.mujoco_status != 0, runs.project_status != 0
    if mj and pr:
        return (f"both loops stopped, MuJoCo's with status {runs.mujoco_status} ({_last_line(runs.mujoco_stderr, runs.mujoco_status)}), "
                f"the project's with {runs.project_status} ({_last_line(runs.project_stderr, runs.project_status)}): "
                "the controller does not hold this arm in either engine")
    if mj:
        return f"the MuJoCo loop stopped with status {runs.mujoco_status}: {_last_line(runs.mujoco_stderr, runs.mujoco_status)}"
    if pr:
        return (f"the project's loop stopped with status {runs.project_status}: "
                f"{_last_line(runs.project_stderr, runs.project_status)}")
    return ""


def mujoco_study(controller: Controller, scenario: ScenarioParams, out: Path, *, urdf_text: str | None,
                 effects: MujocoEffects = MujocoEffects(), reporter: Reporter = SILENT) -> MujocoReport:
    """The model check, the two loops and their agreement; ``model.xml`` (the model the loop
    ran, with ``effects``) and the loops' build in ``out`` (``out/build``)."""
    stages = Stages(reporter, "mujoco stages", 2)
    stages.begin("the MuJoCo model of the actual plant, checked against eq. (1)-(2)")
    base = mujoco_model(scenario, urdf_text)
    checks = model_checks(scenario, base)
    model = mujoco_model(scenario, urdf_text, effects=effects) if effects.any else base
    model_file = write_text_atomic(out / "model.xml", model.xml)
    stages.begin(f"the C controller on the MuJoCo model and on the project's plant, T = {scenario.T:g} s")
    runs = run_loops(controller, scenario, model, model_file, out / "build")
    stages.close()
    failure = _failure(runs)
    result = rows_result(scenario, controller.name, runs.mujoco, runs.mujoco_wall_s) if runs.mujoco["t"].size else None
    tails: tuple[tuple[float, float], ...] = ()
    if result is not None and runs.project["t"].size:
        project = rows_result(scenario, controller.name, runs.project, runs.project_wall_s)
        tails = tuple(zip(result.metrics.tail_max_abs_e, project.metrics.tail_max_abs_e))
        if not effects.any:
            checks += agreement_checks(scenario, result, project)
    return MujocoReport(scenario=scenario.name, controller=controller.name, T=scenario.T, Ts=scenario.Ts,
                        model_file=model_file, model_xml=model.xml, links=model.links, undone=model.undone,
                        effects=effects, checks=tuple(checks),
                        tails=tails, result=result, mujoco_wall_s=runs.mujoco_wall_s,
                        project_wall_s=runs.project_wall_s, failure=failure)


#: issue 34 item 3's grid: each effect alone at two levels (docs/mujoco.md "Unmodelled
#: physics"), against the model without it.  Damping and friction of the order of a geared
#: joint's, armature of a link-side rotor, payloads up to a few kg, backlash of 0.1 and 1 mrad.
ROBUSTNESS_GRID = (("damping", (0.1, 1.0)), ("frictionloss", (0.1, 0.5)), ("armature", (0.01, 0.1)),
                   ("payload", (0.5, 2.0)), ("backlash", (1e-4, 1e-3)))


@dataclass(frozen=True)
class RobustnessRow:
    """One run of the grid: the effect (None for the model without effects), its value, and
    the MuJoCo loop's outcome."""

    effect: str | None
    value: float
    unit: str
    completed: bool
    stopped: str
    tail_max_abs_e: tuple[float, ...]

    @property
    def worst_tail(self) -> float:
        return max(self.tail_max_abs_e) if self.tail_max_abs_e else float("nan")

    def as_dict(self) -> dict:
        return {"effect": self.effect, "value": self.value, "unit": self.unit, "completed": self.completed,
                "stopped": self.stopped or None, "tail_max_abs_e": list(self.tail_max_abs_e)}


def robustness(controller: Controller, scenario: ScenarioParams, work: Path, *, urdf_text: str | None,
               grid=ROBUSTNESS_GRID, reporter: Reporter = SILENT) -> list[RobustnessRow]:
    """The MuJoCo loop over ``grid``, one effect at a time, and once without effects (the
    first row): the loop built once, each model in a folder of its own under ``work``."""
    base = mujoco_model(scenario, urdf_text)
    programs = build_loops(controller, scenario, base, work / "build")
    units = {f.name: f.metadata["unit"] for f in dataclasses.fields(MujocoEffects)}
    settings = [(None, 0.0)] + [(name, v) for name, values in grid for v in values]
    stages = Stages(reporter, "robustness runs", len(settings))
    rows = []
    for name, value in settings:
        stages.begin(f"{name or 'no effect'} {value:g}")
        model = base if name is None else mujoco_model(scenario, urdf_text,
                                                       effects=MujocoEffects(**{name: value}))
        folder = work / ("none" if name is None else f"{name}-{value:g}")
        folder.mkdir(parents=True, exist_ok=True)
        write_text_atomic(folder / "model.xml", model.xml)
        table, wall, status, err = _run(programs.mujoco, scenario.T, folder)
        result = rows_result(scenario, controller.name, table, wall) if status == 0 and table["t"].size else None
        rows.append(RobustnessRow(effect=name, value=value, unit=units.get(name, ""), completed=result is not None,
                                  stopped="" if result is not None else (err.strip().splitlines() or [f"status {status}"])[-1],
                                  tail_max_abs_e=tuple(result.metrics.tail_max_abs_e) if result is not None else ()))
    stages.close()
    return rows


def robustness_document(scenario: ScenarioParams, controller: str, rows: list[RobustnessRow]) -> Document:
    """The grid as a table: each effect's worst joint tail max|e| and its ratio to the model
    without effects."""
    base = rows[0].worst_tail
    body = []
    for r in rows:
        label = "none (the project's plant)" if r.effect is None else f"{r.effect} {r.value:g} {r.unit}"
        if r.completed:
            body.append((label, f"{r.worst_tail:.3e}", f"{r.worst_tail / base:.3g}" if base > 0 else "-", "yes"))
        else:
            body.append((label, "-", "-", f"no: {r.stopped}"))
    return Document(title=f"Robustness in MuJoCo: {scenario.name}, {controller}", blocks=(
        Paragraph(text=f"The generated C controller ({controller}) on the MuJoCo model of the actual plant, "
                       f"T = {scenario.T:g} s, Ts = {scenario.Ts:g} s; each effect alone (docs/mujoco.md "
                       "\"Unmodelled physics\"). Tail: t >= T/2, the worst joint."),
        table(("effect", "tail max|e| [rad]", "x the plant without it", "run completed"), body)))


def mujoco_document(report: MujocoReport) -> Document:
    """The run as a report (``report.html`` of the run folder): the checks with their verdicts,
    the importer's changes undone, the effects added and the tails beside the project's."""
    rows = [("PASS" if c.passed else "FAIL", c.name, "not compared" if np.isnan(c.max_abs) else f"{c.max_abs:.3e}",
             "-" if np.isnan(c.max_rel) else f"{c.max_rel:.3e}", f"{c.tolerance:g}", c.method) for c in report.checks]
    blocks: list = [
        Paragraph(text=f"The generated C controller ({report.controller}) of scenario `{report.scenario}` at "
                       f"Ts = {report.Ts:g} s on the MuJoCo model `{report.model_file.name}` of its actual plant, "
                       f"T = {report.T:g} s, against the project's model and sampled-data loop (docs/mujoco.md). "
                       + ("Every check passed." if report.passed else "**Not every check passed.**")),
        Heading(text="Checks"),
        table(("verdict", "check", "max abs", "max rel", "tolerance", "how"), rows)]
    if report.failure:
        blocks.append(Paragraph(text=f"**{report.failure}**"))
    if report.undone:
        blocks += [Heading(text="What MuJoCo's URDF importer changed, undone"), Bullets(items=report.undone)]
    if report.effects.any:
        blocks += [Heading(text="Added to the MuJoCo model (not in the project's plant)"),
                   Bullets(items=tuple(report.effects.describe()))]
    if report.tails:
        blocks += [Heading(text="Tail max|e| per joint (t >= T/2)"),
                   table(("joint", "MuJoCo loop [rad]", "project's loop [rad]"),
                         [(str(i + 1), f"{a:.4e}", f"{b:.4e}") for i, (a, b) in enumerate(report.tails)])]
    blocks.append(Paragraph(text=f"Wall time over T: the MuJoCo loop {report.mujoco_wall_s:.2f} s, the project's "
                                 f"{report.project_wall_s:.2f} s (their builds excluded)."))
    return Document(title=f"MuJoCo run: {report.scenario}, {report.controller}", blocks=tuple(blocks))
