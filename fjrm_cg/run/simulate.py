"""Closed-loop simulation: fixed-step RK4 on plant + controller state, run as compiled C.

The RK4 step of a large closed loop is an MX Function that calls the closed loop's SX field
(with its monitor) four times, so that the generated C holds the field once (a 7-joint arm: 8 s
of code generation and gcc instead of 49 s); a small one (Section 4's) is one SX Function with
the four stages inlined; ``mapaccum`` chains ``chunk_steps`` of them into one
Function, which is generated as C, compiled with gcc (strict flags, -O3) and loaded through
``casadi.external``.  Python only calls one
chunk at a time and does vectorised bookkeeping on the chunk's output (constraint
and finiteness checks, metrics, recording), never per-step arithmetic.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import casadi as ca
import numpy as np

from symbolic import (Controller, ScenarioParams, build_closed_loop, close_reference, build_disturbance, build_disturbance_uncertain,
                      build_plant, build_plant_ode_uncertain, build_reference, build_rk4_step, disturbance_amplitudes)
from symbolic.closed_loop import (INLINE_MAX_INSTRUCTIONS, PlantOde, applied_torque, build_rk4_step_calls,
                                  closed_loop_field, closed_loop_symbols, field_with_monitor)

from .loop import RECORD_PERIOD, CompiledLoop, LoopRunner, default_cache_dir
from .metrics import Metrics, SimulationResult
from ..errors import ConstraintViolation, Divergence, SimulationError

__all__ = [
    "SimulationError",
    "ConstraintViolation",
    "Divergence",
    "Metrics",
    "SimulationResult",
    "Simulator",
    "default_cache_dir",
    "RECORD_PERIOD",
    "steps_per_second",
]


def _theta(scenario: ScenarioParams) -> np.ndarray:
    """The uncertain simulator's runtime input: the actual plant's uncertain fields (its
    ``UNCERTAIN``: masses and link inertias, or an arm's mass and inertia factors), then the
    disturbance amplitudes."""
    return np.concatenate([*(getattr(scenario.actual, f) for f in scenario.actual.UNCERTAIN),
                           disturbance_amplitudes(scenario.disturbance)])


class Simulator(LoopRunner):
    """A compiled continuous-time closed-loop simulator (RK4 on plant + controller state).

    Parameters
    ----------
    scenario : ScenarioParams
        Plants, reference, disturbance, initial state, horizon T and step dt.
    controller : Controller
        Built for ``scenario.nominal`` (see :func:`fjrm_cg.build_controller`).
    cache_dir : path, optional
        Where the compiled library is kept (default :func:`default_cache_dir`).
    chunk_steps : int
        RK4 steps per compiled call (rounded to a multiple of the recording stride).
    uncertain : bool
        Make the simulated plant's tip masses and link inertias and the disturbance
        amplitudes runtime inputs of the compiled code, so that scenarios differing only in
        those share one library (Monte Carlo sweeps).  Results are the same.
    runtime_gains : bool
        Make the controller's runtime parameter vector (gains, Ts, nominal plant) a runtime
        input of the compiled code, so that runs of one controller structure with different
        gains share one library (the Table 1 and 2 resettings, the tuner's candidates:
        :meth:`with_gains`).  The results agree with the baked ones to rounding (constants
        are no longer folded into the expressions).  With ``uncertain`` too, both are inputs.

    The plant's input is the controller's torque saturated at the scenario's
    :attr:`~symbolic.ScenarioParams.torque_limit` (when it has one), and so is the recorded tau.
    """

    def __init__(self, scenario: ScenarioParams, controller: Controller, *,
                 cache_dir: Path | str | None = None, chunk_steps: int = 1000, uncertain: bool = False,
                 runtime_gains: bool = False) -> None:
        if controller.n != scenario.n:
            raise ValueError(f"controller has {controller.n} joints, scenario has {scenario.n}")
        if controller.reference_inputs:     # a runtime reference: the scenario's, given back (MX for a spline)
            controller = close_reference(controller, build_reference(scenario.reference))
        n = scenario.n
        limit = scenario.torque_limit
        reference = build_reference(scenario.reference)
        t, x, y, xi = closed_loop_symbols(controller)
        qd, dqd, _ = reference(t)
        y0 = np.array(scenario.initial.vector)
        self._y0 = y0
        x0 = np.concatenate([y0, np.array(controller.init(0.0, y0)).ravel()])
        library = f"fjrm_sim_{controller.name}"
        if not (uncertain or runtime_gains):
            # the monitor's torque is the plant's input: the controller's, saturated at the limits
            mon = ca.vertcat(x[:n] - qd, x[n:2 * n] - dqd, applied_torque(controller.output(t, y, xi), limit))
            monitor = ca.Function("fjrm_monitor", [t, x], [mon], ["t", "x"], ["mon"])
            f = build_closed_loop(build_plant(scenario.actual), controller, build_disturbance(scenario.disturbance),
                                  limit=limit)
            # a small field inlined into its RK4 step exactly as before; a large one called
            small = f.is_a("SXFunction") and f.n_instructions() <= INLINE_MAX_INSTRUCTIONS
            step = (build_rk4_step(f, scenario.dt, monitor) if small
                    else build_rk4_step_calls(field_with_monitor(f, monitor), scenario.dt, inline=False))
            self._theta_size = 0
            self.loop = CompiledLoop(scenario, controller, step, dt=scenario.dt,
                                     x0=x0, library=library, cache_dir=cache_dir, chunk_steps=chunk_steps)
            return
        # Runtime inputs: theta (the uncertain plant's masses, inertias and disturbance
        # amplitudes) and/or the controller's parameter vector p, in that order.
        theta = _theta(scenario) if uncertain else np.zeros(0)
        self._theta_size = theta.size
        th = ca.SX.sym("theta", theta.size)
        if uncertain:
            ode = build_plant_ode_uncertain(scenario.actual)
            dist = build_disturbance_uncertain(scenario.disturbance)
            plant = PlantOde(n=n, ode=lambda yy, tau, tau_d: ode(yy, tau, tau_d, th[:2 * n]))
            disturbance = lambda t_: dist(t_, th[2 * n:])      # noqa: E731
        else:
            plant, disturbance = build_plant(scenario.actual), build_disturbance(scenario.disturbance)
        params = theta
        Theta = th
        law = controller
        if runtime_gains:
            if controller.parametric is None:
                raise ValueError("runtime_gains: needs a parametric controller")
            par = controller.parametric
            Pc = ca.SX.sym("pc", par.params.size)
            law = _WithParams(par, Pc)      # no baked gain in the code
            params = np.concatenate([theta, par.defaults_array()])
            Theta = ca.vertcat(Theta, Pc)
        mon = ca.vertcat(x[:n] - qd, x[n:2 * n] - dqd, applied_torque(law.output(t, y, xi), limit))
        suffix = ("_u" if uncertain else "") + ("_g" if runtime_gains else "")
        field = ca.Function(f"fjrm_closed_loop{suffix}", [t, x, Theta],
                            [closed_loop_field(plant, law, disturbance, t, x, limit=limit), mon],
                            ["t", "x", "theta"], ["dx", "mon"], {"cse": True})
        step = build_rk4_step_calls(field, scenario.dt, f"fjrm_rk4_step{suffix}")
        self.loop = CompiledLoop(scenario, controller, step, dt=scenario.dt, x0=x0, library=library + suffix,
                                 cache_dir=cache_dir, chunk_steps=chunk_steps, params=params)

    def for_plant(self, scenario: ScenarioParams) -> "Simulator":
        """This (``uncertain``) simulator for ``scenario``, which differs only in the simulated
        plant's masses and link inertias and the disturbance amplitudes: the compiled library
        is reused, nothing is built again (a Monte Carlo batch)."""
        if not self._theta_size:
            raise ValueError("for_plant: the simulator was not built with uncertain=True")
        p = np.concatenate([_theta(scenario), self.loop._p[self._theta_size:]])
        out = copy.copy(self)
        out.loop = self.loop.rebound(scenario, p)
        return out

    def with_gains(self, scenario: ScenarioParams, p: np.ndarray) -> "Simulator":
        """This (``runtime_gains``) simulator with the controller's parameter vector ``p``
        (gains, Ts, nominal plant, limits: the parametric form's ``params``),
        its initial controller state ``init(0, y0, p)``; ``scenario`` is recorded with the
        results (its gains those of ``p``).  Nothing is built again (the tuner's candidates)."""
        par = self.controller.require_parametric()
        p = np.asarray(p, dtype=float)
        if p.shape != (par.params.size,) or self.loop._p.size != self._theta_size + p.size:
            raise ValueError("with_gains: the simulator was not built with runtime_gains=True for this controller")
        x0 = np.concatenate([self._y0, np.asarray(par.init(0.0, self._y0, p)).ravel()])
        out = copy.copy(self)
        out.loop = self.loop.rebound(scenario, np.concatenate([self.loop._p[:self._theta_size], p]), x0=x0)
        return out


class _WithParams:
    """A controller's laws with its parameter vector bound to a symbol: what
    :func:`~symbolic.closed_loop.closed_loop_field` calls (``output``, ``dynamics``)."""

    def __init__(self, parametric, P: ca.SX) -> None:
        self.output = lambda t, y, xi: parametric.output(t, y, xi, P)
        self.dynamics = lambda t, y, xi: parametric.dynamics(t, y, xi, P)


def steps_per_second(result: SimulationResult) -> float:
    """Integration steps per wall-clock second of a finished run."""
    return result.metrics.steps / result.metrics.wall_s if result.metrics.wall_s > 0 else math.inf
