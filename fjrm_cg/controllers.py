"""The application's view of the controller registry (:mod:`symbolic.registry`)."""

from __future__ import annotations

from symbolic import (BASELINES, CONTROLLER_NAMES, CONTROLLERS, Controller, ScenarioParams, UnknownControllerError,
                      canonical_name, controller_entry)

__all__ = ["CONTROLLER_NAMES", "CONTROLLERS", "BASELINES", "UnknownControllerError", "build_controller",
           "canonical_name", "controller_entry", "stops_at_constraint"]


def stops_at_constraint(name: str) -> bool:
    """Whether |e_i| >= ka_i ends a run of controller ``name`` (its registry entry says)."""
    return controller_entry(name).stops_at_constraint


def build_controller(name: str, scenario: ScenarioParams, *, hold: str = "foh",
                     Ts: float | None = None) -> Controller:
    """Build controller ``name`` for ``scenario`` (nominal plant, gains, reference, Ts)."""
    return controller_entry(name).build(scenario, hold=hold, Ts=Ts)
