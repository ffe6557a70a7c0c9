"""The registry of controllers: one entry per controller, the only place that names them.

Each :class:`ControllerEntry` holds the controller's builder (from a
:class:`~symbolic.params.ScenarioParams`), its display label, whether its runs stop at the BLF
limit, the sampled-data update input models it offers, its parameter records and the text of
its C guard error.  ``dnismco`` is the paper's controller; ``lss``, ``dsc``, ``nnc``,
``nn_tsmd`` and ``snnc`` are the Section 4 baselines as reconstructed in docs/study.md "The baselines"
(``nn-tsmd`` is accepted for ``nn_tsmd``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from types import MappingProxyType
from typing import Callable

from .actuators import ActuatorLimits
from .controller import Controller
from .dnismco import HOLDS, VARIANTS, build_dnismco
from .dsc import build_dsc
from .errors import ParameterError, UnknownControllerError
from .motor_pd import build_motor_pd
from .params import SENSED_SIGNALS, DnismcoGains, DscGains, MotorPdGains, ScenarioParams, StateFeedbackGains
from .signals import REFERENCE_FORMS, ReferenceSource
from .state_feedback import build_state_feedback, resonances

__all__ = ["ControllerEntry", "CONTROLLERS", "CONTROLLER_NAMES", "BASELINES", "REAL_ARM_BASELINES", "UnknownControllerError",
           "canonical_name", "controller_entry"]


@dataclass(frozen=True)
class ControllerEntry:
    """One controller of the registry.

    Attributes
    ----------
    name : str
        Registry key, also the C prefix ``fjrm_<name>``.
    label : str
        Display name in tables and figures (with the paper's reference).
    builder : callable
        ``(scenario, hold, Ts) -> Controller``.
    stops_at_constraint : bool
        Whether ``|e_i| >= ka_i`` ends a run (the BLF term (21) is undefined there).
    holds : tuple of str
        The sampled-data update input models it offers (``symbolic.HOLDS``).
    records : tuple of type
        Its parameter records (besides the plant), for the docs.
    guard_doc : str
        What the C module's guard error means for it.
    baseline : bool
        A baseline of the paper's comparison (not the paper's controller).
    color : str
        Its colour in every figure (Okabe-Ito, colour-blind safe).
    senses : tuple of str
        The measured signals its laws read (of ``SENSED_SIGNALS``: q, dq, qm, dqm), checked
        against the scenario's ``[sensors]``; it commands torque.
    paper : bool
        Of the paper's study (DNISMCO and the baselines of Section 4); False for the controllers
        a real-arm user would pick instead, which the reproduction leaves out.
    jet_order : int
        The highest time derivative of q_d its laws read: 2 (ddq_d) for most, all a runtime
        reference carries; 4 for the inverse-dynamics feedforward, whose jerk and snap terms a
        runtime reference leaves out (:mod:`symbolic.state_feedback`).
    """

    name: str
    label: str
    builder: Callable[[ScenarioParams, str, float, ReferenceSource], Controller]
    stops_at_constraint: bool
    holds: tuple[str, ...]
    records: tuple[type, ...]
    guard_doc: str
    baseline: bool = True
    color: str = "#000000"
    senses: tuple[str, ...] = SENSED_SIGNALS
    paper: bool = True
    jet_order: int = 2

    def build(self, scenario: ScenarioParams, *, hold: str = "foh", Ts: float | None = None,
              reference: str | None = None) -> Controller:
        """The controller for ``scenario`` (its nominal plant, gains and reference); ``Ts``
        defaults to the scenario's sample time; ``reference`` is the form of q_d
        (``REFERENCE_FORMS``: compiled into the laws, or measurement
        inputs at run time; default compiled, runtime for a sampled reference)."""
        if reference is None:
            reference = "runtime" if scenario.reference.sampled else "compiled"
        if hold not in self.holds:
            raise ParameterError(f"{self.name}: hold = {hold!r}: must be one of {', '.join(self.holds)}")
        if reference not in REFERENCE_FORMS:
            raise ParameterError(f"{self.name}: reference = {reference!r}: must be one of {', '.join(REFERENCE_FORMS)}")
        return self.builder(scenario, hold, scenario.Ts if Ts is None else Ts,
                            REFERENCE_FORMS[reference](scenario.reference))


_BLF_GUARD = "a link error reached its bound, |e_i| >= ka_i: the BLF law (21) is undefined"


def _family(name: str) -> Callable[[ScenarioParams, str, float, ReferenceSource], Controller]:
    variant = VARIANTS[name]
    section = ScenarioParams.section_of(variant.observer.gains) if variant.observer.gains is not None else None

    def build(sc: ScenarioParams, hold: str, Ts: float, reference: ReferenceSource) -> Controller:
        observer_gains = getattr(sc, section) if section is not None else None
        return build_dnismco(sc.nominal, sc.gains, reference, variant=variant, hold=hold, Ts=Ts,
                             observer_gains=observer_gains, limits=ActuatorLimits.of(sc))
    return build


def _limits_at_rate(sc: ScenarioParams, rate: Callable[[], float]) -> ActuatorLimits | None:
    """The scenario's limits, a real-arm baseline's back-calculation time 1/rate() [s] (its own
    loop's, where [actuators] gives none: the default 1/sqrt(k2) is DNISMCO's)."""
    limits = ActuatorLimits.of(sc)
    if limits is not None and sc.actuators.aw_time is None:
        limits = dataclasses.replace(limits, aw_time=1.0 / rate())
    return limits


def _motor_pd(sc: ScenarioParams, hold: str, Ts: float, reference: ReferenceSource) -> Controller:
    # its motor loop's wn
    return build_motor_pd(sc.nominal, sc.motor_pd, reference, ka=sc.gains.ka, Ts=Ts,
                          limits=_limits_at_rate(sc, lambda: sc.motor_pd.wn))


def _fsf(sc: ScenarioParams, hold: str, Ts: float, reference: ReferenceSource) -> Controller:
    # the wn of its slowest joint at rest at q(0)
    return build_state_feedback(sc.nominal, sc.fsf, reference, ka=sc.gains.ka, Ts=Ts, limits=_limits_at_rate(
        sc, lambda: sc.fsf.wn_ratio * min(resonances(sc.nominal, sc.initial.q))))


def _dsc(sc: ScenarioParams, hold: str, Ts: float, reference: ReferenceSource) -> Controller:
    return build_dsc(sc.nominal, sc.dsc, reference, ka=sc.gains.ka, Ts=Ts, limits=ActuatorLimits.of(sc))


_FAMILY_HOLDS = tuple(HOLDS)

#: The controllers by name, in the paper's order (DNISMCO, then comparisons I-IV).
CONTROLLERS = MappingProxyType({e.name: e for e in (
    ControllerEntry("dnismco", "DNISMCO", _family("dnismco"), True, _FAMILY_HOLDS, (DnismcoGains,), _BLF_GUARD,
                    baseline=False, color="#0072B2"),
    ControllerEntry("lss", "LSS [28]", _family("lss"), True, _FAMILY_HOLDS, (DnismcoGains,), _BLF_GUARD,
                    color="#E69F00"),
    ControllerEntry("dsc", "DSC [26]", _dsc, False, ("foh",), (DscGains,),
                    "a link error reached its output bound, |e_i| >= ka_i", color="#009E73"),
    ControllerEntry("nnc", "NNC [15]", _family("nnc"), True, _FAMILY_HOLDS, (DnismcoGains,), _BLF_GUARD,
                    color="#D55E00"),
    ControllerEntry("nn_tsmd", "NN-TSMD [22]", _family("nn_tsmd"), True, _FAMILY_HOLDS,
                    (DnismcoGains, VARIANTS["nn_tsmd"].observer.gains), _BLF_GUARD, color="#CC79A7"),
    ControllerEntry("snnc", "SNNC [14]", _family("snnc"), True, _FAMILY_HOLDS, (DnismcoGains,), _BLF_GUARD,
                    color="#000000"),
    # what a real-arm user would pick instead (docs/robot.md "What you would pick instead"): its
    # motor side is fed back, the link side enters through q_d; its guard reads q (|e_i| < ka_i)
    ControllerEntry("motor_pd", "motor PD + gravity [Tomei]", _motor_pd, False, ("foh",), (MotorPdGains,),
                    "a link error reached its output bound, |e_i| >= ka_i", color="#56B4E9", paper=False,
                    senses=("q", "qm", "dqm")),
    # De Luca and Spong's tracking: the task's own feedforward (docs/robot.md "Does your arm
    # fit?") and a pole-placed feedback of both sides' positions and velocities
    ControllerEntry("fsf", "state feedback + feedforward [De Luca]", _fsf, False, ("foh",), (StateFeedbackGains,),
                    "a link error reached its output bound, |e_i| >= ka_i", color="#F0E442", paper=False,
                    jet_order=4),
)})

#: Names accepted by ``--controller``.
CONTROLLER_NAMES: tuple[str, ...] = tuple(CONTROLLERS)
#: The baselines of Section 4, in the paper's order of comparisons I-IV.
BASELINES: tuple[str, ...] = tuple(k for k, e in CONTROLLERS.items() if e.baseline and e.paper)
#: The controllers a real-arm user would pick instead (not of the paper's study).
REAL_ARM_BASELINES: tuple[str, ...] = tuple(k for k, e in CONTROLLERS.items() if not e.paper)
def canonical_name(name: str, *, owner: str = "controller") -> str:
    """``nn-tsmd`` -> ``nn_tsmd``; raises :class:`UnknownControllerError` for unknown names."""
    key = str(name).strip().lower().replace("-", "_")
    if key not in CONTROLLERS:
        raise UnknownControllerError(
            f"{owner} {name!r} is unknown; allowed: {', '.join(CONTROLLER_NAMES)}")
    return key


def controller_entry(name: str) -> ControllerEntry:
    """The registry entry of ``name`` (aliases accepted)."""
    return CONTROLLERS[canonical_name(name)]
