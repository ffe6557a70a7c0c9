"""The fjrm-cg application: simulation, the paper's scenarios, figures, reports, CLI.

The public names load on first use (PEP 562): importing the package, as the ``fjrm-cg``
command does first, loads nothing, so that a Ctrl-C while the libraries load is handled by
:func:`fjrm_cg.cli.main` (one line, exit 130) and ``fjrm-cg --help`` waits for no study.
"""

from __future__ import annotations

import importlib

#: Each public name and the module that defines it.
_PUBLIC = {
    "CONTROLLER_NAMES": "controllers", "UnknownControllerError": "controllers", "build_controller": "controllers",
    "RECORD_PERIOD": "run.simulate", "ConstraintViolation": "run.simulate", "Divergence": "run.simulate", "Metrics": "run.simulate",
    "SimulationError": "run.simulate", "SimulationResult": "run.simulate", "Simulator": "run.simulate",
    "default_cache_dir": "run.simulate", "steps_per_second": "run.simulate",
}

__all__ = list(_PUBLIC)


def __getattr__(name: str):
    if name not in _PUBLIC:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_PUBLIC[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
