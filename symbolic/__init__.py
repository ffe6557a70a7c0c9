"""Symbolic models: parameters, the n-link FJRM plant, signals, control blocks, controllers.

Pure builders that return named ``casadi.Function`` objects; no I/O.
"""

from .closed_loop import build_closed_loop, build_plant_rk4, build_rk4_step, closed_loop_field, closed_loop_size
from .controller import Controller, ParametricController, VectorLayout, bake_parameters, build_zero_torque
from .dnismco import (DEFAULT_TS, DNISMCO_PARAM_DOCS, DNISMCO_SIGNALS, VARIANTS, LawMutation, TsmdoGains,
                      Variant, build_dnismco, dnismco_layout,
                      dnismco_param_defaults, dnismco_param_layout)
from .dsc import DSC_PARAM_DOCS, DSC_SIGNALS, build_dsc
from .params import (DisturbanceParams, DnismcoGains, DscGains, InitialState, ParameterError, PlantParams,
                     ReferenceParams, ScenarioParams, SinusoidTerm)
from .plant import PlantModel, build_plant, build_plant_ode_uncertain, split_state
from .signals import (build_disturbance, build_disturbance_uncertain, build_reference,
                      disturbance_amplitudes)

__all__ = [
    "Controller", "ParametricController", "VectorLayout", "bake_parameters", "build_zero_torque", "DNISMCO_SIGNALS",
    "build_dnismco", "dnismco_layout", "dnismco_param_defaults", "dnismco_param_layout", "DEFAULT_TS",
    "LawMutation", "TsmdoGains", "Variant", "VARIANTS",
    "DSC_PARAM_DOCS", "DSC_SIGNALS", "build_dsc", "DscGains",
    "DisturbanceParams", "DnismcoGains", "InitialState", "ParameterError", "PlantParams",
    "ReferenceParams", "ScenarioParams", "SinusoidTerm", "PlantModel", "build_plant",
    "split_state", "build_disturbance", "build_reference", "build_plant_ode_uncertain",
    "build_disturbance_uncertain", "disturbance_amplitudes", "build_closed_loop", "build_rk4_step",
    "build_plant_rk4", "closed_loop_field", "closed_loop_size", "DNISMCO_PARAM_DOCS",
]
