"""The overlay of a URDF (``robot.usmc.toml`` beside ``robot.urdf``): what a URDF cannot say.

Tables (docs/urdf.md): ``name``, ``description``, ``reference``, ``gravity``; ``[inputs]``
(``actuated = [joints]``, or ``names`` and ``map`` as in a model file; ``limits``);
``[parameters]`` (``name = number`` adds a parameter, ``name = "link.mass"`` or a list of
addresses names URDF numbers, ``positive``); ``[quantities]`` (``"link.ixx" = "m_w*R^2/4"``:
a URDF number written as an expression of parameters); ``[definitions]``; ``[units]``;
``[nonholonomic]`` (rolling constraints, as in a model file); ``[base]`` (``xyz`` and ``rpy``:
the pose of the root link, or of the child of a floating joint, as expressions of the
coordinates).  Every error is one line ``FILE: KEY: what is wrong``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn

from usmc.errors import ModelError

_TOP = {
    "name",
    "description",
    "reference",
    "gravity",
    "inputs",
    "parameters",
    "quantities",
    "definitions",
    "units",
    "nonholonomic",
    "base",
}

#: Addressable numbers of a link and of a joint (``link.mass``, ``joint.damping``).
LINK_FIELDS = ("mass", "x", "y", "z", "ixx", "iyy", "izz", "ixy", "ixz", "iyz")
JOINT_FIELDS = ("x", "y", "z", "damping")


@dataclass(frozen=True)
class Overlay:
    """The parsed overlay; expressions are kept as text and parsed against the model's names."""

    label: str
    name: str | None = None
    description: str | None = None
    reference: str | None = None
    gravity: tuple[float, float, float] | None = None
    actuated: tuple[str, ...] | None = None
    input_names: tuple[str, ...] | None = None
    input_map: tuple | None = None
    input_limits: tuple[float, ...] | None = None
    new_parameters: dict = field(default_factory=dict)
    addresses: dict = field(default_factory=dict)  # "link.mass" -> parameter name
    positive: tuple[str, ...] = ()
    quantities: dict = field(default_factory=dict)  # "link.ixx" -> expression text
    definitions: dict = field(default_factory=dict)
    units: dict = field(default_factory=dict)
    eliminate: tuple[str, ...] = ()
    rates: dict = field(default_factory=dict)
    base_xyz: tuple[str, str, str] | None = None
    base_rpy: tuple[str, str, str] | None = None


def beside(urdf_path) -> Path:
    """The overlay usmc looks for next to a URDF: ``robot.urdf`` -> ``robot.usmc.toml``."""
    p = Path(urdf_path)
    return p.with_name(p.stem + ".usmc.toml")


def load_overlay(path) -> Overlay:
    """Read and check an overlay file's shape (names are checked against the URDF later).

    Raises
    ------
    ModelError
        One line ``FILE: KEY: what is wrong``.
    """
    path = Path(path)
    label = str(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as err:
        raise ModelError(f"{label}: cannot read overlay file ({err.strerror})") from None
    except UnicodeDecodeError as err:
        raise ModelError(f"{label}: not UTF-8 text (byte {err.start}; expected a UTF-8 TOML file)") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ModelError(f"{label}: TOML syntax error: {err}") from None
    return overlay_from_dict(data, label)


def overlay_from_dict(data: dict, label: str) -> Overlay:
    """The :class:`Overlay` of a parsed TOML table (see :func:`load_overlay`)."""

    def fail(key: str, message: str) -> NoReturn:
        raise ModelError(f"{label}: {key}: {message}")

    def strings(value, key: str, count: int | None = None) -> tuple[str, ...]:
        if not isinstance(value, list) or not all(isinstance(v, (str, int, float)) for v in value):
            fail(key, "must be a list of strings")
        if count is not None and len(value) != count:
            fail(key, f"must have {count} entries, got {len(value)}")
        return tuple(str(v) for v in value)

    def table(key: str, allowed: set | None = None) -> dict:
        value = data.get(key, {})
        if not isinstance(value, dict):
            fail(key, "must be a table")
        if allowed is not None:
            bad = sorted(set(value) - allowed)
            if bad:
                fail(f"{key}.{bad[0]}", f"unknown key (allowed: {', '.join(sorted(allowed))})")
        return value

    bad = sorted(set(data) - _TOP)
    if bad:
        fail(bad[0], f"unknown key (allowed: {', '.join(sorted(_TOP))})")
    for key in ("name", "description", "reference"):
        if key in data and (not isinstance(data[key], str) or not data[key]):
            fail(key, "must be a non-empty string")
    gravity = None
    if "gravity" in data:
        g = data["gravity"]
        if not isinstance(g, list) or len(g) != 3 or not all(_finite(v) for v in g) or not any(g):
            fail("gravity", "must be 3 finite numbers, not all zero (m/s^2, e.g. [0, 0, -9.81])")
        gravity = tuple(float(v) for v in g)
    inputs = table("inputs", {"actuated", "names", "map", "limits"})
    actuated = names = rows = limits = None
    if "actuated" in inputs:
        if "names" in inputs or "map" in inputs:
            fail("inputs.actuated", "give either actuated or names and map, not both")
        actuated = strings(inputs["actuated"], "inputs.actuated")
        if not actuated:
            fail("inputs.actuated", "must name at least one joint")
    elif "names" in inputs or "map" in inputs:
        if "names" not in inputs or "map" not in inputs:
            fail("inputs", "a full input map needs both names and map")
        names = strings(inputs["names"], "inputs.names")
        if not isinstance(inputs["map"], list) or not all(isinstance(r, list) for r in inputs["map"]):
            fail("inputs.map", "must be a list of rows (one per coordinate), each a list of expressions")
        rows = tuple(tuple(str(v) for v in r) for r in inputs["map"])
    if "limits" in inputs:
        lim = inputs["limits"]
        if not isinstance(lim, list) or not all(_finite(v) and float(v) > 0 for v in lim):
            fail("inputs.limits", "must be a list of positive numbers, one per input")
        limits = tuple(float(v) for v in lim)
    params = table("parameters")
    new: dict[str, float] = {}
    addresses: dict[str, str] = {}
    positive: tuple[str, ...] = ()
    for key, value in params.items():
        if key == "positive":
            positive = strings(value, "parameters.positive")
            continue
        if not key.isidentifier():
            fail(f"parameters.{key}", "is not an identifier")
        if _finite(value):
            new[key] = float(value)
            continue
        refs = [value] if isinstance(value, str) else value
        if not isinstance(refs, list) or not refs or not all(isinstance(r, str) for r in refs):
            fail(f"parameters.{key}", 'must be a number, an address such as "link2.mass", or a list of addresses')
        for ref in refs:
            _address(ref, f"parameters.{key}", fail)
            if ref in addresses:
                fail(f"parameters.{key}", f"{ref!r} is already named {addresses[ref]!r}")
            addresses[ref] = key
    quantities = {}
    for key, value in table("quantities").items():
        _address(key, f"quantities.{key}", fail)
        if not isinstance(value, (str, int, float)) or isinstance(value, bool):
            fail(f"quantities.{key}", "must be an expression of parameters")
        if key in addresses:
            fail(f"quantities.{key}", f"is also named {addresses[key]!r} in [parameters] (give one or the other)")
        quantities[key] = str(value)
    definitions = {k: str(v) for k, v in table("definitions").items()}
    units = table("units")
    if not all(isinstance(v, str) for v in units.values()):
        fail("units", 'must be a table of name = "unit"')
    nh = table("nonholonomic")
    eliminate = strings(nh.get("eliminate", []), "nonholonomic.eliminate")
    rates = {}
    for key, value in nh.items():
        if key == "eliminate":
            continue
        if not key.endswith("_dot") or key[:-4] not in eliminate:
            fail(f"nonholonomic.{key}", "is not the rate of an eliminated coordinate")
        rates[key[:-4]] = str(value)
    for coord in eliminate:
        if coord not in rates:
            fail("nonholonomic", f"missing key '{coord}_dot' (the rate of the eliminated coordinate {coord})")
    base = table("base", {"xyz", "rpy"})
    xyz = strings(base["xyz"], "base.xyz", 3) if "xyz" in base else None
    rpy = strings(base["rpy"], "base.rpy", 3) if "rpy" in base else None
    if base and (xyz is None or rpy is None):
        fail("base", "needs both xyz and rpy (expressions of the coordinates)")
    return Overlay(
        label=label,
        name=data.get("name"),
        description=data.get("description"),
        reference=data.get("reference"),
        gravity=gravity,  # type: ignore[arg-type]  # three entries, checked above
        actuated=actuated,
        input_names=names,
        input_map=rows,
        input_limits=limits,
        new_parameters=new,
        addresses=addresses,
        positive=positive,
        quantities=quantities,
        definitions=definitions,
        units=dict(units),
        eliminate=eliminate,
        rates=rates,
        base_xyz=xyz,  # type: ignore[arg-type]  # three entries, checked above
        base_rpy=rpy,  # type: ignore[arg-type]
    )


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _address(ref: str, key: str, fail) -> None:
    owner, dot, name = ref.rpartition(".")
    if not dot or not owner or name not in LINK_FIELDS + JOINT_FIELDS:
        fail(
            key,
            f"{ref!r} is not an address (expected link.FIELD with FIELD in {', '.join(LINK_FIELDS)}, "
            f"or joint.FIELD with FIELD in {', '.join(JOINT_FIELDS)})",
        )
