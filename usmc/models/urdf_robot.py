"""A URDF's kinematic tree as typed, frozen data (links, joints, transmissions), validated.

What is read (docs/urdf.md): ``<link>`` with its ``<inertial>`` (``origin xyz rpy``, ``mass``,
``inertia``); ``<joint>`` of type ``revolute``, ``continuous``, ``prismatic`` or ``fixed``
with ``origin``, ``axis``, ``limit`` and ``dynamics damping``; ``<transmission>`` (simple, one
joint to one actuator).  ``visual``, ``collision``, ``material``, ``gazebo`` and meshes are
ignored.  Refused with one line naming the element and its line: unknown joint types,
``mimic``, a link with two parents (a closed chain), a cycle, negative masses, indefinite
inertias and non-numeric values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, NoReturn

import numpy as np

from usmc.errors import ModelError
from usmc.models.urdf_xml import Element, read_urdf_xml

#: How the readers below report an element's problem (never returns).
Fail = Callable[[Element, str], NoReturn]

#: Joint types that carry one coordinate, and the one without.
MOVING = ("revolute", "continuous", "prismatic")
#: Joint types a URDF may name that usmc refuses without an overlay that replaces them.
FREE = ("floating", "planar")


@dataclass(frozen=True)
class Inertial:
    """Mass (kg), centre of mass ``xyz`` (m) and inertia tensor (kg m^2) in the frame ``rpy`` (rad)."""

    mass: float
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    inertia: dict  # ixx, ixy, ixz, iyy, iyz, izz
    line: int

    def tensor(self) -> np.ndarray:
        """The 3 x 3 inertia tensor about the centre of mass, in the inertial frame."""
        i = self.inertia
        return np.array(
            [[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]], [i["ixz"], i["iyz"], i["izz"]]],
            dtype=float,
        )


@dataclass(frozen=True)
class Link:
    name: str
    inertial: Inertial | None
    line: int


@dataclass(frozen=True)
class Joint:
    """A joint: ``child`` frame = ``parent`` frame * origin(xyz, rpy) * motion(q about/along axis)."""

    name: str
    type: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    effort: float | None
    damping: float
    line: int


@dataclass(frozen=True)
class Transmission:
    """A simple transmission: joint effort = ``reduction`` x actuator effort."""

    name: str
    joint: str
    actuator: str
    reduction: float
    line: int


@dataclass(frozen=True)
class Robot:
    """The validated tree: links by name, joints in file order, the root link, transmissions."""

    name: str
    label: str
    links: dict
    joints: tuple[Joint, ...]
    root: str
    transmissions: tuple[Transmission, ...]

    def joint_to(self, link: str) -> Joint | None:
        """The joint whose child is ``link`` (None for the root)."""
        for j in self.joints:
            if j.child == link:
                return j
        return None

    def children(self, link: str) -> list[Joint]:
        """Joints whose parent is ``link``, in file order."""
        return [j for j in self.joints if j.parent == link]

    def order(self) -> list[str]:
        """Links from the root outward (depth first, children in file order)."""
        out, todo = [], [self.root]
        while todo:
            link = todo.pop()
            out.append(link)
            todo.extend(reversed([j.child for j in self.children(link)]))
        return out


def load_robot(path) -> Robot:
    """Read and validate a URDF file (see the module docstring).

    Raises
    ------
    ModelError
        One line ``FILE: line N: <element name=...>: what is wrong``.
    """
    root, label = read_urdf_xml(path)
    return robot_from_xml(root, label)


def robot_from_xml(root: Element, label: str) -> Robot:
    """The validated :class:`Robot` of a parsed ``<robot>`` element."""

    def fail(el: Element, message: str) -> NoReturn:
        name = el.attrs.get("name")
        what = f"<{el.tag} name={name!r}>" if name is not None else f"<{el.tag}>"
        raise ModelError(f"{label}: line {el.line}: {what}: {message}")

    elements = [root]
    while elements:
        el = elements.pop()
        if el.tag.startswith("xacro:"):
            fail(
                el,
                "is a xacro macro (expected a plain URDF: expand it first, e.g. xacro robot.urdf.xacro > robot.urdf)",
            )
        elements.extend(el.children)
    links: dict[str, Link] = {}
    for el in root.all("link"):
        name = _name(el, fail)
        if name in links:
            fail(el, f"link {name!r} is declared twice (first at line {links[name].line})")
        inertial = el.first("inertial")
        links[name] = Link(name, _inertial(inertial, fail) if inertial is not None else None, el.line)
    if not links:
        fail(root, "has no <link> (expected at least one)")
    joints: list[Joint] = []
    seen: dict[str, Joint] = {}
    for el in root.all("joint"):
        j = _joint(el, links, fail)
        if j.name in seen:
            fail(el, f"joint {j.name!r} is declared twice (first at line {seen[j.name].line})")
        seen[j.name] = j
        joints.append(j)
    parent_of: dict[str, Joint] = {}
    for j in joints:
        if j.child in parent_of:
            first = parent_of[j.child]
            raise ModelError(
                f"{label}: line {j.line}: <joint name={j.name!r}>: link {j.child!r} already has the parent joint "
                f"{first.name!r} (line {first.line}): closed kinematic chains are not supported"
            )
        parent_of[j.child] = j
    roots = [n for n in links if n not in parent_of]
    if not roots:
        j = joints[0]
        raise ModelError(f"{label}: line {j.line}: <joint name={j.name!r}>: the joints form a cycle (no root link)")
    if len(roots) > 1:
        el = next(e for e in root.all("link") if e.attrs.get("name") == roots[1])
        fail(el, f"is not connected to the root link {roots[0]!r} (expected one tree)")
    # Every link reachable from the root, else a cycle hides among the remaining ones.
    reached, todo = {roots[0]}, [roots[0]]
    while todo:
        here = todo.pop()
        for j in joints:
            if j.parent == here and j.child not in reached:
                reached.add(j.child)
                todo.append(j.child)
    stuck = [j for j in joints if j.child not in reached]
    if stuck:
        j = stuck[0]
        raise ModelError(f"{label}: line {j.line}: <joint name={j.name!r}>: the joints form a cycle")
    transmissions = tuple(_transmission(el, seen, fail) for el in root.all("transmission"))
    actuated: dict[str, Transmission] = {}
    for t in transmissions:
        if t.joint in actuated:
            fail(_element(root, "transmission", t.name), f"joint {t.joint!r} already has a transmission")
        actuated[t.joint] = t
    return Robot(_name(root, fail), label, links, tuple(joints), roots[0], transmissions)


def _element(root: Element, tag: str, name: str) -> Element:
    return next(e for e in root.all(tag) if e.attrs.get("name") == name)


def _name(el: Element, fail: Fail) -> str:
    name = el.attrs.get("name")
    if not name:
        fail(el, "has no name attribute")
    return str(name)


def _numbers(el: Element, key: str, count: int, default, fail: Fail) -> tuple:
    text = el.attrs.get(key)
    if text is None:
        return tuple(default)
    parts = text.split()
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        fail(el, f"{key}={text!r} is not {count} numbers")
    if len(values) != count:
        fail(el, f"{key}={text!r} has {len(values)} numbers (expected {count})")
    if not all(math.isfinite(v) for v in values):
        fail(el, f"{key}={text!r} is not finite")
    return values


def _number(el: Element, key: str, fail: Fail, default: float | None = None) -> float:
    text = el.attrs.get(key)
    if text is None:
        if default is None:
            fail(el, f"has no {key} attribute")
        return default
    return _numbers(el, key, 1, (default,), fail)[0]


def _inertial(el: Element, fail: Fail) -> Inertial:
    origin = el.first("origin")
    xyz = _numbers(origin, "xyz", 3, (0, 0, 0), fail) if origin is not None else (0.0, 0.0, 0.0)
    rpy = _numbers(origin, "rpy", 3, (0, 0, 0), fail) if origin is not None else (0.0, 0.0, 0.0)
    mass_el = el.first("mass")
    if mass_el is None:
        fail(el, "has no <mass>")
    mass = _number(mass_el, "value", fail)
    if mass < 0:
        fail(mass_el, f"mass {mass!r} is negative (expected >= 0 kg)")
    inertia_el = el.first("inertia")
    if inertia_el is None:
        fail(el, "has no <inertia>")
    inertia = {k: _number(inertia_el, k, fail) for k in _INERTIA}
    out = Inertial(mass, xyz, rpy, inertia, el.line)
    eig = np.linalg.eigvalsh(out.tensor())
    if eig[0] < -1e-12 * max(1.0, float(np.max(np.abs(eig)))):
        fail(
            inertia_el,
            f"inertia tensor is indefinite (eigenvalues {', '.join(f'{e:.4g}' for e in eig)}; expected >= 0)",
        )
    return out


_INERTIA = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _joint(el: Element, links: dict, fail: Fail) -> Joint:
    name = _name(el, fail)
    kind = el.attrs.get("type")
    if kind is None:
        fail(el, "has no type attribute")
    if kind not in MOVING + ("fixed",) + FREE:
        fail(el, f"unknown joint type {kind!r} (expected revolute, continuous, prismatic or fixed)")
    mimic = el.first("mimic")
    if mimic is not None:
        fail(mimic, f"joint {name!r} mimics another joint: mimic joints are not supported")
    ends = []
    for tag in ("parent", "child"):
        sub = el.first(tag)
        if sub is None or not sub.attrs.get("link"):
            fail(el, f"has no <{tag} link=...>")
        if sub.attrs["link"] not in links:
            fail(sub, f"link {sub.attrs['link']!r} is not declared (has: {', '.join(links)})")
        ends.append(sub.attrs["link"])
    if ends[0] == ends[1]:
        fail(el, f"joins link {ends[0]!r} to itself (the joints form a cycle)")
    origin = el.first("origin")
    xyz = _numbers(origin, "xyz", 3, (0, 0, 0), fail) if origin is not None else (0.0, 0.0, 0.0)
    rpy = _numbers(origin, "rpy", 3, (0, 0, 0), fail) if origin is not None else (0.0, 0.0, 0.0)
    axis_el = el.first("axis")
    axis = _numbers(axis_el, "xyz", 3, (1, 0, 0), fail) if axis_el is not None else (1.0, 0.0, 0.0)
    norm = math.sqrt(sum(a * a for a in axis))
    if kind in MOVING and norm < 1e-9:
        fail(axis_el if axis_el is not None else el, "axis is zero (expected a direction)")
    axis = tuple(a / norm for a in axis) if norm else axis
    limit = el.first("limit")
    effort = None
    if limit is None and kind in ("revolute", "prismatic"):
        fail(el, f"a {kind} joint needs <limit effort=... velocity=...> (as the URDF specification asks)")
    if limit is not None:
        effort = _number(limit, "effort", fail, 0.0 if kind not in ("revolute", "prismatic") else None)
        if effort < 0:
            fail(limit, f"effort {effort!r} is negative (expected >= 0)")
        lower, upper = _number(limit, "lower", fail, 0.0), _number(limit, "upper", fail, 0.0)
        if lower > upper:
            fail(limit, f"lower {lower!r} is above upper {upper!r}")
        _number(limit, "velocity", fail, 0.0 if kind not in ("revolute", "prismatic") else None)
    dynamics = el.first("dynamics")
    damping = _number(dynamics, "damping", fail, 0.0) if dynamics is not None else 0.0
    if damping < 0 and dynamics is not None:
        fail(dynamics, f"damping {damping!r} is negative (expected >= 0)")
    return Joint(name, kind, ends[0], ends[1], xyz, rpy, axis, effort or None, damping, el.line)


def _transmission(el: Element, joints: dict, fail: Fail) -> Transmission:
    name = el.attrs.get("name", "")
    type_el = el.first("type")
    kind = el.attrs.get("type") or (type_el.text.strip() if type_el is not None else "")
    if kind and not kind.endswith("SimpleTransmission"):
        fail(
            el, f"transmission type {kind!r} is not supported (expected a SimpleTransmission: one joint, one actuator)"
        )
    js, acts = el.all("joint"), el.all("actuator")
    if len(js) != 1 or len(acts) != 1:
        fail(el, f"has {len(js)} joints and {len(acts)} actuators (expected one of each)")
    joint = js[0].attrs.get("name", "")
    if joint not in joints:
        fail(js[0], f"joint {joint!r} is not declared")
    if joints[joint].type not in MOVING:
        fail(js[0], f"joint {joint!r} is {joints[joint].type} (expected a revolute, continuous or prismatic joint)")
    reduction = 1.0
    red = acts[0].first("mechanicalReduction") or el.first("mechanicalReduction")
    if red is not None:
        try:
            reduction = float(red.text.strip())
        except ValueError:
            fail(red, f"{red.text.strip()!r} is not a number")
        if not math.isfinite(reduction) or reduction == 0:
            fail(red, f"{reduction!r} is not a finite non-zero number")
    return Transmission(name, joint, acts[0].attrs.get("name", joint), reduction, el.line)
