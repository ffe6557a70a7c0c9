"""Sampled-data closed loops: a discrete-time controller at sample time Ts, the plant
integrated between samples with the torque held (zero-order hold).

:class:`SampledDataSimulator` compiles controller step and plant sub-steps together into
C (fast; the deployment study), with ideal sensors or the sensors of a
:class:`~fjrm_cg.run.sensors.SensorModel` (quantisation, noise, delay, differenced velocities)
inside the compiled step.  :mod:`fjrm_cg.studies.crosscheck` drives the same loop with the
generated C module through ctypes and with the CasADi step Function.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import casadi as ca
import numpy as np

from symbolic import (Controller, ParameterError, ScenarioParams, close_reference, build_disturbance, build_plant,
                      build_plant_rk4, build_reference)

from .loop import CompiledLoop, LoopRunner
from .sensors import NoiseSequence, SensorModel, sensor_function, sensor_runtime_size

__all__ = ["controller_measurement", "SampledDataSimulator", "SampledTrace", "plant_substeps", "plant_sample_function",
           "controller_params", "PLANT_MAX_SUBSTEP"]

#: Plant RK4 sub-step bound of the sampled-data loops and the C demo [s].
PLANT_MAX_SUBSTEP = 1e-4


def plant_substeps(Ts: float) -> int:
    """RK4 sub-steps of the plant per sample: ceil(Ts / 1e-4)."""
    return max(1, math.ceil(Ts / PLANT_MAX_SUBSTEP - 1e-9))


def controller_params(controller: Controller, Ts: float) -> np.ndarray:
    """The controller's default parameter vector with the sample time set to ``Ts`` [s]."""
    try:
        par = controller.require_parametric()
    except ValueError as exc:
        raise ParameterError(str(exc)) from None
    if not (math.isfinite(Ts) and Ts > 0):
        raise ParameterError(f"Ts = {Ts}: must be a finite number > 0 [s]")
    p = par.defaults_array()
    p[par.params.slice("Ts")] = Ts
    return p


def controller_measurement(controller: Controller, scenario: ScenarioParams) -> Callable[[float, np.ndarray], np.ndarray]:
    """``(t, y) -> m``: what ``controller`` measures at t [s] from the plant state y (4n,): y
    itself, then for a runtime-reference controller the scenario's q_d, dq_d, ddq_d at t (7n,),
    as the demo and the FMU master feed the generated step (the reference built once)."""
    if not controller.reference_inputs:
        return lambda t, y: np.asarray(y, dtype=float).ravel()
    reference = build_reference(scenario.reference)
    return lambda t, y: np.concatenate([np.asarray(y, dtype=float).ravel(),
                                        *(np.asarray(v, dtype=float).ravel() for v in reference(t))])


def plant_sample_function(scenario: ScenarioParams, substeps: int) -> ca.Function:
    """``(y, tau, t, Ts) -> y_next``: the plant over one sample Ts [s] in ``substeps`` RK4 steps
    with the torque held (zero-order hold), saturated at the scenario's torque limit."""
    n = scenario.n
    rk4 = build_plant_rk4(build_plant(scenario.actual), build_disturbance(scenario.disturbance),
                          limit=scenario.torque_limit)
    y = ca.SX.sym("y", 4 * n)
    u = ca.SX.sym("u", n)
    t = ca.SX.sym("t")
    Ts = ca.SX.sym("Ts")
    h = Ts / substeps
    yk = y
    for j in range(substeps):
        yk = rk4(yk, u, t + j * h, h)
    return ca.Function("fjrm_plant_sample", [y, u, t, Ts], [yk], ["y", "tau", "t", "Ts"], ["y_next"],
                       {"cse": True})


class SampledDataSimulator(LoopRunner):
    """The sampled-data loop compiled to C: x = [y; xs], one step per controller sample.

    With sensors that are not ideal the loop state is x = [y; xs; mem; tau_hold]: mem (2n)
    the previous measured [q; qm] (differenced velocities only), tau_hold (n) the torque
    computed at the previous sample (a one-sample delay only); the controller gets the
    measurement of :func:`~fjrm_cg.run.sensors.sensor_function`, the errors and the metrics are
    those of the true state, and the monitored torque is the applied one.

    Parameters
    ----------
    scenario : ScenarioParams
        Horizon T and the plant; ``scenario.dt`` is not used (the step is Ts).
    controller : Controller
        Must have a parametric form (its discrete-time update).
    Ts : float
        Controller sample time [s].
    params : array, optional
        Parameter vector (default: the controller's defaults with Ts).
    sensors : SensorModel, optional
        The sensors (default, or an ideal model: exact measurements, no delay; the loop, its
        library and its numbers are then those of before).  Counts and noise levels are
        runtime inputs: :meth:`with_sensors` changes them without compiling again.
    """

    def __init__(self, scenario: ScenarioParams, controller: Controller, Ts: float, *,
                 params: np.ndarray | None = None, cache_dir: Path | str | None = None,
                 chunk_steps: int = 1000, sensors: SensorModel | None = None) -> None:
        p = controller_params(controller, Ts) if params is None else np.asarray(params, dtype=float)
        n = scenario.n
        if controller.reference_inputs:     # a runtime reference: the scenario's, given back (MX for a spline)
            controller = close_reference(controller, build_reference(scenario.reference))
        sensors = None if sensors is None or sensors.ideal else sensors
        nx = 4 * n + controller.sampled_state_size
        step = controller.step_function()
        substeps = plant_substeps(Ts)
        plant_rk4 = build_plant_rk4(build_plant(scenario.actual), build_disturbance(scenario.disturbance),
                                    limit=scenario.torque_limit)
        sym = ca.MX if scenario.reference.sampled else ca.SX      # a spline reference is MX
        ty, yy = sym.sym("t"), sym.sym("y", 4 * n)
        errors = ca.Function("fjrm_errors", [ty, yy], [_errors(scenario, ty, yy)], {"cse": True} if sym is ca.SX else {})
        self.params = p
        self.Ts = Ts
        self.sensors = sensors
        self._scenario = scenario
        self._parametric = controller.parametric
        library = f"fjrm_sampled_{controller.name}_{controller.parametric.hold}_m{plant_substeps(Ts)}"
        y0 = np.array(scenario.initial.vector)
        if sensors is None:
            # MX over SX Functions: the generated C holds the controller step and one plant RK4 step
            # once each, and calls the plant step ``substeps`` times (plant_sample_function unrolls
            # them into one SX graph: the same operations, but gcc compiles every copy).
            x = ca.MX.sym("x", nx)
            t = ca.MX.sym("t")
            P = ca.MX.sym("p", p.size)
            y, xs = x[:4 * n], x[4 * n:]
            out = step(t, y, xs, P)
            tau, xs_next = out[0], out[1]
            h = P[controller.parametric.params.slice("Ts")] / substeps
            yk = y
            for j in range(substeps):
                yk = plant_rk4(yk, tau, t + j * h if j else t, h)
            sample = ca.Function("fjrm_sample_step", [x, t, P], [ca.vertcat(yk, xs_next),
                                                                 ca.vertcat(errors(t, y), tau)],
                                 ["x", "t", "p"], ["x_next", "mon"])
            x0 = np.concatenate([y0, np.array(controller.parametric.init_sampled(0.0, y0, p)).ravel()])
            self.sample = sample
            self.loop = CompiledLoop(
                scenario, controller, sample, dt=Ts, x0=x0, library=library,
                cache_dir=cache_dir, chunk_steps=chunk_steps, params=p)
            return
        delay, velocity = sensors.structure
        differenced = velocity == "differenced"
        measure = sensor_function(n, velocity)
        nr = sensor_runtime_size(n)
        nmem = 2 * n if differenced else 0
        nhold = n if delay else 0
        x = ca.MX.sym("x", nx + nmem + nhold)
        t = ca.MX.sym("t")
        w = ca.MX.sym("w", 4 * n)
        P = ca.MX.sym("p", p.size + nr)
        Pc, r = P[:p.size], P[p.size:]
        y, xs = x[:4 * n], x[4 * n:nx]
        Ts_sym = Pc[controller.parametric.params.slice("Ts")]
        if differenced:
            mem = x[nx:nx + nmem]
            y_meas, mem_next = measure(y, w, r, mem, Ts_sym)
        else:
            y_meas, mem_next = measure(y, w, r), ca.MX(0, 1)
        out = step(t, y_meas, xs, Pc)
        tau, xs_next = out[0], out[1]
        applied = x[nx + nmem:] if delay else tau
        h = Ts_sym / substeps
        yk = y
        for j in range(substeps):
            yk = plant_rk4(yk, applied, t + j * h if j else t, h)
        held = tau if delay else ca.MX(0, 1)
        sample = ca.Function("fjrm_sample_step", [x, t, w, P], [ca.vertcat(yk, xs_next, mem_next, held),
                                                                ca.vertcat(errors(t, y), applied)],
                             ["x", "t", "w", "p"], ["x_next", "mon"])
        self.sample = sample
        self._measure = measure
        P0, x0 = self._sensor_start(sensors)
        self.loop = CompiledLoop(
            scenario, controller, sample, dt=Ts, x0=x0, library=f"{library}_s{delay}{velocity[0]}",
            cache_dir=cache_dir, chunk_steps=chunk_steps, params=P0, inputs=NoiseSequence(sensors.seed, 4 * n))

    def _sensor_start(self, sensors: SensorModel) -> tuple[np.ndarray, np.ndarray]:
        """The loop's runtime vector [p; r] and initial state [y0; xs0; mem0; 0] for ``sensors``:
        the controller starts from the noise-free measurement of y0, mem0 is the noise-free
        reading of [q0 - Ts dq0; qm0 - Ts dqm0], and the held torque of a delayed loop is 0."""
        sc = self._scenario
        n = sc.n
        p = self.params
        r = sensors.runtime(n)
        y0 = np.array(sc.initial.vector)
        zero = np.zeros(4 * n)
        parts = []
        if sensors.velocity == "differenced":
            back = y0 - self.Ts * np.concatenate([y0[n:2 * n], y0[n:2 * n], y0[3 * n:], y0[3 * n:]])
            mem0 = np.asarray(self._measure(back, zero, r, np.zeros(2 * n), self.Ts)[1]).ravel()
            y_meas0 = np.asarray(self._measure(y0, zero, r, mem0, self.Ts)[0]).ravel()
            parts.append(mem0)
        else:
            y_meas0 = np.asarray(self._measure(y0, zero, r)).ravel()
        if sensors.delay:
            parts.append(np.zeros(n))
        xs0 = np.array(self._parametric.init_sampled(0.0, y_meas0, p)).ravel()
        return np.concatenate([p, r]), np.concatenate([y0, xs0, *parts])

    def with_params(self, scenario: ScenarioParams, params: np.ndarray) -> "SampledDataSimulator":
        """This simulator with the controller's parameter vector ``params`` (gains, Ts, nominal
        plant, limits: the parametric form's ``params``) and its initial controller state;
        ``scenario`` is recorded with the results (its gains those of ``params``).  Nothing is
        built or loaded again (the tuner's candidates, ``tune --sampled``).

        Raises
        ------
        ValueError
            ``params`` has another size than the controller's parameter vector.
        """
        p = np.asarray(params, dtype=float)
        if p.shape != self.params.shape:
            raise ValueError(f"with_params: {p.shape[0] if p.ndim else 0} parameters, the controller has "
                             f"{self.params.size}")
        out = copy.copy(self)
        out.params = p
        if self.sensors is None:
            y0 = np.array(self._scenario.initial.vector)
            x0 = np.concatenate([y0, np.array(self._parametric.init_sampled(0.0, y0, p)).ravel()])
            out.loop = self.loop.rebound(scenario, p, x0=x0)
        else:
            P, x0 = out._sensor_start(self.sensors)
            out.loop = self.loop.rebound(scenario, P, x0=x0,
                                         inputs=NoiseSequence(self.sensors.seed, 4 * self._scenario.n))
        return out

    def with_sensors(self, sensors: SensorModel) -> "SampledDataSimulator":
        """This simulator with other counts, noise levels or seed (same delay and velocity
        mode: the compiled library is reused, nothing is built or loaded again).

        Raises
        ------
        ValueError
            This simulator was built without sensors, or ``sensors`` has another delay or
            velocity mode.
        """
        if self.sensors is None:
            raise ValueError("with_sensors: this simulator was built with ideal sensors (build it with a SensorModel)")
        if sensors.structure != self.sensors.structure:
            raise ValueError(f"with_sensors: (delay, velocity) = {sensors.structure}, the compiled loop's is "
                             f"{self.sensors.structure}")
        P, x0 = self._sensor_start(sensors)
        out = copy.copy(self)
        out.sensors = sensors
        out.loop = self.loop.rebound(self._scenario, P, x0=x0, inputs=NoiseSequence(sensors.seed, 4 * self._scenario.n))
        return out


def _errors(scenario: ScenarioParams, t: ca.SX, y: ca.SX) -> ca.SX:
    """[e; de] = [q - q_d(t); dq - dq_d(t)]."""
    n = scenario.n
    qd, dqd, _ = build_reference(scenario.reference)(t)
    return ca.vertcat(y[:n] - qd, y[n:2 * n] - dqd)


@dataclass(frozen=True)
class SampledTrace:
    """Every sample of a sampled-data run: t (K,), y (K, 4n) at the samples, tau (K, n)."""

    t: np.ndarray
    y: np.ndarray
    tau: np.ndarray
