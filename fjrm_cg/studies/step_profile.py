"""Where the DNISMCO step's work goes, term by term (issue 35 item 3; docs/performance.md
"Where the step's work goes").

The sampled step (:func:`symbolic.dnismco.dnismco_cost_terms`, the laws without the actuator
limits) and its terms in one SX graph; :func:`codegen.op_profile.term_costs` charges each of
the step's operations, parameter-only work left out (the module's ``prepare`` does it), to the
first term that needs it, in the order of :data:`TERM_ORDER`.  Beside the profile, the
operations of the step the module really generates (limits included), so that a reader sees
how much of it the profile covers.
"""

from __future__ import annotations

from dataclasses import dataclass

from codegen.op_profile import TermCost, term_costs
from symbolic import REFERENCE_FORMS, VARIANTS, ScenarioParams
from symbolic.dnismco import dnismco_cost_terms

from ..controllers import build_controller

__all__ = ["TERM_ORDER", "StepProfile", "step_profile"]

#: The terms in the order their work is attributed (a term is charged what it adds to the ones
#: before it), with the paper's equations; the outputs of dnismco_cost_terms they group.
TERM_ORDER: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("reference and errors", "(3), (5), (21), (43)-(44)", ("reference_and_errors",)),
    ("nominal model M_no(q)", "(1)", ("nominal_model",)),
    ("RBF networks C_NN, G_NN", "(38)-(40)", ("RBF_networks",)),
    ("disturbance observer", "(45)-(48)", ("observer",)),
    ("virtual control and filters", "(49), (33)-(36)", ("virtual_control_and_filters",)),
    ("torque", "(25), (4), (6)", ("torque", "tau")),
    ("weight updates", "(41)-(42), exponential Euler", ("weight_updates",)),
)
#: What the rest of the step is: the other states' sampled update.
REST_LABEL = ("integrals, observer and filter states, history", "(5)-(6), the hold")


@dataclass(frozen=True)
class StepProfile:
    """The profile of one scenario's DNISMCO step.

    Attributes
    ----------
    scenario : str
    n : int
        Joints.
    terms : tuple of (label, equations, TermCost)
        In :data:`TERM_ORDER`, then the rest; their operations sum to ``profiled``.
    profiled : int
        Operations per step of the profiled (unlimited) step, parameter-only work left out.
    module : int
        Operations per step of the step the module generates (``update`` with the limits).
    """

    scenario: str
    n: int
    terms: tuple[tuple[str, str, TermCost], ...]
    profiled: int
    module: int


def step_profile(scenario: ScenarioParams, *, name: str = "", reference: str | None = None) -> StepProfile:
    """The operations of ``scenario``'s DNISMCO-family step by term.

    Parameters
    ----------
    scenario : ScenarioParams
        Its controller must be of the DNISMCO family (``symbolic.VARIANTS``).
    name : str
        How the record names the scenario.
    reference : str, optional
        The form of q_d (``symbolic.REFERENCE_FORMS``); default the registry's (compiled, or at
        run time for a sampled reference).  The committed modules take it at run time
        (:data:`~fjrm_cg.studies.cmodule.SHIPPED_REFERENCE`).
    """
    variant = VARIANTS[scenario.controller]
    section = ScenarioParams.section_of(variant.observer.gains) if variant.observer.gains is not None else None
    form = reference or ("runtime" if scenario.reference.sampled else "compiled")
    reference = REFERENCE_FORMS[form](scenario.reference)
    f = dnismco_cost_terms(scenario.nominal, scenario.gains, reference, Ts=scenario.Ts, variant=variant,
                           observer_gains=getattr(scenario, section) if section is not None else None)
    kernel = ("tau", "weight_updates", "other_states")
    costs = term_costs(f, [(label, list(outs)) for label, _, outs in TERM_ORDER], kernel, hoisted=("p",))
    labels = [(label, eq) for label, eq, _ in TERM_ORDER] + [REST_LABEL]
    terms = tuple((label, eq, cost) for (label, eq), cost in zip(labels, costs))    # the last: REST
    # the module's step: tau and xs_next of the controller the module is generated from, counted
    # by the same walk (all of it the kernel, parameter-only work left out)
    step = build_controller(scenario.controller, scenario, reference=form).step_function()
    module = sum(c.operations for c in term_costs(step, [], ["tau", "xs_next"], hoisted=("p",)))
    return StepProfile(scenario=name, n=scenario.n, terms=terms, profiled=sum(c.operations for c in costs),
                       module=module)
