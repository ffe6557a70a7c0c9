"""Reference trajectory and external disturbance as CasADi Functions of time."""

from __future__ import annotations

from types import MappingProxyType

import casadi as ca

from .errors import ParameterError
from .params import DisturbanceParams, ReferenceParams, SinusoidTerm

__all__ = ["build_reference", "build_disturbance", "build_disturbance_uncertain", "disturbance_amplitudes",
           "ReferenceSource", "CompiledReference", "RuntimeReference", "REFERENCE_FORMS", "reference_source",
           "REFERENCE_SIGNALS", "JET_ORDER", "build_reference_jet"]

#: The reference signals a law reads, in the order of a runtime reference's inputs.
REFERENCE_SIGNALS = ("q_d", "dq_d", "ddq_d")


def _sum_of_sines(t: ca.SX, terms: tuple[SinusoidTerm, ...]) -> ca.SX:
    out = ca.SX(0)
    for term in terms:
        out = out + term.amplitude * ca.sin(term.frequency * t + term.phase)
    return out


def build_reference(p: ReferenceParams) -> ca.Function:
    """``fjrm_reference(t) -> (qd, dqd, ddqd)``, each (n,) [rad, rad/s, rad/s^2].

    The desired trajectory of Assumption 1; its derivatives are CasADi Jacobians in t.  A
    sampled trajectory is scipy's cubic spline through the samples (:meth:`ReferenceParams.spline`)
    and its derivative splines, evaluated by CasADi's B-spline node from their knots and
    coefficients: an MX Function (CasADi evaluates B-splines in MX only), to be called with
    numbers or MX, and generated as C like any other.
    """
    if p.sampled:
        return _spline_reference(p)
    t = ca.SX.sym("t")
    qd = ca.vertcat(*[p.offsets[i] + _sum_of_sines(t, p.terms[i]) for i in range(p.n)])
    dqd = ca.jacobian(qd, t)
    ddqd = ca.jacobian(dqd, t)
    return ca.Function("fjrm_reference", [t], [qd, dqd, ddqd], ["t"], ["qd", "dqd", "ddqd"])


#: The highest time derivative of q_d a jet carries (the inverse-dynamics feedforward of a
#: flexible joint needs the fourth: :func:`build_reference_jet`).
JET_ORDER = 4


def build_reference_jet(p: ReferenceParams) -> ca.Function:
    """``fjrm_reference_jet(t) -> (q0, ..., q4)``: q_d and its first four time derivatives, each
    (n,) [rad/s^k], CasADi's derivatives of the sum of sines (a sampled reference has none
    here: the controllers read it at run time, the task check by scipy's spline)."""
    if p.sampled:
        raise ParameterError("reference.csv: a sampled reference has no compiled jet (it is read at run time)")
    t = ca.SX.sym("t")
    out = [build_reference(p)(t)[0]]
    for _ in range(JET_ORDER):
        out.append(ca.jacobian(out[-1], t))
    return ca.Function("fjrm_reference_jet", [t], out, ["t"], [f"q{k}" for k in range(JET_ORDER + 1)])


def _spline_reference(p: ReferenceParams) -> ca.Function:
    """:func:`build_reference` of a sampled trajectory (MX)."""
    spline = p.spline()
    t = ca.MX.sym("t")
    parts = []
    for order in range(3):
        s = spline if order == 0 else spline.derivative(order)
        # scipy keeps a derivative's trailing coefficients: a B-spline has len(t) - k - 1
        coeffs = ca.DM(s.c[:len(s.t) - s.k - 1]).T        # (n, coefficients): one row per joint
        parts.append(ca.bspline(t, coeffs, [list(map(float, s.t))], [int(s.k)], p.n, {}))
    return ca.Function("fjrm_reference", [t], parts, ["t"], ["qd", "dqd", "ddqd"])


def build_disturbance(p: DisturbanceParams) -> ca.Function:
    """``fjrm_disturbance(t) -> tau_d`` (n,) [N m]: the TVED tau_d(t) of eq. (1)."""
    t = ca.SX.sym("t")
    tau_d = ca.vertcat(*[_sum_of_sines(t, p.terms[i]) for i in range(p.n)])
    return ca.Function("fjrm_disturbance", [t], [tau_d], ["t"], ["tau_d"])


def disturbance_amplitudes(p: DisturbanceParams) -> tuple[float, ...]:
    """Every term's amplitude, joint by joint, in the order of :func:`build_disturbance_uncertain`."""
    return tuple(term.amplitude for terms in p.terms for term in terms)


def build_disturbance_uncertain(p: DisturbanceParams) -> ca.Function:
    """``fjrm_disturbance_u(t, amps) -> tau_d``: ``p``'s sinusoids with the amplitudes as a
    runtime input (one per term, :func:`disturbance_amplitudes` order)."""
    t = ca.SX.sym("t")
    amps = ca.SX.sym("amps", len(disturbance_amplitudes(p)))
    rows, k = [], 0
    for terms in p.terms:
        out = ca.SX(0)
        for term in terms:
            out = out + amps[k] * ca.sin(term.frequency * t + term.phase)
            k += 1
        rows.append(out)
    return ca.Function("fjrm_disturbance_u", [t, amps], [ca.vertcat(*rows)], ["t", "amps"], ["tau_d"])


class ReferenceSource:
    """Where a controller's laws read q_d, dq_d, ddq_d [rad, rad/s, rad/s^2] (n,) each: compiled
    into them as functions of t, or given with the measurements at run time (issue 22: a real
    controller receives its reference at run time).  ``params`` is the scenario's reference
    (what a compiled one evaluates, and what a runtime one's demo and checks feed it)."""

    #: The form's name (a key of ``REFERENCE_FORMS``).
    name = "compiled"

    def __init__(self, params: ReferenceParams) -> None:
        self.params = params

    def extra(self, n: int) -> int:
        """Measurement entries after the plant state y (4n)."""
        return 0

    def at(self, t: ca.SX, y: ca.SX, n: int) -> tuple[ca.SX, ca.SX, ca.SX]:
        """(q_d, dq_d, ddq_d) at time t with the measurements y."""
        raise NotImplementedError

    def jet(self, t: ca.SX, y: ca.SX, n: int) -> tuple[ca.SX, ...]:
        """q_d and its first four time derivatives (:data:`~symbolic.signals.JET_ORDER` + 1 entries, (n,) each):
        those the form does not carry are 0 (a runtime reference gives three)."""
        known = self.at(t, y, n)
        return tuple(known) + tuple(ca.SX.zeros(n) for _ in range(JET_ORDER + 1 - len(known)))


class CompiledReference(ReferenceSource):
    """q_d(t) of a scenario's ``[reference]`` compiled into the laws (:func:`build_reference`)."""

    name = "compiled"

    def __init__(self, params: ReferenceParams) -> None:
        super().__init__(params)
        if params.sampled:
            raise ParameterError("reference.csv: a sampled reference is given to the controller at run time: "
                                 "--reference runtime (the default), not compiled")
        self._f = build_reference(params)
        self._jet = build_reference_jet(params)

    def at(self, t, y, n):
        qd, dqd, ddqd = self._f(t)
        return qd, dqd, ddqd

    def jet(self, t, y, n):
        return tuple(self._jet(t))


class RuntimeReference(ReferenceSource):
    """q_d, dq_d, ddq_d as measurement entries y[4n:7n], after the plant state: the controller
    takes its reference each sample (the C module's and the FMU's inputs ``q_d``, ``dq_d``,
    ``ddq_d``)."""

    name = "runtime"

    def extra(self, n):
        return 3 * n

    def at(self, t, y, n):
        return y[4 * n:5 * n], y[5 * n:6 * n], y[6 * n:7 * n]


#: The reference forms by name (``fjrm-cg codegen --reference``).
REFERENCE_FORMS = MappingProxyType({c.name: c for c in (CompiledReference, RuntimeReference)})


def reference_source(form: str, params: ReferenceParams) -> ReferenceSource:
    """The :class:`ReferenceSource` of ``form`` (a ``REFERENCE_FORMS`` name) for ``params``."""
    try:
        return REFERENCE_FORMS[form](params)
    except KeyError:
        raise ValueError(f"reference form {form!r}: must be one of {', '.join(REFERENCE_FORMS)}") from None
