"""The FMUs of a scenario's controller (issue 10, docs/deployment.md "FMU"): export, fmpy validation, the
controller FMU replayed against the C API, and the two FMUs co-simulated by a small fmpy
master against the project's own sampled-data run.

fmpy (the ``fmu`` extra) is the host; importing this module does not need it, running does.
"""

from __future__ import annotations

import ctypes
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codegen import CodegenError
from codegen.fmu import controller_fmu, plant_fmu
from symbolic import Controller, ScenarioParams, build_reference

from .cmodule import build_controller_module, controller_module_spec, generate_controller_module, module_prefix
from ..run.sampled import SampledDataSimulator, controller_measurement

__all__ = ["COSIM_TAIL", "FmuFiles", "export_fmus", "validate", "FmuRunner", "replay_against_c_api",
           "cosimulate", "CosimResult", "cosim_against_sampled", "CosimCheck", "cosim_check"]

#: The two-FMU loop's tail max |e| must be within 10% of the project's sampled-data run at the
#: same Ts (issue 10; the deployment study's criterion).
COSIM_TAIL = 0.10


def _fmpy():
    try:
        # fmpy is optional (the fmu extra): imported when an FMU is hosted, not with this module
        import fmpy
        import fmpy.fmi2            # (the fmu extra, as above)
        import fmpy.validation      # (the fmu extra, as above)
    except ImportError:
        raise CodegenError("the FMU host is fmpy: pip install 'fjrm-cg[fmu]'") from None
    return fmpy


@dataclass(frozen=True)
class FmuFiles:
    """The exported FMUs and the module they wrap."""

    controller: Path
    plant: Path
    module_dir: Path


def export_fmus(controller: Controller, scenario: ScenarioParams, out: Path) -> FmuFiles:
    """``out/<prefix>.fmu`` (the controller) and ``out/<prefix>_plant.fmu``, with the module
    generated under ``out/module``."""
    spec = controller_module_spec(controller, scenario)
    src = generate_controller_module(controller, scenario, out / "module")
    px = spec.prefix
    return FmuFiles(controller=controller_fmu(spec, src, out / f"{px}.fmu", stop=scenario.T),
                    plant=plant_fmu(spec, src, out / f"{px}_plant.fmu", stop=scenario.T), module_dir=src)


def validate(path: Path) -> list[str]:
    """fmpy's validation problems of an FMU (empty when it is clean)."""
    return list(_fmpy().validation.validate_fmu(str(path)))


class FmuRunner:
    """One FMU instantiated by fmpy (extracted into a private folder), its reals by name."""

    def __init__(self, path: Path, name: str) -> None:
        fmpy = _fmpy()
        self.md = fmpy.read_model_description(str(path))
        self._dir = tempfile.mkdtemp(prefix="fjrm-fmu-")
        fmpy.extract(str(path), self._dir)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.causality = {v.name: v.causality for v in self.md.modelVariables}
        self.fmu = fmpy.fmi2.FMU2Slave(guid=self.md.guid, unzipDirectory=self._dir,
                                       modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.log: list[str] = []       # the FMU's log messages
        self.fmu.instantiate(callbacks=self._callbacks(fmpy))

    def _callbacks(self, fmpy):
        from fmpy.logging import addLoggerProxy     # fmpy is optional: see _fmpy

        def logger(component, instance, status, category, message):
            self.log.append(message.decode(errors="replace"))

        cb = fmpy.fmi2.fmi2CallbackFunctions()
        cb.logger = fmpy.fmi2.fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmpy.fmi2.fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        cb.freeMemory = fmpy.fmi2.fmi2CallbackFreeMemoryTYPE(fmpy.free)
        addLoggerProxy(ctypes.byref(cb))
        self._keep = (cb, logger)       # the C side holds pointers to both
        return cb

    def refs(self, causality: str) -> list[int]:
        return [self.vr[n] for n, c in self.causality.items() if c == causality]

    def enter(self, t0: float = 0.0, parameters: dict[str, float] | None = None) -> None:
        """Set up the experiment at ``t0`` and enter Initialization Mode, ``parameters`` set there."""
        self.fmu.setupExperiment(startTime=t0)
        self.fmu.enterInitializationMode()
        if parameters:
            self.fmu.setReal([self.vr[k] for k in parameters], list(parameters.values()))

    def start(self, t0: float = 0.0, parameters: dict[str, float] | None = None) -> None:
        self.enter(t0, parameters)
        self.fmu.exitInitializationMode()

    def close(self) -> None:
        try:
            self.fmu.terminate()
            self.fmu.freeInstance()
        finally:
            shutil.rmtree(self._dir, ignore_errors=True)


def replay_against_c_api(files: FmuFiles, controller: Controller, scenario: ScenarioParams, work: Path,
                         ys: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """The controller FMU driven by the recorded measurements ``ys`` (samples, 4n) at t_k = k Ts
    (with a runtime reference's values at t_k after them), and the module's C API (ctypes) on the
    same sequence: (tau_fmu, tau_c), each (samples, n)."""
    measured = controller_measurement(controller, scenario)
    ys = np.array([measured(k * Ts, y) for k, y in enumerate(ys)])
    m = build_controller_module(files.module_dir, work / "replay_lib", prefix=module_prefix(controller)).ctypes()
    p = m.default_params()
    prep = m.prepare(p)
    xi = m.init(0.0, ys[0], p)
    tau_c = np.empty((len(ys), m.nu))
    u = np.zeros(m.nu)
    for k, y in enumerate(ys):
        status = m.step_prepared_raw(k * Ts, y, xi, prep, u)
        if status & ~m.limited_flag:      # LIMITED (a limit changed the torque) is a success
            raise RuntimeError(f"C API step returned {status} at sample {k}: {m.status_string(status)}")
        tau_c[k] = u
    f = FmuRunner(files.controller, "controller")
    try:
        f.start(0.0)
        vin, vout = f.refs("input"), f.refs("output")
        tau_f = np.empty_like(tau_c)
        for k, y in enumerate(ys):
            f.fmu.setReal(vin, list(map(float, y)))
            tau_f[k] = f.fmu.getReal(vout)
            f.fmu.doStep(currentCommunicationPoint=k * Ts, communicationStepSize=Ts)
    finally:
        f.close()
    return tau_f, tau_c


@dataclass(frozen=True)
class CosimResult:
    """The two-FMU loop: the master's time at each step (steps,), plant outputs (steps, 4n),
    torques (steps, n); what the master read in Initialization Mode: the plant's outputs and the
    torque they give (4n,), (n,); the steps' sizes (steps,)."""

    t: np.ndarray
    y: np.ndarray
    tau: np.ndarray
    y_init: np.ndarray
    tau_init: np.ndarray
    h: np.ndarray


def cosimulate(files: FmuFiles, T: float, Ts: float, measured=None, *, observer=None, record: bool = True
               ) -> CosimResult:
    """An fmpy master run as OMSimulator runs one: in Initialization Mode it reads the plant's
    outputs (its initial state), gives them to the controller and reads its torque (both FMUs
    compute their outputs there, the InitialUnknowns); then at each communication point it
    reads the plant's outputs, gives them to the controller, reads its torque (direct
    feedthrough), gives it to the plant and steps both by Ts.  Its time is the sum of its
    steps, and the last step is what is left to T (a step of rounding when the sum falls short:
    the controller holds, docs/deployment.md "FMU").  ``measured(t, y)`` makes the controller's
    input from the plant's outputs (default: them; a runtime reference appends q_d, dq_d, ddq_d).

    ``observer(t, y, u, tau)``, if given, sees every step as it happens (the plant's outputs, the
    controller's input and output); with ``record`` False the result keeps no step (its arrays
    hold the first and the last), so that memory does not grow with T (docs/reliability.md)."""
    measured = measured if measured is not None else (lambda t_, y_: list(y_))
    ctrl, plant = FmuRunner(files.controller, "controller"), FmuRunner(files.plant, "plant")
    try:
        ctrl.enter(0.0)
        plant.enter(0.0)
        c_in, c_out = ctrl.refs("input"), ctrl.refs("output")
        p_in, p_out = plant.refs("input"), plant.refs("output")
        y_init = np.array(plant.fmu.getReal(p_out))
        ctrl.fmu.setReal(c_in, measured(0.0, y_init))
        tau_init = np.array(ctrl.fmu.getReal(c_out))
        plant.fmu.setReal(p_in, list(tau_init))
        ctrl.fmu.exitInitializationMode()
        plant.fmu.exitInitializationMode()
        ts, ys, taus, hs = [], [], [], []
        t = 0.0
        while t < T:
            h = min(Ts, T - t)
            y = plant.fmu.getReal(p_out)
            u = measured(t, y)
            ctrl.fmu.setReal(c_in, u)
            tau = ctrl.fmu.getReal(c_out)
            plant.fmu.setReal(p_in, tau)
            ctrl.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            plant.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            if observer is not None:
                observer(t, y, u, tau)
            if record or not ts:
                ts.append(t)
                ys.append(y)
                taus.append(tau)
                hs.append(h)
            else:                   # the first step and the latest only
                ts[1:], ys[1:], taus[1:], hs[1:] = [t], [y], [tau], [h]
            t += h
    finally:
        ctrl.close()
        plant.close()
    return CosimResult(t=np.array(ts), y=np.array(ys), tau=np.array(taus), y_init=y_init, tau_init=tau_init,
                       h=np.array(hs))


def cosim_against_sampled(files: FmuFiles, controller: Controller, scenario: ScenarioParams, *,
                          cache_dir: Path | None = None) -> tuple[CosimResult, tuple[float, ...], tuple[float, ...]]:
    """The two-FMU loop and the project's sampled-data simulator at the scenario's Ts:
    (co-simulation, its tail max |e| per joint, the simulator's) [rad]."""
    Ts = scenario.Ts
    measured = controller_measurement(controller, scenario)
    co = cosimulate(files, scenario.T, Ts, lambda t, y: list(measured(t, y)))
    ref = SampledDataSimulator(scenario, controller, Ts, cache_dir=cache_dir).run().metrics.tail_max_abs_e
    n = scenario.n
    qd = np.asarray(build_reference(scenario.reference).map(len(co.t))(co.t[None, :])[0]).T
    e = co.y[:, :n] - qd
    late = co.t >= scenario.T / 2
    co_tail = tuple(float(np.abs(e[late, i]).max()) for i in range(n))
    return co, co_tail, tuple(float(v) for v in ref)


@dataclass(frozen=True)
class CosimCheck:
    """What ``fjrm-cg fmu`` reports of the two-FMU loop, computed as it runs (nothing kept per
    step): the loop's and the sampled-data simulator's tail max |e| per joint [rad], the
    controller FMU's torque against the C API's on the same measurements at every step (bit
    for bit, the largest difference [N m], the steps), the torque read in Initialization Mode
    [N m] and whether it is the first step's, and the last step's size [s]."""

    cosim_tail: tuple[float, ...]
    sampled_tail: tuple[float, ...]
    replay_identical: bool
    replay_max_abs_difference: float
    replay_samples: int
    tau_init: tuple[float, ...]
    init_is_first_step: bool
    last_step: float


#: Tail samples buffered before q_d is evaluated for them (one CasADi map call per block).
_TAIL_BLOCK = 10_000


def cosim_check(files: FmuFiles, controller: Controller, scenario: ScenarioParams, work: Path, *,
                cache_dir: Path | None = None) -> CosimCheck:
    """The two-FMU loop at the scenario's Ts with, at every step, the module's C API (ctypes)
    stepped on the controller FMU's own input (the replay of :func:`replay_against_c_api`,
    done in the loop) and the tail error accumulated: memory bounded whatever T
    (``fmu --T 1000`` grew past 1.6 GB holding every step)."""
    Ts = scenario.Ts
    n = scenario.n
    measured = controller_measurement(controller, scenario)
    m = build_controller_module(files.module_dir, work / "replay_lib", prefix=module_prefix(controller)).ctypes()
    p = m.default_params()
    prep = m.prepare(p)
    reference = build_reference(scenario.reference)
    state = {"xi": None, "diff": 0.0, "same": True, "k": 0, "tail": np.zeros(n)}
    u_c = np.zeros(m.nu)

    def observe(t: float, y, u, tau) -> None:
        u = np.asarray(u, dtype=float)
        if state["xi"] is None:
            state["xi"] = m.init(0.0, u, p)
        # at the FMU's own sample time k Ts (the master's summed t differs from it by rounding)
        status = m.step_prepared_raw(state["k"] * Ts, u, state["xi"], prep, u_c)
        if status & ~m.limited_flag:      # LIMITED (a limit changed the torque) is a success
            raise RuntimeError(f"C API step returned {status} at sample {state['k']}: {m.status_string(status)}")
        tau = np.asarray(tau, dtype=float)
        state["same"] = state["same"] and bool(np.array_equal(tau, u_c))
        state["diff"] = max(state["diff"], float(np.abs(tau - u_c).max()))
        state["k"] += 1
        if t >= scenario.T / 2:
            tail_t.append(t)
            tail_q.append(y[:n])
            if len(tail_t) == _TAIL_BLOCK:
                flush()

    def flush() -> None:
        """The buffered tail samples' |q - q_d(t)| into the running maximum (q_d in one map call)."""
        if tail_t:
            qd = np.asarray(reference.map(len(tail_t))(np.array(tail_t)[None, :])[0]).T
            state["tail"] = np.maximum(state["tail"], np.abs(np.array(tail_q) - qd).max(axis=0))
            tail_t.clear()
            tail_q.clear()

    tail_t: list[float] = []
    tail_q: list = []
    co = cosimulate(files, scenario.T, Ts, lambda t, y: list(measured(t, y)), observer=observe, record=False)
    flush()
    ref = SampledDataSimulator(scenario, controller, Ts, cache_dir=cache_dir).run().metrics.tail_max_abs_e
    return CosimCheck(cosim_tail=tuple(float(v) for v in state["tail"]), sampled_tail=tuple(float(v) for v in ref),
                      replay_identical=state["same"], replay_max_abs_difference=state["diff"],
                      replay_samples=state["k"], tau_init=tuple(float(v) for v in co.tau_init),
                      init_is_first_step=bool(np.array_equal(co.tau_init, co.tau[0])), last_step=float(co.h[-1]))
