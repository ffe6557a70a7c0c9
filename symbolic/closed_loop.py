"""Closed loop of plant (1)-(2) and a controller, and a fixed-step RK4 step of it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import casadi as ca

from .actuators import saturate
from .controller import Controller
from .plant import PlantModel

__all__ = ["applied_torque", "symbol_type", "rk4", "PlantOde", "closed_loop_symbols", "closed_loop_field", "build_closed_loop", "build_rk4_step", "build_plant_rk4",
           "closed_loop_size", "field_with_monitor", "build_rk4_step_calls", "INLINE_MAX_INSTRUCTIONS"]


@dataclass(frozen=True)
class PlantOde:
    """What the closed loop needs of a plant: n and ``ode(y, tau, tau_d) -> dy`` (1)-(2)
    (a :class:`~symbolic.plant.PlantModel` is one; so is a plant with runtime parameters)."""

    n: int
    ode: Callable[[ca.SX, ca.SX, ca.SX], ca.SX]


def symbol_type(*functions: ca.Function) -> type:
    """ca.MX if any of ``functions`` is an MX Function (a sampled reference's B-spline: they
    cannot be called on SX), else ca.SX."""
    return ca.MX if any(f.is_a("MXFunction") for f in functions) else ca.SX


def closed_loop_symbols(controller: Controller) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """(t, x, y, xi): time and the closed-loop state x = [y; xi] with its two parts, for
    expressions along the closed loop (simulation, identities, linearisation); MX symbols for a
    controller whose Functions are MX (:func:`symbol_type`)."""
    n = controller.n
    sym = symbol_type(controller.output, controller.dynamics)
    t = sym.sym("t")
    x = sym.sym("x", 4 * n + controller.nx)
    return t, x, x[:4 * n], x[4 * n:]


def closed_loop_size(plant: PlantModel, controller: Controller) -> int:
    """Size of the closed-loop state x = [y; xi]: 4n + nx."""
    return 4 * plant.n + controller.nx


def applied_torque(tau: ca.SX, limit: Sequence[float] | None) -> ca.SX:
    """The torque the plant receives [N m]: ``tau`` saturated at the actuators' ``limit`` (n,)
    [N m] (:func:`~symbolic.actuators.saturate`), or ``tau`` itself without one."""
    return tau if limit is None else saturate(tau, ca.DM(list(limit)))


def closed_loop_field(plant: PlantModel | PlantOde, controller: Controller,
                      disturbance: ca.Function | Callable[[ca.SX], ca.SX], t: ca.SX, x: ca.SX,
                      w: ca.SX | None = None, limit: Sequence[float] | None = None) -> ca.SX:
    """dx/dt of x = [y; xi] as an expression: plant (1)-(2) under tau = controller.output, with
    tau_d = disturbance(t) (+ w, an extra disturbance input, when given), the torque saturated
    at the actuators' ``limit`` [N m] when given.  The one closed loop of simulation,
    verification and linearisation."""
    n = plant.n
    y, xi = x[:4 * n], x[4 * n:]
    tau_d = disturbance(t) if w is None else disturbance(t) + w
    tau = applied_torque(controller.output(t, y, xi), limit)
    return ca.vertcat(plant.ode(y, tau, tau_d), controller.dynamics(t, y, xi))


def build_closed_loop(plant: PlantModel, controller: Controller, disturbance: ca.Function, *,
                      limit: Sequence[float] | None = None) -> ca.Function:
    """``fjrm_closed_loop(t, x) -> dx`` with x = [y; xi], y the plant state (4n,).

    dy = plant ode (1)-(2) with tau = controller.output(t, y, xi) (saturated at ``limit`` [N m]
    when given) and tau_d = disturbance(t); dxi = controller.dynamics(t, y, xi).
    """
    if plant.n != controller.n:
        raise ValueError(f"controller has {controller.n} joints, plant has {plant.n}")
    t, x, _, _ = closed_loop_symbols(controller)
    return ca.Function("fjrm_closed_loop", [t, x],
                       [closed_loop_field(plant, controller, disturbance, t, x, limit=limit)], ["t", "x"], ["dx"])


def rk4(f: Callable[[ca.SX, ca.SX], ca.SX], t: ca.SX, x: ca.SX, h: float | ca.SX) -> ca.SX:
    """x after one classical RK4 step of dx/dt = f(t, x) over h, as an expression."""
    k1 = f(t, x)
    k2 = f(t + h / 2, x + h / 2 * k1)
    k3 = f(t + h / 2, x + h / 2 * k2)
    k4 = f(t + h, x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def build_rk4_step(f: ca.Function, dt: float, monitor: ca.Function) -> ca.Function:
    """One classical RK4 step of ``f(t, x)`` over ``dt`` [s], with a monitor output.

    Returns
    -------
    Function ``fjrm_rk4_step(x, t) -> (x_next, mon)``; ``mon = monitor(t, x)`` at the
    start of the step.  x comes first so that ``mapaccum`` can chain steps.
    """
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", f.size1_in(1))
    x_next = rk4(f, t, x, dt)
    return ca.Function("fjrm_rk4_step", [x, t], [x_next, monitor(t, x)], ["x", "t"], ["x_next", "mon"],
                       {"cse": True})


def field_with_monitor(f: ca.Function, monitor: ca.Function, name: str = "fjrm_closed_loop_mon") -> ca.Function:
    """One SX Function ``(t, x, *p) -> (dx, mon)`` of a field ``f(t, x, *p)`` and a monitor
    ``monitor(t, x, *p)``, both SX, inlined into it and CSE'd together.

    The monitor of the closed loop ([e; de; tau]) is made of subexpressions of the field (the
    reference, the controller's torque), so evaluating it with the field costs next to nothing;
    a separate monitor Function would compute the controller's torque once more per step.
    """
    sym = symbol_type(f, monitor)
    t = sym.sym("t")
    x = sym.sym("x", f.size1_in(1))
    extra = [sym.sym(f.name_in(k), f.sparsity_in(k)) for k in range(2, f.n_in())]
    return ca.Function(name, [t, x, *extra], [f(t, x, *extra), monitor(t, x, *extra)],
                       ["t", "x", *(f.name_in(k) for k in range(2, f.n_in()))], ["dx", "mon"],
                       {"cse": True} if sym is ca.SX else {})


#: Fields of at most this many SX instructions are inlined into their RK4 step rather than
#: called (:func:`build_rk4_step_calls`).  Measured on the Section 4 two-link loop (1,410
#: instructions): inlined, the four stages share their time-only work (reference and
#: disturbance at t + dt/2) and the 10 s run is 12 % faster (0.224 vs 0.255 s), for 1.4 instead
#: of 0.9 s of generation and gcc; on the 7-joint Panda (12,303) the calls cut generation and gcc
#: from 49 to 8 s at the same run time.
INLINE_MAX_INSTRUCTIONS = 2000


def build_rk4_step_calls(field: ca.Function, dt: float, name: str = "fjrm_rk4_step", *,
                         inline: bool | None = None) -> ca.Function:
    """One classical RK4 step over ``dt`` [s] as an MX Function that calls the SX field four times.

    Parameters
    ----------
    field : casadi.Function
        ``(t, x, *p) -> (dx, mon)`` (:func:`field_with_monitor`).
    dt : float
        The step [s].
    name : str
        The returned Function's name.
    inline : bool, optional
        Build the step as one SX Function with the four stages inlined and CSE'd instead
        (:func:`build_rk4_step`'s structure); by default when the field has at most
        :data:`INLINE_MAX_INSTRUCTIONS` instructions.

    Returns
    -------
    Function ``name(x, t, *p) -> (x_next, mon)``; ``mon`` is the field's monitor at the start
    of the step.  Unlike :func:`build_rk4_step`, whose four stages are one inlined SX graph,
    the generated C holds the field once and calls it four times: for a 7-joint arm that is a
    quarter of the code for gcc to compile, at the same arithmetic (the same operations, in
    the same order, on the same values).
    """
    if inline is None:
        inline = field.is_a("SXFunction") and field.n_instructions() <= INLINE_MAX_INSTRUCTIONS
    sym = ca.SX if inline else ca.MX
    x = sym.sym("x", field.size1_in(1))
    t = sym.sym("t")
    extra = [sym.sym(field.name_in(k), field.sparsity_in(k)) for k in range(2, field.n_in())]
    if inline:
        return ca.Function(name, [x, t, *extra],
                           [rk4(lambda tt, xx: field(tt, xx, *extra)[0], t, x, dt), field(t, x, *extra)[1]],
                           ["x", "t", *(field.name_in(k) for k in range(2, field.n_in()))], ["x_next", "mon"],
                           {"cse": True})
    h = dt
    k1, mon = field(t, x, *extra)
    k2 = field(t + h / 2, x + h / 2 * k1, *extra)[0]
    k3 = field(t + h / 2, x + h / 2 * k2, *extra)[0]
    k4 = field(t + h, x + h * k3, *extra)[0]
    x_next = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function(name, [x, t, *extra], [x_next, mon],
                       ["x", "t", *(field.name_in(k) for k in range(2, field.n_in()))], ["x_next", "mon"])


def build_plant_rk4(plant: PlantModel, disturbance: ca.Function, *,
                    limit: Sequence[float] | None = None) -> ca.Function:
    """``fjrm_plant_rk4(x, u, t, h) -> x_next``: one RK4 step h [s] of the plant (1)-(2) with
    the torque u held (saturated at ``limit`` [N m] when given) and tau_d = disturbance(t);
    for sampled-data loops."""
    n = plant.n
    x = ca.SX.sym("x", 4 * n)
    u = ca.SX.sym("u", n)
    t = ca.SX.sym("t")
    h = ca.SX.sym("h")
    applied = applied_torque(u, limit)

    def f(tt: ca.SX, xx: ca.SX) -> ca.SX:
        return plant.ode(xx, applied, disturbance(tt))

    return ca.Function("fjrm_plant_rk4", [x, u, t, h], [rk4(f, t, x, h)], ["x", "u", "t", "h"], ["x_next"],
                       {"cse": True})
