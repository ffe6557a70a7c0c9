"""Sampled-data closed loops: a discrete-time controller at sample time Ts, the plant
integrated between samples with the torque held (zero-order hold).

:class:`SampledDataSimulator` compiles controller step and plant sub-steps together into
C (fast; the deployment study).  :mod:`fjrm_cg.crosscheck` drives the same loop with the
generated C module through ctypes and with the CasADi step Function.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from symbolic import (Controller, ParameterError, ScenarioParams, build_disturbance, build_plant,
                      build_plant_rk4, build_reference)

from .loop import CompiledLoop, LoopRunner

__all__ = ["SampledDataSimulator", "SampledTrace", "plant_substeps", "plant_sample_function",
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
    """The sampled-data loop compiled to C: x = [y; xi], one step per controller sample.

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
    """

    def __init__(self, scenario: ScenarioParams, controller: Controller, Ts: float, *,
                 params: np.ndarray | None = None, cache_dir: Path | str | None = None,
                 chunk_steps: int = 1000) -> None:
        p = controller_params(controller, Ts) if params is None else np.asarray(params, dtype=float)
        n = scenario.n
        nx = 4 * n + controller.sampled_state_size
        step = controller.step_function()
        substeps = plant_substeps(Ts)
        plant_rk4 = build_plant_rk4(build_plant(scenario.actual), build_disturbance(scenario.disturbance),
                                    limit=scenario.torque_limit)
        ty, yy = ca.SX.sym("t"), ca.SX.sym("y", 4 * n)
        errors = ca.Function("fjrm_errors", [ty, yy], [_errors(scenario, ty, yy)], {"cse": True})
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
        y0 = np.array(scenario.initial.vector)
        x0 = np.concatenate([y0, np.array(controller.parametric.init_sampled(0.0, y0, p)).ravel()])
        self.params = p
        self.Ts = Ts
        self.loop = CompiledLoop(
            scenario, controller, sample, dt=Ts, x0=x0,
            library=f"fjrm_sampled_{controller.name}_{controller.parametric.hold}_m{plant_substeps(Ts)}",
            cache_dir=cache_dir, chunk_steps=chunk_steps, params=p)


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
