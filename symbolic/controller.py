"""The one controller interface shared by simulation, code generation and verification.

A controller has an internal state xi and four named CasADi Functions:

- ``init(t0, y0) -> xi0``: initial internal state from the first measurement;
- ``output(t, y, xi) -> tau``: torque h(t, y, xi);
- ``dynamics(t, y, xi) -> dxi``: state derivative f(t, y, xi);
- ``signals(t, y, xi) -> (...)``: named internal signals (errors, surfaces, estimates)
  for plots and verification.

y = [q; dq; qm; dqm] (4n,) is the measured plant state.

A controller may also carry its :class:`ParametricController` form, in which every
constant (gains, nominal model, sample time) is an entry of a runtime parameter vector p
and which adds the discrete-time update used by the generated C step.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .declare import Param, declarations, vector_doc

__all__ = ["Controller", "ParametricController", "VectorLayout", "ParamVector", "build_zero_torque",
           "rewrap", "close_reference"]


@dataclass(frozen=True)
class VectorLayout:
    """Ordered named blocks of a vector (internal state or parameters): ((name, size), ...)."""

    blocks: tuple[tuple[str, int], ...]

    @property
    def size(self) -> int:
        return sum(size for _, size in self.blocks)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.blocks)

    def slice(self, name: str) -> slice:
        """The index range of block ``name``."""
        start = 0
        for block, size in self.blocks:
            if block == name:
                return slice(start, start + size)
            start += size
        raise KeyError(f"block {name!r} not in layout ({', '.join(self.names)})")

    def split(self, v: ca.SX) -> dict[str, ca.SX]:
        """Split a vector expression into its named blocks."""
        return {name: v[self.slice(name)] for name, _ in self.blocks}

    def entry_names(self) -> tuple[str, ...]:
        """One name per entry: ``K1[0]``, ``k1``, ..."""
        out: list[str] = []
        for name, size in self.blocks:
            out += [name] if size == 1 else [f"{name}[{i}]" for i in range(size)]
        return tuple(out)


@dataclass(frozen=True)
class ParamVector:
    """A controller's runtime parameter vector p, derived from the parameter declarations.

    Attributes
    ----------
    layout : VectorLayout
        The named blocks of p, in the order of the parts given to :meth:`of`.
    docs : tuple of str
        One comment per block (C header, manifest, docs).
    decls : tuple of Param
        The declaration of each block (its bounds make :meth:`guard`).
    """

    layout: VectorLayout
    docs: tuple[str, ...]
    decls: tuple[Param, ...]

    @classmethod
    def of(cls, n: int, *parts: tuple[object, bool]) -> "ParamVector":
        """From ``parts``: each ``(source, plant)`` with source a record class (its runtime
        fields, in declaration order) or a ``(name, Param)`` pair; ``plant`` marks nominal
        plant quantities (documented as "nominal" unless known exactly)."""
        blocks, docs, decls = [], [], []
        for source, plant in parts:
            items = [source] if isinstance(source, tuple) else [(k, p) for k, p in declarations(source) if p.runtime]
            for name, p in items:
                blocks.append((name, p.kind.size(n)))
                docs.append(vector_doc(p, plant=plant))
                decls.append(p)
        return cls(layout=VectorLayout(blocks=tuple(blocks)), docs=tuple(docs), decls=tuple(decls))

    @property
    def c_names(self) -> tuple[str, ...]:
        """The declared C macro suffix of each block ("" for the upper-cased name)."""
        return tuple(p.c_name for p in self.decls)

    @property
    def positive(self) -> tuple[str, ...]:
        """Blocks that must be > 0 (declared with the strict lower bound 0)."""
        return tuple(name for name, p in zip(self.layout.names, self.decls)
                     if p.lower == 0 and p.lower_strict)

    @property
    def bounds(self) -> tuple[str, ...]:
        """The declared bound of each bounded block, as text (``"K1 > 0"``, ``"gravity >= 0"``)."""
        return tuple(f"{name} {p.bounds}" for name, p in zip(self.layout.names, self.decls)
                     if p.lower is not None or p.upper is not None)

    def guard(self, P: ca.SX) -> ca.SX:
        """pg(P): every entry > 0 iff P meets every declared bound (the strict lower bounds of
        each block, in order, then the upper bounds, then the non-strict ones as +-1), so the
        C parameter check enforces what the Python records do."""
        return ca.vertcat(*self._guard_entries(P, None))

    def guard_labels(self) -> tuple[str, ...]:
        """One label per entry of :meth:`guard`, in its order (``"K1[1] > 0"``, ``"b > 0"``):
        the bound the entry checks, for the C module's ``param_problem``."""
        return tuple(self._guard_entries(None, self._labels))

    def _labels(self, name: str, op: str, value: float) -> list[str]:
        sl = self.layout.slice(name)
        size = sl.stop - sl.start
        return ([f"{name} {op} {value:g}"] if size == 1 else [f"{name}[{i}] {op} {value:g}" for i in range(size)])

    def _guard_entries(self, P: ca.SX | None, label) -> list:
        """The guard's entries of P (``label`` None), or their labels: one walk for both, so the
        labels cannot fall out of the entries' order."""
        lows, highs, closed = [], [], []
        for name, p in zip(self.layout.names, self.decls):
            block = P[self.layout.slice(name)] if label is None else None
            if p.lower is not None:
                if p.lower_strict:
                    lows += [block if p.lower == 0 else block - p.lower] if label is None else label(name, ">", p.lower)
                else:
                    closed += ([ca.if_else(block >= p.lower, 1, -1)] if label is None
                               else label(name, ">=", p.lower))
            if p.upper is not None:
                if p.upper_strict:
                    highs += [p.upper - block] if label is None else label(name, "<", p.upper)
                else:
                    closed += ([ca.if_else(block <= p.upper, 1, -1)] if label is None
                               else label(name, "<=", p.upper))
        return lows + highs + closed


@dataclass(frozen=True)
class ParametricController:
    """A controller's laws with a runtime parameter vector p as last input.

    Attributes
    ----------
    params : VectorLayout
        Named blocks of p.
    defaults : tuple of float
        The default p (the paper's Section 4 values for DNISMCO).
    positive : tuple of str
        Parameter blocks that must be > 0.
    bounds : tuple of str
        The declared bound of each bounded block, as text (C header, manifest).
    init : ``(t0, y0, p) -> xi0``
    output : ``(t, y, xi, p) -> tau``
    dynamics : ``(t, y, xi, p) -> dxi``
    signals : ``(t, y, xi, p) -> (...)``: named internal signals.
    guard : ``(t, y, xi, p) -> g``: g_i > 0 inside the region where the law is defined.
    param_guard : ``(p) -> pg``: pg_i > 0 for a valid parameter vector.
    history : VectorLayout
        What the sampled-data controller keeps of the previous sample; its state is
        xs = [xi; history].
    init_sampled : ``(t0, y0, p) -> xs0``.
    update : ``(t, y, xs, p) -> xs_next``: the sampled-data state one sample Ts (a block
        of p) later; the output at a sample is ``output(t, y, xs[:nx], p)``.
    hold : str
        The input model of the update (documented by the controller's builder).
    param_docs : tuple of str
        One comment per block of ``params`` (from the parameter declarations).
    bounds : tuple of str
        The bound of each bounded block and the formulation's limits, as text (C header).
    c_names : tuple of str
        The C macro suffix of each block ("" for the upper-cased name).
    guard_labels : tuple of str
        The bound each entry of ``param_guard`` checks (``"K1[1] > 0"``), in its order.
    sample_output : ``(t, y, xs, p) -> tau`` or None
        The output of the sampled step: ``output`` on xs[:nx], then the slew limit of an
        actuator rate limit (:mod:`symbolic.actuators`); None: ``output`` on xs[:nx].
    limited : ``(t, y, xs, p) -> limited`` or None
        How many entries of the sampled output an actuator limit changed (the C step's
        LIMITED status bit); None for a controller built without limits.
    """

    params: VectorLayout
    defaults: tuple[float, ...]
    positive: tuple[str, ...]
    init: ca.Function
    output: ca.Function
    dynamics: ca.Function
    signals: ca.Function
    guard: ca.Function
    param_guard: ca.Function
    history: VectorLayout
    init_sampled: ca.Function
    update: ca.Function
    hold: str
    param_docs: tuple[str, ...] = ()
    bounds: tuple[str, ...] = ()
    c_names: tuple[str, ...] = ()
    guard_labels: tuple[str, ...] = ()
    sample_output: ca.Function | None = None
    limited: ca.Function | None = None

    def defaults_array(self) -> np.ndarray:
        return np.array(self.defaults, dtype=float)


@dataclass(frozen=True)
class Controller:
    """A controller behind the common interface.

    Attributes
    ----------
    name : str
        Short name, e.g. ``"dnismco"``; Functions are named ``fjrm_<name>_<role>``.
    n : int
        Number of joints.
    layout : VectorLayout
        Blocks of the internal state xi.
    init, output, dynamics, signals : casadi.Function
        See the module docstring.
    parametric : ParametricController or None
        The runtime-parameter form, for code generation.
    reference_inputs : int
        Measurement entries after the plant state y (4n): 3n for a controller that takes its
        reference q_d, dq_d, ddq_d at run time (:class:`~symbolic.signals.RuntimeReference`),
        0 when q_d(t) is compiled into its laws.
    torque_split : casadi.Function or None
        ``(t, y, xi) -> (term, ...)``, each (n,) [N m]: the commanded torque's additive terms
        by name, summing to it before a limit (None: the law names none).
    """

    name: str
    n: int
    layout: VectorLayout
    init: ca.Function
    output: ca.Function
    dynamics: ca.Function
    signals: ca.Function
    parametric: ParametricController | None = None
    reference_inputs: int = 0
    torque_split: ca.Function | None = None

    @property
    def ny(self) -> int:
        """Size of the measurement its Functions take: y (4n), then a runtime reference's 3n."""
        return 4 * self.n + self.reference_inputs

    @property
    def nx(self) -> int:
        """Size of the internal state xi."""
        return self.layout.size

    def require_parametric(self) -> ParametricController:
        """The parametric (sampled-data) form, which the C module, the step and the sampled
        simulator need.

        Raises
        ------
        ValueError
            The controller has none.
        """
        if self.parametric is None:
            raise ValueError(f"controller {self.name!r} has no parametric (sampled-data) form")
        return self.parametric

    @property
    def sampled_state_size(self) -> int:
        """Size of the sampled-data controller state xs = [xi; history]."""
        return self.nx + self.require_parametric().history.size

    @property
    def limited(self) -> bool:
        """Whether the controller was built with actuator limits (its step has a ``limited`` output)."""
        return self.parametric is not None and self.parametric.limited is not None

    def step_function(self) -> ca.Function:
        """``(t, y, xs, p) -> (tau, xs_next, guard[, limited])``: the controller's one-sample
        step, the kernel of the generated C step and of the sampled-data simulator.

        tau and the guard are the continuous laws at the sample (on xs[:nx]; tau within the
        actuator limits of a limited controller, whose step also gives ``limited``, the number
        of entries a limit changed); xs_next is the parametric form's sampled-data update.
        """
        par = self.require_parametric()
        # MX when the laws are (a runtime controller given a sampled reference: close_reference)
        sym = ca.MX if par.update.is_a("MXFunction") else ca.SX
        t = sym.sym("t")
        y = sym.sym("y", self.ny)
        xs = sym.sym("xs", self.sampled_state_size)
        p = sym.sym("p", par.params.size)
        xi = xs[:self.nx]
        tau = par.sample_output(t, y, xs, p) if par.sample_output is not None else par.output(t, y, xi, p)
        outs, names = [tau, par.update(t, y, xs, p), par.guard(t, y, xi, p)], ["tau", "xs_next", "guard"]
        if par.limited is not None:
            outs, names = outs + [par.limited(t, y, xs, p)], names + ["limited"]
        return ca.Function(f"fjrm_{self.name}_step_p", [t, y, xs, p], outs, ["t", "y", "xs", "p"], names,
                           {"cse": True} if sym is ca.SX else {})


def rewrap(f: ca.Function, name: str, *, p0: ca.DM | None = None, keep_p: bool = False) -> ca.Function:
    """The one helper that re-wraps a Function: ``f`` named ``name`` (the C symbol), with
    common subexpressions eliminated; with ``p0``, its last input (the parameter vector)
    replaced by the constant ``p0`` (CasADi folds the constants); ``keep_p`` then keeps a
    0-size last input ``p``, so a baked C kernel has the signature of the runtime one."""
    keep = f.n_in() - (1 if p0 is not None else 0)
    ins = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(keep)]
    outs = f(*ins, p0) if p0 is not None else f(*ins)
    outs = list(outs) if isinstance(outs, (list, tuple)) else [outs]
    names_in = [f.name_in(i) for i in range(keep)]
    if p0 is not None and keep_p:
        ins, names_in = ins + [ca.SX.sym("p_unused", 0)], names_in + ["p"]
    return ca.Function(name, ins, outs, names_in, [f.name_out(i) for i in range(f.n_out())], {"cse": True})


def build_zero_torque(n: int) -> Controller:
    """The open-loop "controller" tau = 0 with no internal state (for plant-only checks)."""
    t = ca.SX.sym("t")
    y = ca.SX.sym("y", 4 * n)
    xi = ca.SX.sym("xi", 0)
    zero = ca.SX.zeros(n)
    return Controller(
        name="zero", n=n, layout=VectorLayout(blocks=()),
        init=ca.Function("fjrm_zero_init", [t, y], [ca.SX.zeros(0)], ["t0", "y0"], ["xi0"]),
        output=ca.Function("fjrm_zero_output", [t, y, xi], [zero], ["t", "y", "xi"], ["tau"]),
        dynamics=ca.Function("fjrm_zero_dynamics", [t, y, xi], [ca.SX.zeros(0)], ["t", "y", "xi"],
                             ["dxi"]),
        signals=ca.Function("fjrm_zero_signals", [t, y, xi], [zero], ["t", "y", "xi"], ["tau"]),
    )


def _closed(f: ca.Function, reference: ca.Function, n: int) -> ca.Function:
    """``f(t, y, *rest)`` of a runtime-reference controller as ``(t, y4, *rest)``: y = [y4; r(t)],
    r = [q_d; dq_d; ddq_d] = ``reference(t)``."""
    sym = ca.MX if f.is_a("MXFunction") or not reference.is_a("SXFunction") else ca.SX
    ins = [sym.sym(f.name_in(i), f.sparsity_in(i)) if i != 1 else sym.sym(f.name_in(1), 4 * n)
           for i in range(f.n_in())]
    r = ca.vertcat(*reference(ins[0]))
    outs = f(ins[0], ca.vertcat(ins[1], r), *ins[2:])
    outs = list(outs) if isinstance(outs, (list, tuple)) else [outs]
    return ca.Function(f.name(), ins, outs, f.name_in(), f.name_out(), {"cse": True} if sym is ca.SX else {})


def close_reference(controller: Controller, reference: ca.Function) -> Controller:
    """A runtime-reference controller (``reference_inputs`` = 3n) with its reference
    supplied: every Function takes the plant state y (4n) and evaluates ``reference(t) -> (q_d,
    dq_d, ddq_d)`` itself, as the compiled form does (the simulators run it; with the scenario's
    own reference it computes what the compiled controller does, bit for bit)."""
    if controller.reference_inputs != 3 * controller.n:
        raise ValueError(f"close_reference: controller {controller.name!r} takes no runtime reference")
    n = controller.n
    par = controller.parametric
    closed_par = None
    if par is not None:
        roles = ("init", "output", "dynamics", "signals", "guard", "init_sampled", "update", "sample_output", "limited")
        closed_par = dataclasses.replace(par, **{role: _closed(getattr(par, role), reference, n) for role in roles
                                                 if getattr(par, role) is not None})
    return dataclasses.replace(controller, parametric=closed_par, reference_inputs=0,
                               **{role: _closed(getattr(controller, role), reference, n)
                                  for role in ("init", "output", "dynamics", "signals")})
