"""The application's view of the controller registry (:mod:`symbolic.registry`), and the check
that a scenario names one of its controllers (the records of :mod:`symbolic.params` do not
know the registry, which is built from them)."""

from __future__ import annotations

import dataclasses

from symbolic import (BASELINES, CONTROLLER_NAMES, CONTROLLERS, Controller, ScenarioParams, UnknownControllerError,
                      canonical_name, controller_entry)

__all__ = ["CONTROLLER_NAMES", "CONTROLLERS", "BASELINES", "UnknownControllerError", "build_controller",
           "canonical_name", "controller_entry", "known_controller", "stops_at_constraint"]


def known_controller(scenario: ScenarioParams, *, owner: str = "controller") -> ScenarioParams:
    """``scenario`` with its ``controller`` as the registry's name (``nn-tsmd`` -> ``nn_tsmd``).

    Parameters
    ----------
    scenario : ScenarioParams
        A scenario; its record accepts any non-empty controller text.
    owner : str
        How the message names the key, e.g. ``"controller"`` after a file's path.

    Raises
    ------
    UnknownControllerError
        ``<owner> 'pid' is unknown; allowed: dnismco, ...``.
    """
    name = canonical_name(scenario.controller, owner=owner)
    return scenario if name == scenario.controller else dataclasses.replace(scenario, controller=name)


def stops_at_constraint(name: str) -> bool:
    """Whether |e_i| >= ka_i ends a run of controller ``name`` (its registry entry says)."""
    return controller_entry(name).stops_at_constraint


def build_controller(name: str, scenario: ScenarioParams, *, hold: str = "foh",
                     Ts: float | None = None, reference: str | None = None) -> Controller:
    """Build controller ``name`` for ``scenario`` (nominal plant, gains, reference, Ts); with
    ``reference="runtime"`` it takes q_d, dq_d, ddq_d as measurement inputs (7n entries; the
    default for a sampled reference, else ``"compiled"``)."""
    return controller_entry(name).build(scenario, hold=hold, Ts=Ts, reference=reference)
