"""The Design: one parsed, validated design file (frozen), and its plain-data form."""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from usmc.models.model import Model
from usmc.synth.design.actuator import speed_function
from usmc.synth.design.estimation import EstimationSpec
from usmc.synth.design.spec import (
    ActuatorSpec,
    AdaptiveSpec,
    ControlSpec,
    ExportSpec,
    FreeAcceleration,
    FreeReference,
    GainsSpec,
    MatchSpec,
    NavigationSpec,
    SimulationSpec,
    _plain,
)
from usmc.synth.design.validate import Table


@dataclass(frozen=True, eq=False)
class Design:
    """A parsed, validated design.

    Attributes
    ----------
    name : str
        Built-in name or file stem.
    source : str
        The file (or built-in name) it was read from, for messages.
    model : Model
        The plant model, with the design's ``[parameters]`` overrides as defaults.
    control_parameters : dict
        What the controller believes where it differs from the plant (``[control.parameters]``).
    tracked, free : tuple of str
        Coordinates with full desired trajectories, and those solved for underactuation.
    free_reference : FreeReference
    free_value : dict
        Constant references of the free coordinates (default 0).
    free_acceleration : FreeAcceleration
    Lambda, Kd : arrays or None
        Explicit gains (or the start of a match).
    match : MatchSpec or None
    adaptive : AdaptiveSpec or None
    reference : dict coordinate -> expression string of t (tracked coordinates)
    navigation : NavigationSpec or None
    simulation : SimulationSpec
    actuator : ActuatorSpec or None
    linear_K : array or None
        ``[baselines] K``, the linear baseline's gains (u = -K (x - x_d)).
    accept_unstable : bool
        ``[control] accept_unstable``.
    model_ref : str
        The ``model`` key as resolved (built-in name or model file path).
    plant_parameters : dict
        The ``[parameters]`` overrides of the plant.
    estimation : EstimationSpec or None
        ``[estimation]``: the estimators of the exported sensor-to-duty loop.
    export : ExportSpec
        ``[export]``: the precision of the exported C.

    Assigning plain tables through :func:`dataclasses.replace` (``navigation={...}``) parses them.
    """

    name: str
    source: str
    model: Model
    control_parameters: dict
    tracked: tuple
    free: tuple
    free_reference: FreeReference
    free_value: dict
    free_acceleration: FreeAcceleration
    Lambda: np.ndarray | None
    Kd: np.ndarray | None
    match: MatchSpec | None
    adaptive: AdaptiveSpec | None
    reference: dict
    navigation: NavigationSpec | None
    simulation: SimulationSpec = field(default_factory=SimulationSpec)
    actuator: ActuatorSpec | None = None
    linear_K: np.ndarray | None = None
    description: str = ""
    thesis: str = ""
    accept_unstable: bool = False
    model_ref: str = ""
    plant_parameters: dict = field(default_factory=dict)
    estimation: EstimationSpec | None = None
    export: ExportSpec = field(default_factory=ExportSpec)
    motor_speed: ca.Function | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        # Tables given as plain data (replace(design, navigation={...})) are parsed here.
        put = lambda key, value: object.__setattr__(self, key, value)  # noqa: E731
        put("free_reference", FreeReference(self.free_reference))
        put("free_acceleration", FreeAcceleration(self.free_acceleration))
        if self.navigation is not None and not isinstance(self.navigation, NavigationSpec):
            put("navigation", NavigationSpec.parse(Table(dict(self.navigation), "navigation", self.source)))
        if self.actuator is not None and not isinstance(self.actuator, ActuatorSpec):
            put("actuator", ActuatorSpec.parse(Table(dict(self.actuator), "actuator", self.source), self.model))
        if self.estimation is not None and not isinstance(self.estimation, EstimationSpec):
            put("estimation", EstimationSpec.parse(Table(dict(self.estimation), "estimation", self.source), self.model))
        if not isinstance(self.export, ExportSpec):
            put("export", ExportSpec.parse(Table(dict(self.export), "export", self.source)))
        if not isinstance(self.simulation, SimulationSpec):
            put("simulation", SimulationSpec.parse(Table(dict(self.simulation), "simulation", self.source), self.model))
        if not self.model_ref:
            put("model_ref", self.model.name)
        put("motor_speed", speed_function(self.actuator, self.model) if self.actuator is not None else None)

    @property
    def rate(self) -> float | None:
        """The design's one sample rate [Hz]: ``[simulation] rate``, else ``[match] rate``; None if neither.

        The loader refuses a design whose two rates differ; the loop is matched, judged, simulated
        and exported at this rate (:func:`usmc.synth.pipeline.controller_rate`).
        """
        if self.simulation.rate is not None:
            return float(self.simulation.rate)
        if self.match is not None and self.match.rate is not None:
            return float(self.match.rate)
        return None

    @property
    def control(self) -> ControlSpec:
        """The ``[control]`` table."""
        return ControlSpec(
            tuple(self.tracked),
            tuple(self.free),
            self.free_reference,
            dict(self.free_value),
            self.free_acceleration,
            dict(self.control_parameters),
            self.accept_unstable,
        )

    @property
    def gains(self) -> GainsSpec:
        """The ``[gains]`` table."""
        return GainsSpec(self.Lambda, self.Kd)

    def with_plant_parameters(self, overrides: dict) -> "Design":
        """The design with the plant model's parameters overridden (``--param``).

        The controller follows the plant (it is built on the same model), except for the
        parameters that ``[control.parameters]`` sets: those keep the design's values.
        """
        if not overrides:
            return self
        from dataclasses import replace

        model = self.model.with_parameters(overrides)
        return replace(self, model=model, plant_parameters={**dict(self.plant_parameters or {}), **overrides})

    def require_regular_mass_matrices(self) -> None:
        """Raise :class:`~usmc.errors.ModelError` when the plant's or the controller's mass matrix
        is singular or indefinite at rest or at seeded states (``Model.mass_matrix_problem``)."""
        for model in (self.model, self.controller_model()):
            model.require_regular_mass_matrix()

    def controller_model(self):
        """The model with the controller's beliefs as parameter defaults."""
        return self.model.with_parameters(self.control_parameters) if self.control_parameters else self.model

    def to_dict(self) -> dict:
        """Plain TOML-able data: ``design_from_dict(d.to_dict())`` is equal to ``d``."""
        d: dict = {"model": self.model_ref}
        if self.description:
            d["description"] = self.description
        if self.thesis:
            d["thesis"] = self.thesis
        if self.plant_parameters:
            d["parameters"] = dict(self.plant_parameters)
        d["control"] = self.control.to_dict()
        if self.Lambda is not None or self.Kd is not None:
            d["gains"] = self.gains.to_dict()
        for key in ("match", "adaptive", "navigation", "actuator", "estimation"):
            spec = getattr(self, key)
            if spec is not None:
                d[key] = spec.to_dict()
        if self.reference:
            d["reference"] = dict(self.reference)
        d["simulation"] = self.simulation.to_dict()
        if self.export != ExportSpec():
            d["export"] = self.export.to_dict()
        if self.linear_K is not None:
            d["baselines"] = {"K": _plain(self.linear_K)}
        return d

    def __eq__(self, other) -> bool:
        return isinstance(other, Design) and self.to_dict() == other.to_dict() and self.model == other.model

    __hash__ = None  # type: ignore[assignment]
