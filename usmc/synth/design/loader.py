"""Design files (docs/design-file.md): what to synthesise for a model, validated completely at load.

A design names the model, the m tracked and n - m free coordinates, how the free
coordinates' references are formed, the gains (explicit, or matched to an LQR design), an
optional adaptive part, the desired motion and the simulation set-up.  Built-in designs are
TOML files shipped in ``usmc/synth/design/builtin``; a DESIGN argument is a built-in name or a path.

Every table is parsed into its spec (:mod:`usmc.synth.design.spec`) by one validator
(:mod:`usmc.synth.design.validate`): types, finiteness, ranges and shapes first, then names
against the model's signature (its names, read without deriving it).  Only a design without
any error reaches the derivation of the model.  Every problem is one :class:`DesignError`
line ``FILE: table.key: what is wrong (expected ...)``.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

import casadi as ca

from usmc.errors import DesignError, InputError, ModelError
from usmc.models import get_model, model_signature
from usmc.synth.design.design import Design
from usmc.synth.design.estimation import EstimationSpec
from usmc.synth.design.spec import (
    ActuatorSpec,
    AdaptiveSpec,
    ControlSpec,
    ExportSpec,
    FreeReference,
    GainsSpec,
    MatchSpec,
    NavigationSpec,
    SimulationSpec,
    parameter_values,
)
from usmc.synth.design.validate import Table, reference_window_problem

TOP_KEYS = (
    "model",
    "description",
    "thesis",
    "parameters",
    "control",
    "adaptive",
    "gains",
    "match",
    "reference",
    "navigation",
    "simulation",
    "actuator",
    "baselines",
    "estimation",
    "export",
)


def builtin_designs() -> list[str]:
    """Names of the built-in designs (TOML files in ``usmc/synth/design/builtin``)."""
    folder = resources.files("usmc.synth.design") / "builtin"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_design(name_or_path: str) -> Design:
    """Load a built-in design by name or a design TOML file by path.

    Raises
    ------
    DesignError
        For an unknown name, an unreadable or non-UTF-8 file, a TOML syntax error and every
        problem :func:`design_from_dict` finds.
    """
    if name_or_path in builtin_designs():
        path = Path(str(resources.files("usmc.synth.design") / "builtin" / f"{name_or_path}.toml"))
        label = name_or_path
    else:
        path = Path(name_or_path)
        label = str(path)
        if not path.is_file():
            raise DesignError(
                f"unknown design {name_or_path!r}: not a built-in ({', '.join(builtin_designs())}) nor a file"
            )
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise DesignError(f"{label}: cannot read design file ({err.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise DesignError(f"{label}: not UTF-8 text (byte {err.start}; expected a UTF-8 TOML file)") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise DesignError(f"{label}: TOML syntax error: {err}") from None
    return design_from_dict(data, label, path.parent, path.stem)


def design_from_dict(data: dict, label: str = "<design>", folder: Path | None = None, name: str = "design") -> Design:
    """Validate a parsed design table against its model and derive the model (see :func:`load_design`)."""
    top = Table(data, "", label).only(TOP_KEYS)
    model_ref = top.string("model")
    if model_ref.endswith((".toml", ".urdf", ".URDF")) and folder is not None and not Path(model_ref).is_absolute():
        model_ref = str(folder / model_ref)
    try:
        sig = model_signature(model_ref)
    except (InputError, ModelError) as err:
        top.fail("model", str(err))
    top.model = sig.name
    description, thesis = top.string("description", ""), top.string("thesis", "")
    plant_params = parameter_values(top.table("parameters", {}), sig)
    control = ControlSpec.parse(top.table("control"), sig)
    gains = GainsSpec.parse(top.table("gains", {}), sig)
    match = MatchSpec.parse(top.table("match"), sig) if "match" in top else None
    if match is None and (gains.Lambda is None or gains.Kd is None):
        top.fail_here("has no gains (expected [gains] with Lambda and Kd, or a [match] table)")
    adaptive = AdaptiveSpec.parse(top.table("adaptive"), sig) if "adaptive" in top else None
    reference = _reference(top.table("reference", {}), control)
    navigation = None
    if "navigation" in top:
        nav_t = top.table("navigation")
        navigation = NavigationSpec.parse(nav_t)
        navigation.check_model(nav_t, sig)
        if len(control.tracked) != 2:
            nav_t.fail_here(f"maps (v, omega) to two tracked coordinates (expected 2, got {len(control.tracked)})")
    simulation = SimulationSpec.parse(top.table("simulation", {}), sig)
    if match is not None and match.rate is not None and simulation.rate is not None and match.rate != simulation.rate:
        top.table("simulation").fail(
            "rate",
            f"is {simulation.rate:g} Hz but [match] rate is {match.rate:g} Hz (expected one rate: the loop is "
            "matched, judged and exported at the same rate)",
        )
    for key, text in reference.items():
        problem = reference_window_problem(text, simulation.t_end)
        if problem:
            top.table("reference").fail(key, problem)
    actuator = ActuatorSpec.parse(top.table("actuator"), sig) if "actuator" in top else None
    estimation = EstimationSpec.parse(top.table("estimation"), sig) if "estimation" in top else None
    export = ExportSpec.parse(top.table("export")) if "export" in top else ExportSpec()
    linear_K = None
    if "baselines" in top:
        b = top.table("baselines").only(("K",))
        linear_K = b.matrix("K", (sig.m, 2 * sig.n), "inputs x states") if "K" in b else None
    # Every check has passed: only now is the model derived.
    try:
        model = get_model(model_ref)
        model = model.with_parameters(plant_params) if plant_params else model
    except (InputError, ModelError) as err:
        top.fail("model", str(err))
    return Design(
        name=name,
        source=label,
        model=model,
        control_parameters=control.parameters,
        tracked=control.tracked,
        free=control.free,
        free_reference=control.free_reference,
        free_value=control.free_value,
        free_acceleration=control.free_acceleration,
        Lambda=gains.Lambda,
        Kd=gains.Kd,
        match=match,
        adaptive=adaptive,
        reference=reference,
        navigation=navigation,
        simulation=simulation,
        actuator=actuator,
        linear_K=linear_K,
        description=description,
        thesis=thesis,
        accept_unstable=control.accept_unstable,
        model_ref=model_ref,
        plant_parameters=plant_params,
        estimation=estimation,
        export=export,
    )


def _reference(t: Table, control: ControlSpec) -> dict:
    """``[reference]``: coordinate = expression of t, over the tracked coordinates (and the free
    ones when ``free_reference = "trajectory"``)."""
    trajectory = control.free_reference is FreeReference.TRAJECTORY
    allowed = list(control.tracked) + (list(control.free) if trajectory else [])
    names = {"t": ca.SX.sym("t")}
    out = {}
    for key in t.data:
        if key not in allowed:
            hint = " (free coordinates need free_reference = 'trajectory')" if key in control.free else ""
            t.fail(key, f"is not a tracked coordinate (expected one of: {', '.join(allowed)}){hint}")
        out[key] = t.expression(key, names)
    return out
