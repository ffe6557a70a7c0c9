"""Symbolic models: parameters, the n-link FJRM plant, signals, control blocks, controllers.

Pure builders that return named ``casadi.Function`` objects; no I/O.
"""

from .closed_loop import build_closed_loop, build_plant_rk4, build_rk4_step, closed_loop_field, closed_loop_size
from .controller import (Controller, ParametricController, ParamVector, VectorLayout, rewrap,
                         build_zero_torque, close_reference)
from .declare import (COUNT, PER_JOINT, REAL, SPAN, TEXT, Kind, Param, Record, RecordKind,
                      declarations, declared, default_text, param, parameter_table, record_from_mapping, record_to_mapping,
                      runtime_values)
from .dnismco import (APPROXIMATORS, DEFAULT_TS, DNISMCO_SIGNALS, HOLDS, OBSERVERS, VARIANTS, Approximator,
                      Hold, LawMutation, Observer, PsiClip, PsiDeadband, PsiGuard, Variant, build_dnismco, dnismco_layout, dnismco_param_defaults,
                      dnismco_param_layout, dnismco_param_vector)
from .dsc import DSC_SIGNALS, build_dsc, dsc_param_vector
from .errors import ParameterError, UnknownControllerError
from .params import (SAMPLE_TIME, SENSED_SIGNALS, TERMS, ActuatorParams, MotorPdGains, StateFeedbackGains, SensorParams, ArmParams, DisturbanceParams, DnismcoGains, DscGains, GainSet, InitialState, PlantParams,
                     ReferenceParams, ScenarioParams, SinusoidTerm, TsmdoGains, paper_gain_sets)
from .plant import PlantModel, build_plant, build_plant_ode_uncertain, split_state
from .rigid_body import (JOINT_TYPES, STANDARD_GRAVITY, Body, JointLimits, KinematicTree, PlanarChain, RigidBodyModel,
                         UrdfModel, forward_dynamics, solve_spd)
from .registry import BASELINES, CONTROLLER_NAMES, REAL_ARM_BASELINES, CONTROLLERS, ControllerEntry, canonical_name, controller_entry
from .signals import (REFERENCE_FORMS, REFERENCE_SIGNALS, CompiledReference, ReferenceSource, RuntimeReference,
                      build_disturbance, build_disturbance_uncertain, build_reference, disturbance_amplitudes,
                      reference_source)

__all__ = [
    "Controller", "ParametricController", "ParamVector", "VectorLayout", "rewrap", "close_reference", "build_zero_torque",
    "COUNT", "PER_JOINT", "REAL", "SPAN", "TERMS", "TEXT", "Kind", "Param", "Record", "RecordKind",
    "declarations", "declared", "default_text", "param", "parameter_table", "record_from_mapping", "record_to_mapping",
    "runtime_values",
    "DNISMCO_SIGNALS", "build_dnismco", "dnismco_layout", "dnismco_param_defaults", "dnismco_param_layout",
    "dnismco_param_vector", "DEFAULT_TS", "LawMutation", "PsiGuard", "PsiClip", "PsiDeadband", "TsmdoGains", "Variant", "VARIANTS", "Observer",
    "OBSERVERS", "Approximator", "APPROXIMATORS", "Hold", "HOLDS",
    "DSC_SIGNALS", "build_dsc", "dsc_param_vector", "DscGains", "SAMPLE_TIME",
    "DisturbanceParams", "DnismcoGains", "InitialState", "ParameterError", "PlantParams", "ArmParams", "ActuatorParams", "MotorPdGains", "StateFeedbackGains", "SensorParams", "SENSED_SIGNALS",
    "ReferenceParams", "ScenarioParams", "SinusoidTerm", "GainSet", "paper_gain_sets", "PlantModel", "build_plant",
    "split_state", "build_disturbance", "build_reference", "REFERENCE_FORMS", "REFERENCE_SIGNALS",
    "CompiledReference", "ReferenceSource", "RuntimeReference", "reference_source", "build_plant_ode_uncertain",
    "build_disturbance_uncertain", "disturbance_amplitudes", "build_closed_loop", "build_rk4_step",
    "build_plant_rk4", "closed_loop_field", "closed_loop_size",
    "BASELINES", "CONTROLLER_NAMES", "REAL_ARM_BASELINES", "CONTROLLERS", "ControllerEntry",
    "UnknownControllerError", "canonical_name", "controller_entry",
    "RigidBodyModel", "PlanarChain", "UrdfModel", "KinematicTree", "Body", "JointLimits", "JOINT_TYPES",
    "STANDARD_GRAVITY", "solve_spd", "forward_dynamics",
]
