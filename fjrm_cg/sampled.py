"""Sampled-data closed loops: a discrete-time controller at sample time Ts, the plant
integrated between samples with the torque held (zero-order hold).

Three drivers of the same loop:

- :class:`SampledDataSimulator`: controller step and plant sub-steps compiled together
  into C (fast; the deployment study);
- :func:`run_with_module`: the generated C module, called through ctypes once per sample,
  drives the loop (the deployed code, as a user would call it);
- :func:`run_with_casadi`: the CasADi step Function evaluated by CasADi's virtual machine
  (the symbolic reference).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import casadi as ca
import numpy as np

from codegen.ctypes_api import CtypesModule
from symbolic import (Controller, ParameterError, ScenarioParams, build_disturbance, build_plant,
                      build_plant_rk4, build_reference)

from .cmodule import PLANT_MAX_SUBSTEP, sampled_state_size, step_function
from .simulate import ConstraintViolation, Divergence, _LoopSimulator

__all__ = ["SampledDataSimulator", "SampledTrace", "plant_substeps", "controller_params",
           "run_with_module", "run_with_casadi"]


def plant_substeps(Ts: float) -> int:
    """RK4 sub-steps of the plant per sample: ceil(Ts / 1e-4)."""
    return max(1, math.ceil(Ts / PLANT_MAX_SUBSTEP - 1e-9))


def controller_params(controller: Controller, Ts: float) -> np.ndarray:
    """The controller's default parameter vector with the sample time set to ``Ts`` [s]."""
    par = controller.parametric
    if par is None:
        raise ParameterError(f"controller {controller.name!r} has no parametric form")
    if not (math.isfinite(Ts) and Ts > 0):
        raise ParameterError(f"Ts = {Ts}: must be a finite number > 0 [s]")
    p = par.defaults_array()
    p[par.params.slice("Ts")] = Ts
    return p


def _plant_sample(scenario: ScenarioParams, Ts: float) -> ca.Function:
    """``(y, tau, t) -> y_next``: the plant over one sample, ``plant_substeps(Ts)`` RK4 steps."""
    n = scenario.n
    rk4 = build_plant_rk4(build_plant(scenario.actual), build_disturbance(scenario.disturbance))
    m = plant_substeps(Ts)
    h = Ts / m
    y = ca.SX.sym("y", 4 * n)
    u = ca.SX.sym("u", n)
    t = ca.SX.sym("t")
    yk = y
    for j in range(m):
        yk = rk4(yk, u, t + j * h, h)
    return ca.Function("fjrm_plant_sample", [y, u, t], [yk], ["y", "tau", "t"], ["y_next"])


class SampledDataSimulator(_LoopSimulator):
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
        nx = 4 * n + sampled_state_size(controller)
        step = step_function(controller)
        plant = _plant_sample(scenario, Ts)
        x = ca.SX.sym("x", nx)
        t = ca.SX.sym("t")
        y, xi = x[:4 * n], x[4 * n:]
        tau, xi_next, _ = step(t, y, xi, ca.DM(p))
        e_de = _errors(scenario, t, y)
        sample = ca.Function("fjrm_sample_step", [x, t], [ca.vertcat(plant(y, tau, t), xi_next),
                                                          ca.vertcat(e_de, tau)], ["x", "t"], ["x_next", "mon"],
                             {"cse": True})
        y0 = np.array(scenario.initial.vector)
        x0 = np.concatenate([y0, np.array(controller.parametric.init_sampled(0.0, y0, p)).ravel()])
        self.params = p
        self.Ts = Ts
        self._setup(scenario, controller, sample, dt=Ts, x0=x0,
                    library=f"fjrm_sampled_{controller.name}_{controller.parametric.hold}_m{plant_substeps(Ts)}",
                    cache_dir=cache_dir, chunk_steps=chunk_steps)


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


def _run_loop(scenario: ScenarioParams, Ts: float, samples: int, x0_y: np.ndarray, xi0: np.ndarray,
              step: Callable[[float, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]) -> SampledTrace:
    plant = _plant_sample(scenario, Ts)
    y = x0_y.copy()
    xi = xi0
    n = scenario.n
    ts = np.arange(samples) * Ts
    ys = np.empty((samples, 4 * n))
    taus = np.empty((samples, n))
    for k in range(samples):
        tau, xi = step(ts[k], y, xi)
        ys[k] = y
        taus[k] = tau
        y = np.asarray(plant(y, tau, ts[k])).ravel()
        if not np.all(np.isfinite(y)):
            raise Divergence(f"run diverged: plant state non-finite at t = {ts[k] + Ts:.6g} s",
                             time=float(ts[k] + Ts), joint=None, kind="non-finite")
    return SampledTrace(t=ts, y=ys, tau=taus)


def run_with_module(module: CtypesModule, scenario: ScenarioParams, controller: Controller, Ts: float,
                    samples: int) -> SampledTrace:
    """Drive the loop with the generated C module through ctypes (one call per sample)."""
    p = controller_params(controller, Ts)
    y0 = np.array(scenario.initial.vector)
    xi0 = module.init(0.0, y0, None if module.baked else p)
    pp = None if module.baked else p
    u = np.zeros(module.nu)

    def step(t: float, y: np.ndarray, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        status = module.step_raw(t, y, xi, pp, u)
        if status == module.status_codes[f"{module.prefix.upper()}_ERR_GUARD"]:
            raise ConstraintViolation(f"C step reported |e_i| >= ka_i at t = {t:.6g} s", time=t,
                                      joint=None, kind="constraint")
        if status:
            raise Divergence(f"C step failed at t = {t:.6g} s: {module.status_string(status)}", time=t,
                             joint=None, kind="non-finite")
        return u.copy(), xi

    return _run_loop(scenario, Ts, samples, y0, xi0.copy(), step)


def run_with_casadi(scenario: ScenarioParams, controller: Controller, Ts: float, samples: int) -> SampledTrace:
    """Drive the loop with the CasADi step Function evaluated in CasADi's virtual machine."""
    p = controller_params(controller, Ts)
    y0 = np.array(scenario.initial.vector)
    xi0 = np.array(controller.parametric.init_sampled(0.0, y0, p)).ravel()
    f = step_function(controller)

    def step(t: float, y: np.ndarray, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tau, xi_next, _ = f(t, y, xi, p)
        return np.asarray(tau).ravel(), np.asarray(xi_next).ravel()

    return _run_loop(scenario, Ts, samples, y0, xi0, step)
