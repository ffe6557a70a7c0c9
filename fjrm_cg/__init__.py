"""The fjrm-cg application: simulation, the paper's scenarios, figures, reports, CLI."""

from .controllers import CONTROLLER_NAMES, UnknownControllerError, build_controller
from .simulate import (RECORD_PERIOD, ConstraintViolation, Divergence, Metrics, SimulationError,
                       SimulationResult, Simulator, default_cache_dir, steps_per_second)

__all__ = ["CONTROLLER_NAMES", "UnknownControllerError", "build_controller", "RECORD_PERIOD",
           "ConstraintViolation", "Divergence", "Metrics", "SimulationError", "SimulationResult",
           "Simulator", "default_cache_dir", "steps_per_second"]
