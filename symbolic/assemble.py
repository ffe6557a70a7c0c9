"""From a controller's law expressions to its named Functions, behind the one interface.

Every controller (the DNISMCO family, DSC) writes its laws as expressions of (t, y, xi, p);
:func:`assemble_controller` turns them into the parametric Functions
``fjrm_<name>_{output,dynamics,signals,guard,update,param_guard,init,init_sampled}_p`` and the
baked ``fjrm_<name>_{init,output,dynamics,signals}`` of :class:`~symbolic.controller.Controller`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Callable, Mapping

import casadi as ca

from .actuators import ActuatorLimits, apply_limits
from .controller import Controller, ParametricController, ParamVector, VectorLayout, rewrap
from .declare import RecordSymbols, declarations, declared, runtime_values
from .errors import ParameterError
from .params import SAMPLE_TIME, DnismcoGains, PlantParams
from .signals import CompiledReference, ReferenceSource

__all__ = ["LawExpressions", "assemble_controller", "unpack_params", "checked_inputs", "baseline_param_vector",
           "baseline_defaults"]

#: Options of every controller Function: common subexpressions eliminated.
_OPTS = {"cse": True}


def baseline_param_vector(n: int, gains_type: type, plant_type: type = PlantParams) -> ParamVector:
    """A baseline's runtime parameters: the runtime fields of ``gains_type``, the output bound ka
    (declared with the DNISMCO gains, shared by every controller of a scenario), Ts, and the
    nominal plant's runtime fields (``plant_type``: PlantParams or ArmParams)."""
    return ParamVector.of(n, (gains_type, False), (("ka", declared(DnismcoGains, "ka")), False),
                          (("Ts", SAMPLE_TIME), False), (plant_type, True))


def baseline_defaults(gains, ka: tuple[float, ...], Ts: float, nominal) -> tuple[float, ...]:
    """The default values of :func:`baseline_param_vector`: ``gains``'s runtime fields, ``ka``
    [rad], ``Ts`` [s] and the nominal plant's runtime fields, in its order."""
    return tuple(float(v) for v in runtime_values(gains) + list(ka) + [Ts] + runtime_values(nominal))


def checked_inputs(owner: str, n: int, reference, ka: tuple[float, ...], Ts: float):
    """The reference as a :class:`~symbolic.signals.ReferenceSource` (a ReferenceParams is
    compiled in) after the checks every baseline builder makes: the reference's joints, ka
    (n numbers > 0, the guard's bound) and Ts > 0; ParameterError naming ``owner`` otherwise."""
    reference = reference if isinstance(reference, ReferenceSource) else CompiledReference(reference)
    if reference.params.n != n:
        raise ParameterError(f"ReferenceParams: has {reference.params.n} joints, expected {n} (the plant's)")
    if len(ka) != n or not all(v > 0 for v in ka):
        raise ParameterError(f"{owner}: ka = {ka}: must be {n} numbers > 0")
    if not Ts > 0:
        raise ParameterError(f"{owner}: Ts = {Ts}: must be > 0")
    return reference


def unpack_params(pvec: ParamVector, P: ca.SX, n: int, nominal: object, **structural: object
                  ) -> tuple[RecordSymbols, RecordSymbols, ca.SX]:
    """Split the runtime vector P into the gains (every block that is neither the plant's nor
    Ts, plus the ``structural`` values such as the RBF node count), the nominal plant, and Ts.

    ``nominal`` is the nominal plant record (a PlantParams or an ArmParams): its runtime fields
    are the plant's blocks, and the plant's symbols carry ``link_model``, the rigid-body model
    of eq. (1) (:meth:`nominal.links`) over those symbols, which the laws' M_no comes from."""
    plant_blocks = {k for k, _ in declarations(type(nominal))}
    blocks = pvec.layout.split(P)
    gains = RecordSymbols({k: v for k, v in blocks.items() if k not in plant_blocks and k != "Ts"}, n, **structural)
    values = {k: v for k, v in blocks.items() if k in plant_blocks}
    plant = RecordSymbols(values, n, link_model=nominal.links(RecordSymbols(values, n)))
    return gains, plant, blocks["Ts"]


@dataclass(frozen=True)
class LawExpressions:
    """A controller's laws as expressions.

    Attributes
    ----------
    t, y, xi, P : the symbols of time [s], measurement (4n,), internal state and parameters.
    tau, dxi, guard : torque (n,) [N m], state derivative, guard (> 0 where the law is defined).
    signals : named internal signals, in output order.
    xs, xs_next : the sampled-data state [xi; history] and its value one sample Ts later.
    limits : (bound text, margin) of parameter limits the laws' formulation adds to the declared
        bounds (margin > 0 where allowed), e.g. the RBF recurrence's smallest width.
    windup : (block of xi, gain) or None
        The integral that winds up while the torque is limited, and d(integral)/d(tau)^-1 per
        entry (the anti-windup's g, :mod:`symbolic.actuators`); None: the law has no integral.
    tau_sample : the output of the sampled step (of xs), or None for tau on xs[:nx].
    limited : how many output entries the sampled step limited (a scalar), or None for none.
    split : the commanded torque's additive terms by name (each (n,), summing to ``tau``), or
        empty: :attr:`~symbolic.controller.Controller.torque_split` (docs/robot.md "Where the
        torque goes").
    """

    t: ca.SX
    y: ca.SX
    xi: ca.SX
    P: ca.SX
    tau: ca.SX
    dxi: ca.SX
    guard: ca.SX
    signals: Mapping[str, ca.SX]
    xs: ca.SX
    xs_next: ca.SX
    limits: tuple[tuple[str, ca.SX], ...] = ()
    windup: tuple[slice, ca.SX] | None = None
    tau_sample: ca.SX | None = None
    limited: ca.SX | None = None
    split: Mapping[str, ca.SX] = field(default_factory=dict)


#: ``init(functions, t0, y0) -> (xi0, xs0)``: the initial states, given the parametric
#: Functions already built (a law may evaluate its own signals at t0).
InitBuilder = Callable[[Mapping[str, ca.Function], ca.SX, ca.SX], tuple[ca.SX, ca.SX]]


def assemble_controller(*, name: str, n: int, layout: VectorLayout, history: VectorLayout, pvec: ParamVector,
                        defaults: tuple[float, ...], hold: str, laws: LawExpressions, init: InitBuilder,
                        prefix: str | None = None, limits: ActuatorLimits | None = None) -> Controller:
    """The controller ``name`` (Functions prefixed ``fjrm_<prefix or name>``) from its laws.

    ``defaults`` is the default parameter vector (baked into the plain Functions); ``hold``
    names the input model of the sampled-data update; ``limits`` puts the actuator limits
    on the laws (:func:`~symbolic.actuators.apply_limits`; their blocks end p).
    """
    px = f"fjrm_{prefix or name}"
    # The initial state comes from the unlimited laws (the signals it evaluates at t0 do not
    # depend on the limits) over the laws' own P, a leading part of the limited one.
    base = _functions(px, laws, pvec)
    t0, y0 = ca.SX.sym("t0"), ca.SX.sym("y0", laws.y.numel())      # 4n, or 7n with a runtime reference
    xi0, xs0 = init(MappingProxyType(base), t0, y0)
    if limits is not None:
        laws, pvec, defaults, history = apply_limits(laws, limits, pvec, defaults, history, n)
        if limits.torque_rate_limit is not None:
            xs0 = ca.vertcat(xs0, ca.SX.zeros(n))      # the drive starts from no torque
    f = _functions(px, laws, pvec) if limits is not None else base
    f["init"] = ca.Function(f"{px}_init_p", [t0, y0, laws.P], [xi0], ["t0", "y0", "p"], ["xi0"], _OPTS)
    f["init_sampled"] = ca.Function(f"{px}_init_sampled_p", [t0, y0, laws.P], [xs0], ["t0", "y0", "p"], ["xs0"],
                                    _OPTS)
    if limits is not None:
        xs_args, xs_names = [laws.t, laws.y, laws.xs, laws.P], ["t", "y", "xs", "p"]
        f["sample_output"] = ca.Function(f"{px}_sample_output_p", xs_args, [laws.tau_sample], xs_names, ["tau"],
                                         _OPTS)
        f["limited"] = ca.Function(f"{px}_limited_p", xs_args, [laws.limited], xs_names, ["limited"], _OPTS)
    parametric = ParametricController(
        params=pvec.layout, defaults=defaults, positive=pvec.positive, init=f["init"], output=f["output"],
        dynamics=f["dynamics"], signals=f["signals"], guard=f["guard"], param_guard=f["param_guard"],
        history=history, init_sampled=f["init_sampled"], update=f["update"], hold=hold, param_docs=pvec.docs,
        bounds=pvec.bounds + tuple(text for text, _ in laws.limits), c_names=pvec.c_names,
        guard_labels=pvec.guard_labels() + tuple(text for text, _ in laws.limits),
        # unlimited: the step takes ``output`` on xs[:nx] itself, as it always did (the same C)
        sample_output=f.get("sample_output"), limited=f.get("limited"))
    p0 = ca.DM(defaults)
    split = None
    if laws.split:      # of the law's own P: the terms before any limit (their sum is tau_cmd)
        args, names = [laws.t, laws.y, laws.xi, laws.P], ["t", "y", "xi", "p"]
        split_p = ca.Function(f"{px}_torque_split_p", args, list(laws.split.values()), names, list(laws.split), _OPTS)
        split = rewrap(split_p, f"{px}_torque_split", p0=p0)
    return Controller(name=name, n=n, layout=layout,
                      **{role: rewrap(f[role], f"{px}_{role}", p0=p0) for role in ("init", "output", "dynamics",
                                                                                  "signals")},
                      parametric=parametric, reference_inputs=laws.y.numel() - 4 * n, torque_split=split)


def _functions(px: str, laws: LawExpressions, pvec: ParamVector) -> dict[str, ca.Function]:
    """The parametric Functions of ``laws`` over their P (all but the initial states)."""
    args, names = [laws.t, laws.y, laws.xi, laws.P], ["t", "y", "xi", "p"]
    return {
        "output": ca.Function(f"{px}_output_p", args, [laws.tau], names, ["tau"], _OPTS),
        "dynamics": ca.Function(f"{px}_dynamics_p", args, [laws.dxi], names, ["dxi"], _OPTS),
        "update": ca.Function(f"{px}_update_p", [laws.t, laws.y, laws.xs, laws.P], [laws.xs_next],
                              ["t", "y", "xs", "p"], ["xs_next"], _OPTS),
        "guard": ca.Function(f"{px}_guard_p", args, [laws.guard], names, ["guard"], _OPTS),
        "signals": ca.Function(f"{px}_signals_p", args, list(laws.signals.values()), names,
                               list(laws.signals), _OPTS),
        "param_guard": ca.Function(f"{px}_param_guard_p", [laws.P],
                                   [ca.vertcat(pvec.guard(laws.P), *(m for _, m in laws.limits))], ["p"], ["pg"]),
    }

