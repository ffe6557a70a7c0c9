"""python-control systems of the sampled controller and the plant (docs/study.md "python-control").

``as_nlsys`` wraps the controller's one-sample CasADi step as a discrete-time
``control.NonlinearIOSystem``; ``plant_nlsys`` wraps the plant over one sample (RK4
sub-steps, torque held).  Signals carry the same names (q1.., dq1.., qm1.., dqm1.., tau1..),
so ``control.interconnect([controller, plant])`` closes the sampled loop that the
deployment study compiles.  Both are pure functions of (t, x, u): they may be called any
number of times per sample.
"""

from __future__ import annotations

import control
import numpy as np

from symbolic import Controller, ScenarioParams

from .sampled import controller_params, plant_sample_function, plant_substeps

__all__ = ["as_nlsys", "plant_nlsys", "closed_loop_nlsys", "measurement_names", "torque_names"]


def measurement_names(n: int) -> list[str]:
    """q1..qn, dq1..dqn, qm1..qmn, dqm1..dqmn (the measurement y, in order)."""
    return [f"{s}{i + 1}" for s in ("q", "dq", "qm", "dqm") for i in range(n)]


def torque_names(n: int) -> list[str]:
    """tau1..taun, the torque signal names."""
    return [f"tau{i + 1}" for i in range(n)]


def as_nlsys(controller: Controller, scenario: ScenarioParams, Ts: float, *,
             params: np.ndarray | None = None) -> control.NonlinearIOSystem:
    """The sampled-data controller as a discrete-time ``control.nlsys`` (sample time Ts [s]).

    States: the step's state xs = [xi; history]; inputs: the measurement y (4n,); outputs:
    the torque tau (n,) [N m], computed from the input at the same sample (direct
    feedthrough).  The state's initial value is ``controller.parametric.init_sampled``.
    """
    n = controller.n
    if scenario.n != n:      # the scenario names the loop the controller is for
        raise ValueError(f"as_nlsys: controller has {n} joints, scenario {scenario.n}")
    p = controller_params(controller, Ts) if params is None else np.asarray(params, dtype=float)
    step = controller.step_function()

    def update(t, x, u, _params=None):
        return np.asarray(step(t, u, x, p)[1]).ravel()

    def output(t, x, u, _params=None):
        return np.asarray(step(t, u, x, p)[0]).ravel()

    return control.nlsys(update, output, inputs=measurement_names(n), outputs=torque_names(n),
                         states=controller.sampled_state_size, dt=Ts, name="controller")


def plant_nlsys(scenario: ScenarioParams, Ts: float) -> control.NonlinearIOSystem:
    """The actual plant of ``scenario`` over one sample Ts [s] (RK4 sub-steps, the torque
    held) as a discrete-time ``control.nlsys``: states and outputs y, inputs tau."""
    n = scenario.n
    f = plant_sample_function(scenario, plant_substeps(Ts))

    def update(t, x, u, _params=None):
        return np.asarray(f(x, u, t, Ts)).ravel()

    def output(t, x, u, _params=None):
        return np.asarray(x, dtype=float).ravel()

    return control.nlsys(update, output, inputs=torque_names(n), outputs=measurement_names(n),
                         states=4 * n, dt=Ts, name="plant")


def closed_loop_nlsys(controller: Controller, scenario: ScenarioParams, Ts: float
                      ) -> tuple[control.InterconnectedSystem, np.ndarray]:
    """The two systems interconnected by signal name, and its initial state [y0; xs0]."""
    ctrl = as_nlsys(controller, scenario, Ts)
    plant = plant_nlsys(scenario, Ts)
    n = scenario.n
    loop = control.interconnect([ctrl, plant], inplist=[], outlist=measurement_names(n) + torque_names(n),
                                dt=Ts, name="sampled_loop")
    y0 = np.array(scenario.initial.vector)
    xs0 = np.asarray(controller.parametric.init_sampled(0.0, y0, controller_params(controller, Ts))).ravel()
    # interconnect orders the states system by system: the controller's, then the plant's
    return loop, np.concatenate([xs0, y0])
