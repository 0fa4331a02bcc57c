"""The design: what to synthesise for a model, parsed and validated at load (see docs/design-file.md)."""

from usmc.synth.design.design import Design
from usmc.synth.design.estimation import EstimationSpec, SensorNoiseSpec
from usmc.synth.design.loader import builtin_designs, design_from_dict, load_design
from usmc.synth.design.spec import (
    ActuatorSpec,
    AdaptiveSpec,
    ControlSpec,
    DutyLaw,
    FreeAcceleration,
    FreeReference,
    GainsSpec,
    MatchSpec,
    NavigationAcceleration,
    NavigationLaw,
    NavigationSpec,
    SimulationSpec,
)
from usmc.synth.design.validate import STEPS_MAX, T_END_MAX, check_horizon, check_number

__all__ = [
    "ActuatorSpec",
    "AdaptiveSpec",
    "ControlSpec",
    "Design",
    "EstimationSpec",
    "DutyLaw",
    "FreeAcceleration",
    "FreeReference",
    "GainsSpec",
    "MatchSpec",
    "NavigationAcceleration",
    "NavigationLaw",
    "NavigationSpec",
    "SensorNoiseSpec",
    "SimulationSpec",
    "STEPS_MAX",
    "T_END_MAX",
    "builtin_designs",
    "check_horizon",
    "check_number",
    "design_from_dict",
    "load_design",
]
