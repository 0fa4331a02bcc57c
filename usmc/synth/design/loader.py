"""Design files (docs/design-file.md): what to synthesise for a model.

A design names the model, the m tracked and n - m free coordinates, how the free
coordinates' references are formed, the gains (explicit, or matched to an LQR design), an
optional adaptive part, the desired motion and the simulation set-up.  Built-in designs are
TOML files shipped in ``usmc/designs``; a DESIGN argument is a built-in name or a path.

Every problem is a :class:`DesignError` naming the file and the key.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from usmc.errors import DesignError, ModelError
from usmc.models import get_model

_TOP = {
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
}
_CONTROL = {"tracked", "free", "free_reference", "free_value", "free_acceleration", "parameters"}
_MATCH = {"at", "Q", "R", "bryson", "K", "columns", "accept_best_fit", "starts"}
FREE_REFERENCES = ("constant", "integrated", "trajectory")
FREE_ACCELERATIONS = ("zero", "exact")


@dataclass(frozen=True)
class MatchSpec:
    """Gain matching (thesis eq 62, 96-98, 120-125): targets and the columns to match."""

    at: dict
    Q: np.ndarray | None = None
    R: np.ndarray | None = None
    bryson: dict | None = None
    K: np.ndarray | None = None
    columns: tuple = ()
    accept_best_fit: bool = False
    starts: int = 4


@dataclass(frozen=True)
class AdaptiveSpec:
    """Parameters estimated online (thesis eq 38-43) with adaptation gains and bounds."""

    parameters: tuple
    gamma: tuple
    lower: tuple | None = None
    upper: tuple | None = None
    sign: float = -1.0  # -1: the Lyapunov sign of eq 42; +1: "reversed"


@dataclass(frozen=True)
class Design:
    """A parsed, validated design.

    Attributes
    ----------
    name : str
        Built-in name or file stem.
    model : Model
        The plant model, with the design's ``[parameters]`` overrides as defaults.
    control_parameters : dict
        What the controller believes where it differs from the plant.
    tracked, free : tuple of str
        Coordinates with full desired trajectories, and those solved for underactuation.
    free_reference : str
        ``"constant"`` or ``"integrated"``.
    free_value : dict
        Constant references of the free coordinates (default 0).
    free_acceleration : str
        For velocity-level free coordinates: ``"zero"`` (thesis) or ``"exact"`` (AD).
    Lambda, Kd : arrays or None
        Explicit gains (or the start of a match).
    match : MatchSpec or None
    adaptive : AdaptiveSpec or None
    reference : dict coordinate -> expression string of t (tracked coordinates)
    navigation : dict or None
    simulation : dict
    """

    name: str
    source: str
    model: object
    control_parameters: dict
    tracked: tuple
    free: tuple
    free_reference: str
    free_value: dict
    free_acceleration: str
    Lambda: np.ndarray | None
    Kd: np.ndarray | None
    match: MatchSpec | None
    adaptive: AdaptiveSpec | None
    reference: dict
    navigation: dict | None
    simulation: dict = field(default_factory=dict)
    actuator: dict | None = None
    linear_K: np.ndarray | None = None
    description: str = ""
    thesis: str = ""

    def controller_model(self):
        """The model with the controller's beliefs as parameter defaults."""
        return self.model.with_parameters(self.control_parameters) if self.control_parameters else self.model


def builtin_designs() -> list[str]:
    """Names of the built-in designs (TOML files in ``usmc/designs``)."""
    folder = resources.files("usmc.synth.design") / "builtin"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_design(name_or_path: str) -> Design:
    """Load a built-in design by name or a design TOML file by path."""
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
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise DesignError(f"{label}: TOML syntax error: {err}") from None
    return design_from_dict(data, label, path.parent, path.stem)


def _floats(value, key, fail, length=None):
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        fail(key, f"must be numbers, got {value!r}")
    if length is not None and arr.shape != (length,):
        fail(key, f"must be a list of {length} numbers, got shape {list(arr.shape)}")
    if not np.all(np.isfinite(arr)):
        fail(key, "must be finite")
    return arr


def design_from_dict(data: dict, label: str = "<design>", folder: Path | None = None, name: str = "design") -> Design:
    """Validate a parsed design table against its model (see :func:`load_design`)."""

    def fail(key, message):
        raise DesignError(f"{label}: {key}: {message}")

    unknown = sorted(set(data) - _TOP)
    if unknown:
        fail(unknown[0], f"unknown key (allowed: {', '.join(sorted(_TOP))})")
    if "model" not in data:
        raise DesignError(f"{label}: missing key 'model'")
    model_ref = data["model"]
    if not isinstance(model_ref, str):
        fail("model", "must be a built-in model name or a model TOML path")
    if model_ref.endswith(".toml") and folder is not None and not Path(model_ref).is_absolute():
        model_ref = str(folder / model_ref)
    try:
        model = get_model(model_ref)
        plant_params = data.get("parameters", {})
        if not isinstance(plant_params, dict):
            fail("parameters", "must be a table of name = number")
        model = model.with_parameters(_param_table(plant_params, model, "parameters", fail))
    except ModelError as err:
        fail("model", str(err))

    control = data.get("control")
    if not isinstance(control, dict):
        raise DesignError(f"{label}: missing table '[control]'")
    bad = sorted(set(control) - _CONTROL)
    if bad:
        fail(f"control.{bad[0]}", f"unknown key (allowed: {', '.join(sorted(_CONTROL))})")
    for key in ("tracked", "free"):
        if key not in control:
            raise DesignError(f"{label}: missing key 'control.{key}'")
        if not isinstance(control[key], list) or not all(isinstance(c, str) for c in control[key]):
            fail(f"control.{key}", "must be a list of coordinate names")
        for c in control[key]:
            if c not in model.coordinates:
                fail(
                    f"control.{key}",
                    f"model {model.name!r} has no coordinate {c!r} (has: {', '.join(model.coordinates)})",
                )
    tracked, free = tuple(control["tracked"]), tuple(control["free"])
    if len(tracked) != model.m:
        fail("control.tracked", f"needs exactly {model.m} coordinates (one per input), got {len(tracked)}")
    if sorted(tracked + free) != sorted(model.coordinates):
        fail(
            "control.free",
            f"tracked and free must together name every coordinate once ({', '.join(model.coordinates)})",
        )
    free_reference = control.get("free_reference", "constant")
    if free_reference not in FREE_REFERENCES:
        fail("control.free_reference", f"must be one of {', '.join(FREE_REFERENCES)}, got {free_reference!r}")
    free_acc = control.get("free_acceleration", "zero")
    if free_acc not in FREE_ACCELERATIONS:
        fail("control.free_acceleration", f"must be one of {', '.join(FREE_ACCELERATIONS)}, got {free_acc!r}")
    free_value = control.get("free_value", {})
    if not isinstance(free_value, dict) or any(k not in free for k in free_value):
        fail("control.free_value", f"must be a table over the free coordinates ({', '.join(free)})")
    free_value = {k: float(v) for k, v in free_value.items()}
    control_params = _param_table(control.get("parameters", {}), model, "control.parameters", fail)

    n = model.n
    gains = data.get("gains", {})
    Lambda = Kd = None
    if gains:
        if "Lambda" in gains:
            Lambda = _floats(gains["Lambda"], "gains.Lambda", fail, n)
            if np.any(Lambda <= 0):
                i = int(np.argmax(Lambda <= 0))
                fail("gains.Lambda", f"entry {i} ({model.coordinates[i]}) is {Lambda[i]:g}: Lambda must be positive")
        if "Kd" in gains:
            Kd = _floats(gains["Kd"], "gains.Kd", fail)
            if Kd.shape != (n, n):
                fail("gains.Kd", f"must be {n} x {n}, got shape {list(Kd.shape)}")
        extra = sorted(set(gains) - {"Lambda", "Kd"})
        if extra:
            fail(f"gains.{extra[0]}", "unknown key (allowed: Lambda, Kd)")

    match = _match_spec(data.get("match"), model, fail)
    if match is None and (Lambda is None or Kd is None):
        raise DesignError(f"{label}: needs [gains] with Lambda and Kd, or a [match] table")

    adaptive = None
    if "adaptive" in data:
        a = data["adaptive"]
        params = tuple(a.get("parameters", []))
        for pname in params:
            if pname not in model.parameters:
                fail("adaptive.parameters", f"model {model.name!r} has no parameter {pname!r}")
        gamma = _floats(a.get("gamma", []), "adaptive.gamma", fail, len(params))
        if np.any(gamma <= 0):
            fail("adaptive.gamma", "must be positive")
        lower = tuple(_floats(a["lower"], "adaptive.lower", fail, len(params))) if "lower" in a else None
        upper = tuple(_floats(a["upper"], "adaptive.upper", fail, len(params))) if "upper" in a else None
        sign = a.get("sign", "lyapunov")
        if sign not in ("lyapunov", "reversed"):
            fail("adaptive.sign", f"must be 'lyapunov' or 'reversed', got {sign!r}")
        adaptive = AdaptiveSpec(params, tuple(gamma), lower, upper, -1.0 if sign == "lyapunov" else 1.0)

    reference = data.get("reference", {})
    if not isinstance(reference, dict):
        fail("reference", "must be a table of coordinate = expression of t")
    for key in reference:
        if key not in tracked and not (free_reference == "trajectory" and key in free):
            fail(
                f"reference.{key}",
                f"is not a tracked coordinate ({', '.join(tracked)})"
                + (" (free coordinates need free_reference = 'trajectory')" if key in free else ""),
            )
    navigation = data.get("navigation")
    if navigation is not None:
        from usmc.synth.motion.navigation import NavigationSpec  # validates the table

        if not isinstance(navigation, dict):
            fail("navigation", "must be a table")
        NavigationSpec.from_table(navigation, f"{label}: navigation")
        if len(model.eliminated) != 2:
            fail("navigation", f"model {model.name!r} has no planar position (X, Y) to navigate")
    linear_K = None
    if "baselines" in data:
        b = data["baselines"]
        if not isinstance(b, dict) or set(b) - {"K"}:
            fail("baselines", "must be a table with K (the linear baseline's gains, u = -K (x - x_d))")
        if "K" in b:
            linear_K = _floats(b["K"], "baselines.K", fail)
            if linear_K.shape != (model.m, 2 * model.n):
                fail("baselines.K", f"must be {model.m} x {2 * model.n}, got shape {list(linear_K.shape)}")
    simulation = data.get("simulation", {})
    if "initial" in simulation:
        for key in simulation["initial"]:
            if key not in model.state and key not in model.eliminated:
                fail(f"simulation.initial.{key}", f"model {model.name!r} has no state {key!r}")
    return Design(
        name=name,
        source=label,
        model=model,
        control_parameters=control_params,
        tracked=tracked,
        free=free,
        free_reference=free_reference,
        free_value=free_value,
        free_acceleration=free_acc,
        Lambda=Lambda,
        Kd=Kd,
        match=match,
        adaptive=adaptive,
        reference=dict(reference),
        navigation=navigation,
        simulation=dict(simulation),
        actuator=data.get("actuator"),
        linear_K=linear_K,
        description=str(data.get("description", "")),
        thesis=str(data.get("thesis", "")),
    )


def _param_table(table, model, key, fail) -> dict:
    if not isinstance(table, dict):
        fail(key, "must be a table of name = number")
    out = {}
    for k, v in table.items():
        if k not in model.parameters:
            fail(f"{key}.{k}", f"model {model.name!r} has no parameter {k!r}")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            fail(f"{key}.{k}", f"must be a number, got {v!r}")
        out[k] = float(v)
    return out


def _match_spec(table, model, fail) -> MatchSpec | None:
    if table is None:
        return None
    bad = sorted(set(table) - _MATCH)
    if bad:
        fail(f"match.{bad[0]}", f"unknown key (allowed: {', '.join(sorted(_MATCH))})")
    at = table.get("at", {})
    for k in at:
        if k not in model.state and k not in model.inputs:
            fail(f"match.at.{k}", f"model {model.name!r} has no state or input {k!r}")
    nx, m = 2 * model.n, model.m
    Q = R = K = bryson = None
    if "K" in table:
        K = _floats(table["K"], "match.K", fail)
        if K.shape != (m, nx):
            fail("match.K", f"must be {m} x {nx} (inputs x states), got shape {list(K.shape)}")
    elif "bryson" in table:
        b = table["bryson"]
        bryson = {
            "x_max": _floats(b.get("x_max"), "match.bryson.x_max", fail, nx),
            "u_max": _floats(b.get("u_max"), "match.bryson.u_max", fail, m),
        }
        if np.any(bryson["x_max"] <= 0) or np.any(bryson["u_max"] <= 0):
            fail("match.bryson", "maximum values must be positive")
    else:
        if "Q" not in table or "R" not in table:
            fail("match", "needs Q and R, or bryson = { x_max, u_max }, or K")
        Q = _floats(table["Q"], "match.Q", fail)
        R = _floats(table["R"], "match.R", fail)
        Q = np.diag(Q) if Q.ndim == 1 else Q
        R = np.diag(R) if R.ndim == 1 else R
        if Q.shape != (nx, nx):
            fail("match.Q", f"must have {nx} diagonal entries (or be {nx} x {nx})")
        if R.shape != (m, m):
            fail("match.R", f"must have {m} diagonal entries (or be {m} x {m})")
    columns = tuple(table.get("columns", model.state))
    for c in columns:
        if c not in model.state:
            fail("match.columns", f"model {model.name!r} has no state {c!r} (has: {', '.join(model.state)})")
    return MatchSpec(
        at=dict(at),
        Q=Q,
        R=R,
        bryson=bryson,
        K=K,
        columns=columns,
        accept_best_fit=bool(table.get("accept_best_fit", False)),
        starts=int(table.get("starts", 4)),
    )
