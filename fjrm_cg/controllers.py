"""Registry of the controllers the application can simulate, by name.

``dnismco`` is the paper's controller; ``lss``, ``dsc``, ``nnc``, ``nn_tsmd`` and ``snnc``
are the Section 4 baselines as reconstructed in the reading notes (``nn-tsmd`` is accepted
for ``nn_tsmd``).
"""

from __future__ import annotations

from typing import Callable

from symbolic import VARIANTS, Controller, DscGains, ScenarioParams, build_dnismco, build_dsc

__all__ = ["CONTROLLER_NAMES", "BASELINES", "UnknownControllerError", "build_controller",
           "canonical_name", "stops_at_constraint"]


class UnknownControllerError(ValueError):
    """The controller name is not one of :data:`CONTROLLER_NAMES`."""


def _family(name: str) -> Callable[[ScenarioParams], Controller]:
    def build(sc: ScenarioParams) -> Controller:
        return build_dnismco(sc.nominal, sc.gains, sc.reference, variant=VARIANTS[name])
    return build


def _dsc(sc: ScenarioParams) -> Controller:
    return build_dsc(sc.nominal, DscGains(), sc.reference, ka=sc.gains.ka)


_BUILDERS: dict[str, Callable[[ScenarioParams], Controller]] = {
    "dnismco": _family("dnismco"), "lss": _family("lss"), "dsc": _dsc, "nnc": _family("nnc"),
    "nn_tsmd": _family("nn_tsmd"), "snnc": _family("snnc"),
}

#: Names accepted by ``--controller``.
CONTROLLER_NAMES: tuple[str, ...] = tuple(_BUILDERS)
#: The baselines of Section 4, in the paper's order of comparisons I-IV.
BASELINES: tuple[str, ...] = ("lss", "dsc", "nnc", "nn_tsmd", "snnc")


def canonical_name(name: str) -> str:
    """``nn-tsmd`` -> ``nn_tsmd``; raises :class:`UnknownControllerError` for unknown names."""
    key = name.strip().lower().replace("-", "_")
    if key not in _BUILDERS:
        raise UnknownControllerError(
            f"controller {name!r} is unknown; allowed: {', '.join(CONTROLLER_NAMES)}")
    return key


def stops_at_constraint(name: str) -> bool:
    """Whether |e_i| >= ka_i ends a run: the BLF term (21) of the DNISMCO family is undefined
    there; DSC has no BLF, so its runs go on and record the violation."""
    return canonical_name(name) != "dsc"


def build_controller(name: str, scenario: ScenarioParams) -> Controller:
    """Build controller ``name`` for ``scenario`` (nominal plant, gains, reference)."""
    return _BUILDERS[canonical_name(name)](scenario)
