"""Registry of the controllers the application can simulate, by name."""

from __future__ import annotations

from typing import Callable

from symbolic import Controller, ScenarioParams, build_dnismco

__all__ = ["CONTROLLER_NAMES", "UnknownControllerError", "build_controller"]


class UnknownControllerError(ValueError):
    """The controller name is not one of :data:`CONTROLLER_NAMES`."""


def _dnismco(sc: ScenarioParams) -> Controller:
    return build_dnismco(sc.nominal, sc.gains, sc.reference)


_BUILDERS: dict[str, Callable[[ScenarioParams], Controller]] = {"dnismco": _dnismco}

#: Names accepted by ``--controller``.
CONTROLLER_NAMES: tuple[str, ...] = tuple(_BUILDERS)


def build_controller(name: str, scenario: ScenarioParams) -> Controller:
    """Build controller ``name`` for ``scenario`` (nominal plant, gains, reference)."""
    try:
        builder = _BUILDERS[name]
    except KeyError:
        raise UnknownControllerError(
            f"controller {name!r} is unknown; allowed: {', '.join(CONTROLLER_NAMES)}") from None
    return builder(scenario)
