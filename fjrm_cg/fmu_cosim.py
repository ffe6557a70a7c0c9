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
from .sampled import SampledDataSimulator, controller_measurement

__all__ = ["COSIM_TAIL", "FmuFiles", "export_fmus", "validate", "FmuRunner", "replay_against_c_api",
           "cosimulate", "CosimResult", "cosim_against_sampled"]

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


def cosimulate(files: FmuFiles, T: float, Ts: float, measured=None) -> CosimResult:
    """An fmpy master run as OMSimulator runs one: in Initialization Mode it reads the plant's
    outputs (its initial state), gives them to the controller and reads its torque (both FMUs
    compute their outputs there, the InitialUnknowns); then at each communication point it
    reads the plant's outputs, gives them to the controller, reads its torque (direct
    feedthrough), gives it to the plant and steps both by Ts.  Its time is the sum of its
    steps, and the last step is what is left to T (a step of rounding when the sum falls short:
    the controller holds, docs/deployment.md "FMU").  ``measured(t, y)`` makes the controller's
    input from the plant's outputs (default: them; a runtime reference appends q_d, dq_d, ddq_d)."""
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
            ctrl.fmu.setReal(c_in, measured(t, y))
            tau = ctrl.fmu.getReal(c_out)
            plant.fmu.setReal(p_in, tau)
            ctrl.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            plant.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            ts.append(t)
            ys.append(y)
            taus.append(tau)
            hs.append(h)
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
