r"""URDF files as models: the energies built symbolically from the kinematic tree (docs/urdf.md).

For each link L moved by the tree, with joint frame ``origin(xyz, rpy) * motion(q)``:

    R_L = R_parent R_origin R_axis(q),        o_L = o_parent + R_parent (t_origin + R_origin a q_prismatic),
    w_L = R_axis^T R_origin^T w_parent + a q_dot_revolute          (angular velocity in the link frame),
    c_L = b + o_L + R_L c,                    T = sum_L 1/2 m_L |c_L_dot|^2 + 1/2 w^T I w,
    V = -g sum_L m_L d . c_L,

with ``c`` the inertial origin, ``I`` the inertia tensor in the inertial frame (w rotated into it
by the inertial's rpy), ``b`` the base position of an overlay's ``[base]`` (else 0), ``d`` the
direction of gravity (-z unless the overlay says otherwise).  The Model is then declared like
any model file's (:meth:`usmc.models.model.Model.declare`: the same derivation, verification and
audit); :func:`urdf_model_table` gives the equivalent model-file table, whose expressions are
the same kinematics written with one definition per link quantity.

Every number of an inertial (mass, centre of mass, inertia) and of a joint origin's translation
and damping that is not zero is a parameter named ``<link>_<field>`` / ``<joint>_<field>``
unless the overlay names it; rotations (rpy, axes) are numbers.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, NoReturn

import casadi as ca
import numpy as np

from usmc.errors import ExpressionError, ModelError
from usmc.models.expr import parse_expression
from usmc.models.model import Model, Symbols
from usmc.models.signature import ModelSignature
from usmc.models.urdf_overlay import JOINT_FIELDS, LINK_FIELDS, Overlay, beside, load_overlay
from usmc.models.urdf_robot import FREE, MOVING, Joint, Robot, load_robot
from usmc.models.urdf_toml import model_toml, sx_text

#: Most moving joints a URDF model may have (the derivation grows as n^3 and faster).
MAX_JOINTS = 60
#: Standard gravity (m/s^2), the default of the parameter ``g``.
G0 = 9.81
_UNITS = {"mass": "kg", "x": "m", "y": "m", "z": "m", "ixx": "kg m^2", "iyy": "kg m^2", "izz": "kg m^2"}
_UNITS.update(ixy="kg m^2", ixz="kg m^2", iyz="kg m^2")


def is_urdf(path) -> bool:
    """A path that names a URDF file: a ``.urdf`` (or ``.xacro``) suffix, or a file that starts with ``<``."""
    if str(path).lower().endswith((".urdf", ".xacro")):
        return True
    if str(path).lower().endswith(".toml"):
        return False
    try:
        with open(path, "rb") as fh:
            head = fh.read(256)
    except OSError:
        return False
    return head.lstrip(b"\xef\xbb\xbf \t\r\n").startswith(b"<")


@dataclass(frozen=True)
class Quantity:
    """A URDF number: its address, value, and the parameter or overlay expression standing for it."""

    address: str
    value: float
    parameter: str | None
    expression: str | None


@dataclass(frozen=True)
class UrdfPlan:
    """Everything read from a URDF and its overlay, with the model's names, before any derivation."""

    robot: Robot
    overlay: Overlay
    name: str
    coordinates: dict  # joint name -> coordinate name, in file order
    base: str  # the link the kinematics starts from (root, or the base of the overlay)
    quantities: dict  # address -> Quantity
    parameters: dict  # name -> default
    positive: tuple[str, ...]
    inputs: tuple[str, ...]
    input_columns: tuple  # (coordinate index, input index, gain) for actuated joints, or ()
    input_limits: dict
    units: dict
    gravity: tuple[float, tuple[float, float, float]]
    description: str
    reference: str

    def symbols(self) -> Symbols:
        """The symbol table with the overlay's definitions (cheap: no derivation)."""
        ov = self.overlay
        try:
            s = Symbols(list(self.coordinates.values()), self.parameters, self.inputs, ov.eliminate)
        except ModelError as err:
            raise ModelError(f"{self.robot.label}: {err}") from None
        for key, text in ov.definitions.items():
            value = _parse(text, s.names(), ov.label, f"definitions.{key}")
            try:
                s.define(key, value)
            except ModelError as err:
                raise ModelError(f"{ov.label}: definitions.{key}: {err}") from None
        return s


def _ident(name: str) -> str:
    out = re.sub(r"\W", "_", name)
    return out if out.isidentifier() else "_" + out


def _parse(text: str, names: dict, label: str, key: str) -> ca.SX:
    try:
        return parse_expression(text, names)
    except ExpressionError as err:
        raise ModelError(f"{label}: {key}: position {err.position}: {err.message}") from None


def overlay_for(path, overlay=None) -> Overlay:
    """The overlay given, else ``robot.usmc.toml`` beside ``robot.urdf`` if it exists, else an empty one."""
    if overlay is not None:
        return overlay if isinstance(overlay, Overlay) else load_overlay(overlay)
    sibling = beside(path)
    return load_overlay(sibling) if sibling.is_file() else Overlay(label=str(sibling))


def plan_urdf(path, overlay=None) -> UrdfPlan:
    """Read a URDF and its overlay and settle every name (see the module docstring).

    Raises
    ------
    ModelError
        One line naming the file, the element and its line (or the overlay key).
    """
    robot = load_robot(path)
    ov = overlay_for(path, overlay)
    label, olabel = robot.label, ov.label

    def ofail(key: str, message: str) -> NoReturn:
        raise ModelError(f"{olabel}: {key}: {message}")

    def jfail(j: Joint, message: str) -> NoReturn:
        raise ModelError(f"{label}: line {j.line}: <joint name={j.name!r}>: {message}")

    # The base: the root, or the child of a floating joint out of the root, when the overlay poses it.
    base = robot.root
    for j in robot.joints:
        if j.type in FREE:
            if ov.base_xyz is None:
                jfail(j, f"a {j.type} joint needs an overlay with [base] xyz and rpy (the pose of {j.child!r})")
            if j.parent != robot.root or base != robot.root:
                jfail(j, f"a {j.type} joint is accepted only out of the root link, once")
            root = robot.links[robot.root]
            if root.inertial is not None and root.inertial.mass > 0:
                jfail(j, f"the root link {robot.root!r} above a {j.type} joint must be massless")
            base = j.child
    under = set(_subtree(robot, base))
    moving = [j for j in robot.joints if j.type in MOVING and j.child in under]
    if len(moving) > MAX_JOINTS:
        raise ModelError(
            f"{label}: {len(moving)} moving joints (expected at most {MAX_JOINTS}: the symbolic derivation of a larger "
            "tree would run for hours)"
        )
    coordinates = {j.name: _ident(j.name) for j in moving}
    if len(set(coordinates.values())) < len(coordinates):
        dup = next(c for c in coordinates.values() if list(coordinates.values()).count(c) > 1)
        raise ModelError(f"{label}: two joints are both named {dup!r} as identifiers (rename one)")
    if not coordinates and ov.base_xyz is None:
        raise ModelError(f"{label}: no revolute, continuous or prismatic joint (nothing moves)")
    # Links that move must say what they weigh; frames with children may be massless.
    moved = set(_subtree(robot, base)) if ov.base_xyz is not None else set()
    for j in moving:
        moved |= set(_subtree(robot, j.child))
    for j in robot.joints:
        link = robot.links[j.child]
        if j.child in moved and j.type in MOVING and link.inertial is None and not robot.children(j.child):
            raise ModelError(
                f"{label}: line {link.line}: <link name={link.name!r}>: has no <inertial> but joint {j.name!r} "
                "moves it (expected <inertial> with mass, origin and inertia)"
            )
    # The numbers, and the parameters standing for them.
    links_by_name = robot.links
    joints_by_name = {j.name: j for j in robot.joints}
    for ref in list(ov.addresses) + list(ov.quantities):
        owner, _, fieldname = ref.rpartition(".")
        is_link = owner in links_by_name and fieldname in LINK_FIELDS
        is_joint = owner in joints_by_name and fieldname in JOINT_FIELDS
        where = "parameters" if ref in ov.addresses else f"quantities.{ref}"
        if is_link and is_joint:
            ofail(where, f"{ref!r} names both a link and a joint")
        if not (is_link or is_joint):
            ofail(where, f"{ref!r}: no link or joint {owner!r} with a field {fieldname!r}")
        if is_link and links_by_name[owner].inertial is None:
            ofail(where, f"{ref!r}: link {owner!r} has no <inertial>")
    named = set(ov.addresses) | set(ov.quantities)
    values: dict[str, float] = {}
    for link in (robot.links[n] for n in robot.order() if n in under):
        if link.inertial is None:
            continue
        i = link.inertial
        own = dict(mass=i.mass, x=i.xyz[0], y=i.xyz[1], z=i.xyz[2], **i.inertia)
        for f in LINK_FIELDS:
            values[f"{link.name}.{f}"] = float(own[f])
    for j in robot.joints:
        if j.child not in under or j.child == base:
            continue
        for f, v in zip("xyz", j.xyz):
            values[f"{j.name}.{f}"] = float(v)
        if j.type in MOVING:
            values[f"{j.name}.damping"] = j.damping
    for ref in sorted(named - set(values)):
        where = f"parameters.{ov.addresses[ref]}" if ref in ov.addresses else f"quantities.{ref}"
        ofail(where, f"{ref!r} does not move with the model (it is above its base {base!r})")
    quantities: dict[str, Quantity] = {}
    parameters: dict[str, float] = {}
    positive: list[str] = []
    units: dict[str, str] = {}
    owners: dict[str, str] = {}
    for ref, value in values.items():
        if value == 0 and ref not in named:
            continue
        if ref in ov.quantities:
            quantities[ref] = Quantity(ref, value, None, ov.quantities[ref])
            continue
        owner, _, f = ref.rpartition(".")
        pname = ov.addresses.get(ref) or f"{_ident(owner)}_{f}"
        if pname in parameters:
            if ref not in ov.addresses:
                raise ModelError(
                    f"{label}: the parameter name {pname!r} of {ref!r} is also that of {owners[pname]!r} "
                    "(name one in the overlay's [parameters])"
                )
            if not math.isclose(parameters[pname], value, rel_tol=1e-12, abs_tol=1e-15):
                ofail(
                    f"parameters.{pname}",
                    f"{ref!r} is {value!r} but {owners[pname]!r} is {parameters[pname]!r} (one parameter, one value)",
                )
        else:
            parameters[pname], owners[pname] = value, ref
        quantities[ref] = Quantity(ref, value, pname, None)
        if f in ("mass", "ixx", "iyy", "izz") and pname not in positive and value > 0:
            positive.append(pname)
        if f == "damping":
            units[pname] = "N s/m" if joints_by_name[owner].type == "prismatic" else "N m s/rad"
        else:
            units[pname] = _UNITS[f]
    for key, value in ov.new_parameters.items():
        if key in parameters:
            ofail(f"parameters.{key}", f"is also the name of the URDF number {owners[key]!r}")
        parameters[key] = value
    gvec = ov.gravity or (0.0, 0.0, -G0)
    gnorm = math.sqrt(sum(v * v for v in gvec))
    if "g" in parameters:
        ofail("parameters.g", "g is the magnitude of gravity (give gravity = [gx, gy, gz] instead)")
    parameters["g"] = gnorm
    positive.append("g")
    units["g"] = "m/s^2"
    for key in ov.positive:
        if key not in parameters:
            ofail("parameters.positive", f"{key!r} is not a parameter (has: {', '.join(parameters)})")
        if parameters[key] <= 0:
            ofail(f"parameters.{key}", f"is {parameters[key]!r} (expected a positive number: it is listed in positive)")
        if key not in positive:
            positive.append(key)
    # Inputs: the overlay's map, its actuated joints, else the transmissions.
    coord_index = {j: k for k, j in enumerate(coordinates)}
    by_coord = {c: j for j, c in coordinates.items()}

    def joint_of(name: str, key: str) -> str:
        if name in coord_index:
            return name
        if name in by_coord:
            return by_coord[name]
        ofail(key, f"{name!r} is not a moving joint (has: {', '.join(coordinates) or 'none'})")

    def input_name(joint: str) -> str:
        return ("F_" if joints_by_name[joint].type == "prismatic" else "tau_") + coordinates[joint]

    columns: list[tuple[int, int, float]] = []
    limits: dict[str, float] = {}
    if ov.input_names is not None:
        inputs = tuple(ov.input_names)
        rows = ov.input_map or ()
        if len(rows) != len(coordinates) or any(len(r) != len(inputs) for r in rows):
            ofail("inputs.map", f"must be {len(coordinates)} x {len(inputs)} (coordinates x inputs)")
    elif ov.actuated is not None:
        driven = [joint_of(n, "inputs.actuated") for n in ov.actuated]
        inputs = tuple(input_name(name) for name in driven)
        for k, name in enumerate(driven):
            columns.append((coord_index[name], k, 1.0))
            effort = joints_by_name[name].effort
            if effort:
                limits[inputs[k]] = float(effort)
    elif robot.transmissions:
        inputs = tuple(input_name(t.joint) for t in robot.transmissions if t.joint in coord_index)
        for k, t in enumerate(t for t in robot.transmissions if t.joint in coord_index):
            columns.append((coord_index[t.joint], k, t.reduction))
            effort = joints_by_name[t.joint].effort
            if effort:
                limits[inputs[k]] = float(effort) / abs(t.reduction)
    else:
        raise ModelError(
            f"{label}: no actuated joint (expected <transmission> elements, or an overlay {beside(label).name} "
            'with [inputs] actuated = ["joint", ...])'
        )
    if not inputs:
        raise ModelError(f"{label}: no transmission drives a joint that moves (expected at least one input)")
    if ov.input_limits is not None:
        if len(ov.input_limits) != len(inputs):
            ofail("inputs.limits", f"must be {len(inputs)} numbers, one per input")
        limits = dict(zip(inputs, ov.input_limits))
    for name, c in coordinates.items():
        units[c] = "m" if joints_by_name[name].type == "prismatic" else "rad"
    for u in inputs:
        cols = [c for c in columns if inputs[c[1]] == u]
        prismatic = cols and joints_by_name[list(coordinates)[cols[0][0]]].type == "prismatic"
        units[u] = "N" if prismatic else "N m"
    known = [*parameters, *coordinates.values(), *ov.eliminate, *inputs]
    for key in ov.units:
        if key not in known:
            ofail(f"units.{key}", f"is not a parameter, coordinate or input (has: {', '.join(known)})")
    units.update(ov.units)
    plan = UrdfPlan(
        robot=robot,
        overlay=ov,
        name=ov.name or robot.name,
        coordinates=coordinates,
        base=base,
        quantities=quantities,
        parameters=parameters,
        positive=tuple(positive),
        inputs=inputs,
        input_columns=tuple(columns),
        input_limits=limits,
        units=units,
        gravity=(gnorm, tuple(v / gnorm for v in gvec)),  # type: ignore[arg-type]
        description=ov.description or f"{robot.name} from {Path(label).name}",
        reference=ov.reference or label,
    )
    return _prune(plan)


def _prune(plan: UrdfPlan) -> UrdfPlan:
    """Leave out the URDF numbers named automatically that the equations do not depend on.

    (The ixx of a link that only turns about y, g for motion in a horizontal plane.)  They become
    numbers: being multiplied by a structural zero, they vanish from the expressions all the same.
    Parameters the overlay names or adds are kept.
    """
    s = plan.symbols()
    names = s.names()
    T, V = _energies(plan, names, _Trace(False, {}, [], []), ca.vertcat(s.q, s.qe), ca.vertcat(s.q_dot, s.qe_dot))
    quantity = _quantities(plan, names)
    used = ca.vertcat(T, V, *[e for row in _input_map(plan, names) for e in row])
    used = ca.vertcat(used, *[row[i] for i, row in enumerate(_damping(plan, quantity))])
    kept = set(plan.overlay.addresses.values()) | set(plan.overlay.new_parameters)
    drop = [k for k in plan.parameters if k not in kept and not ca.depends_on(used, names[k])]
    if not drop:
        return plan
    quantities = {
        ref: (replace(q, parameter=None, expression=repr(q.value)) if q.parameter in drop else q)
        for ref, q in plan.quantities.items()
    }
    return replace(
        plan,
        quantities=quantities,
        parameters={k: v for k, v in plan.parameters.items() if k not in drop},
        positive=tuple(k for k in plan.positive if k not in drop),
        units={k: v for k, v in plan.units.items() if k not in drop},
    )


def _subtree(robot: Robot, link: str) -> list[str]:
    """``link`` and the links below it, depth first, children in file order (parents before children)."""
    out, todo = [], [link]
    while todo:
        here = todo.pop()
        out.append(here)
        todo.extend(reversed([j.child for j in robot.children(here)]))
    return out


def urdf_signature(path, overlay=None) -> ModelSignature:
    """The names of a URDF model without deriving it (what a design is validated against)."""
    plan = plan_urdf(path, overlay)
    return ModelSignature.of(plan.name, plan.symbols(), plan.positive)


# ------------------------------------------------------------------------------------------ kinematics
def _snap(a: np.ndarray) -> np.ndarray:
    """Round rotation entries within 1e-14 of 0 or +-1 to them (cos(pi/2) is 6e-17)."""
    a = np.array(a, dtype=float)
    for target in (0.0, 1.0, -1.0):
        a[np.abs(a - target) < 1e-14] = target
    return a


def rpy_matrix(rpy) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return _snap(
        np.array(
            [
                [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                [-sp, cp * sr, cp * cr],
            ]
        )
    )


def _const(A: np.ndarray) -> ca.DM:
    """A numeric matrix with its zeros structural, so that products skip them."""
    return ca.sparsify(ca.DM(A))


def axis_rotation(axis, q) -> ca.SX:
    """Rotation by q about the unit ``axis``: R = cos q I + sin q [a]x + (1 - cos q) a a^T (Rodrigues).

    Entries are built one by one so that a coordinate axis gives the plain matrix (cos, sin, 1).
    """
    a = [float(v) for v in axis]
    c, s = ca.cos(q), ca.sin(q)
    K = [[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]]
    out = ca.SX(3, 3)
    for i in range(3):
        for j in range(3):
            aa = a[i] * a[j]
            if i == j and aa == 1:
                out[i, j] = 1
                continue
            term = c if i == j else ca.SX(0)
            if K[i][j] != 0:
                term = term + (s if K[i][j] == 1 else -s if K[i][j] == -1 else K[i][j] * s)
            if aa != 0:
                term = term + aa * (1 - c)
            out[i, j] = term
    return out


def _rpy_sx(r, p, y) -> ca.SX:
    cr, sr, cp, sp, cy, sy = ca.cos(r), ca.sin(r), ca.cos(p), ca.sin(p), ca.cos(y), ca.sin(y)
    return ca.vertcat(
        ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        ca.horzcat(-sp, cp * sr, cp * cr),
    )


@dataclass
class _Trace:
    """How link quantities are kept: expanded (``fold`` False) or as named definitions (model-file text)."""

    fold: bool
    definitions: dict  # name -> SX in earlier names
    syms: list
    rates: list

    def keep(self, name: str, expr, has_rate: bool):
        expr = ca.SX(expr)
        if not self.fold or expr.is_constant() or expr.is_symbolic():
            return expr
        self.definitions[name] = expr
        sym = ca.SX.sym(name)
        if has_rate:
            self.syms.append(sym)
            self.rates.append(ca.SX.sym(name + "_dot"))
        return sym

    def keep_all(self, prefix: str, names: str, value: ca.SX, has_rate: bool) -> ca.SX:
        """Keep each entry of a vector (``prefix`` + one letter of ``names`` each) or of a matrix (``"R"``)."""
        out = ca.SX(value.shape[0], value.shape[1])
        for i in range(value.shape[0]):
            for j in range(value.shape[1]):
                label = f"{prefix}_R{i}{j}" if names == "R" else f"{prefix}{names[i]}"
                out[i, j] = self.keep(label, value[i, j], has_rate)
        return out


def _energies(plan: UrdfPlan, names: dict, trace: _Trace, q_vars: ca.SX, q_rates: ca.SX):
    """T and V of the tree (module docstring), from the names table (coordinates, parameters, definitions)."""
    robot, ov = plan.robot, plan.overlay
    quantity = _quantities(plan, names)

    def rate(expr):
        v = ca.vertcat(q_vars, *trace.syms)
        d = ca.vertcat(q_rates, *trace.rates)
        return ca.jtimes(ca.SX(expr), v, d)

    no_inputs = {k: v for k, v in names.items() if k not in plan.inputs}
    if ov.base_xyz is not None:
        b = ca.vertcat(*[_parse(t, no_inputs, ov.label, f"base.xyz[{k}]") for k, t in enumerate(ov.base_xyz)])
        r, p, y = (_parse(t, no_inputs, ov.label, f"base.rpy[{k}]") for k, t in enumerate(ov.base_rpy or ()))
        rd, pd, yd = rate(r), rate(p), rate(y)
        R0 = _rpy_sx(r, p, y)
        w0 = ca.vertcat(  # body rates of R = Rz(y) Ry(p) Rx(r)
            rd - yd * ca.sin(p),
            pd * ca.cos(r) + yd * ca.sin(r) * ca.cos(p),
            -pd * ca.sin(r) + yd * ca.cos(r) * ca.cos(p),
        )
    else:
        b, R0, w0 = ca.SX(3, 1), ca.SX.eye(3), ca.SX(3, 1)
    b_dot = rate(b)
    g = names["g"] if "g" in names else ca.SX(plan.gravity[0])
    down = _const(-np.array(plan.gravity[1]).reshape(1, 3))  # height = -d . position
    frames = {plan.base: (ca.SX(3, 1), R0, w0)}
    T, V = ca.SX(0), ca.SX(0)
    for link_name in _subtree(robot, plan.base):
        link = robot.links[link_name]
        key = _ident(link_name)
        if link_name != plan.base:
            j = robot.joint_to(link_name)
            assert j is not None
            o_p, R_p, w_p = frames[j.parent]
            Ro = _const(rpy_matrix(j.rpy))
            shift = ca.vertcat(*[quantity(f"{j.name}.{f}") for f in "xyz"])
            w = ca.mtimes(Ro.T, w_p)
            R = ca.mtimes(R_p, Ro)
            coord = plan.coordinates.get(j.name, "")
            if j.type in ("revolute", "continuous"):
                Ra = axis_rotation(j.axis, names[coord])
                w = ca.mtimes(Ra.T, w) + _const(np.array(j.axis).reshape(3, 1)) * names[coord + "_dot"]
                R = ca.mtimes(R, Ra)
            elif j.type == "prismatic":
                shift = shift + ca.mtimes(Ro, _const(np.array(j.axis).reshape(3, 1))) * names[coord]
            o = o_p + ca.mtimes(R_p, shift)
            if robot.children(link_name):
                R = trace.keep_all(key, "R", R, True)
                o = trace.keep_all(f"{key}_o", "xyz", o, True)
            frames[link_name] = (o, R, trace.keep_all(f"{key}_w", "xyz", w, False))
        o, R, w = frames[link_name]
        inertial = link.inertial
        if inertial is None:
            continue
        mass = quantity(f"{link_name}.mass")
        tensor = [[quantity(f"{link_name}.i{min(a, c)}{max(a, c)}") for c in "xyz"] for a in "xyz"]
        if mass.is_zero() and all(e.is_zero() for row in tensor for e in row):
            continue
        c_in = ca.vertcat(*[quantity(f"{link_name}.{f}") for f in "xyz"])
        rel = trace.keep_all(f"{key}_p", "xyz", o + ca.mtimes(R, c_in), True)
        v = b_dot + rate(rel)
        wi = ca.mtimes(_const(rpy_matrix(inertial.rpy)).T, w)
        T = T + 0.5 * mass * (v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
        rot = ca.SX(0)
        for a in range(3):
            rot = rot + tensor[a][a] * wi[a] ** 2
        for a, c in ((0, 1), (0, 2), (1, 2)):
            if not tensor[a][c].is_zero():
                rot = rot + 2 * tensor[a][c] * wi[a] * wi[c]
        T = T + 0.5 * rot
        V = V + mass * g * ca.mtimes(down, b + rel)
    return T, V


def _quantities(plan: UrdfPlan, names: dict) -> Callable[[str], ca.SX]:
    params = {k: names[k] for k in plan.parameters}
    cache: dict[str, ca.SX] = {}
    ov = plan.overlay

    def quantity(ref: str) -> ca.SX:
        if ref in cache:
            return cache[ref]
        qty = plan.quantities.get(ref)
        if qty is None:
            out = ca.SX(0)
        elif qty.parameter is not None:
            out = names[qty.parameter]
        else:
            out = _parse(str(qty.expression), params, ov.label, f"quantities.{ref}")
            defaults = ca.DM([plan.parameters[k] for k in params])
            value = float(ca.evalf(ca.substitute(out, ca.vertcat(*params.values()), defaults)))
            if not math.isclose(value, qty.value, rel_tol=1e-9, abs_tol=1e-12):
                raise ModelError(
                    f"{ov.label}: quantities.{ref}: is {value:.6g} at the default parameters "
                    f"but the URDF says {qty.value:.6g}"
                )
        cache[ref] = out
        return out

    return quantity


def _input_map(plan: UrdfPlan, names: dict) -> list:
    n, m = len(plan.coordinates), len(plan.inputs)
    if plan.overlay.input_names is not None:
        no_inputs = {k: v for k, v in names.items() if k not in plan.inputs}
        rows = plan.overlay.input_map or ()
        return [
            [_parse(t, no_inputs, plan.overlay.label, f"inputs.map[{i}][{k}]") for k, t in enumerate(r)]
            for i, r in enumerate(rows)
        ]
    B = [[ca.SX(0) for _ in range(m)] for _ in range(n)]
    for i, k, gain in plan.input_columns:
        B[i][k] = ca.SX(gain)
    return B


def _damping(plan: UrdfPlan, quantity) -> list:
    n = len(plan.coordinates)
    Cd = [[ca.SX(0) for _ in range(n)] for _ in range(n)]
    for i, j in enumerate(plan.coordinates):
        Cd[i][i] = quantity(f"{j}.damping")
    return Cd


def load_model_urdf(path, overlay=None) -> Model:
    """Load a URDF file (and its overlay) as a derived :class:`~usmc.models.model.Model`.

    Parameters
    ----------
    path : str or Path
        The ``.urdf`` file.
    overlay : str, Path or Overlay, optional
        The overlay; by default ``robot.usmc.toml`` beside ``robot.urdf`` when it exists.

    Raises
    ------
    ModelError
        One line naming the file, the element and its line (or the overlay key).
    """
    plan = plan_urdf(path, overlay)
    s = plan.symbols()
    names = s.names()
    trace = _Trace(False, {}, [], [])
    T, V = _energies(plan, names, trace, ca.vertcat(s.q, s.qe), ca.vertcat(s.q_dot, s.qe_dot))
    B = _input_map(plan, names)
    Cd = _damping(plan, _quantities(plan, names))
    ov = plan.overlay
    rates = {
        c: _parse(
            ov.rates[c], {k: v for k, v in names.items() if k not in plan.inputs}, ov.label, f"nonholonomic.{c}_dot"
        )
        for c in ov.eliminate
    }
    try:
        return Model.declare(
            plan.name,
            s,
            T,
            V,
            B,
            damping=Cd,
            eliminated_rates=rates,
            units=plan.units,
            positive=plan.positive,
            input_limits=plan.input_limits,
            description=plan.description,
            reference=plan.reference,
        )
    except ModelError as err:
        raise ModelError(f"{plan.robot.label}: {err}") from None


def urdf_model_table(path, overlay=None) -> dict:
    """The model-file table equivalent to a URDF (docs/model-file.md), energies in named parameters.

    Loading it with :func:`usmc.models.toml_model.model_from_dict` gives the same M, C, G, B and
    Cd as :func:`load_model_urdf`.
    """
    plan = plan_urdf(path, overlay)
    ov = plan.overlay
    s = plan.symbols()
    names = {k: v for k, v in s.names().items()}
    syms, rates = [], []
    for key in ov.definitions:  # the overlay's definitions stay names in the text
        names[key] = ca.SX.sym(key)
        if key + "_dot" in s:
            names[key + "_dot"] = ca.SX.sym(key + "_dot")
            syms.append(names[key])
            rates.append(names[key + "_dot"])
    trace = _Trace(True, {}, syms, rates)
    T, V = _energies(plan, names, trace, ca.vertcat(s.q, s.qe), ca.vertcat(s.q_dot, s.qe_dot))
    B = _input_map(plan, names)
    Cd = _damping(plan, _quantities(plan, names))
    n = len(plan.coordinates)
    definitions = _used(trace.definitions, [T, V, *[e for row in B for e in row], *[Cd[i][i] for i in range(n)]])
    table: dict = {
        "name": plan.name,
        "description": plan.description,
        "reference": plan.reference,
        "coordinates": list(plan.coordinates.values()),
        "parameters": {**plan.parameters, "positive": list(plan.positive)},
        "units": dict(plan.units),
        "definitions": {**ov.definitions, **{k: sx_text(v) for k, v in definitions.items()}},
        "energy": {"kinetic": sx_text(T), "potential": sx_text(V)},
        "inputs": {"names": list(plan.inputs), "map": [[sx_text(e) for e in row] for row in B]},
    }
    if plan.input_limits:
        table["inputs"]["limits"] = [plan.input_limits[u] for u in plan.inputs if u in plan.input_limits]
        if len(table["inputs"]["limits"]) != len(plan.inputs):
            del table["inputs"]["limits"]
    if any(not Cd[i][i].is_zero() for i in range(n)):
        table["damping"] = {"matrix": [[sx_text(e) for e in row] for row in Cd]}
    if ov.eliminate:
        table["nonholonomic"] = {"eliminate": list(ov.eliminate), **{c + "_dot": ov.rates[c] for c in ov.eliminate}}
    return table


def _used(definitions: dict, roots: list) -> dict:
    """The definitions the expressions ``roots`` need (directly, by their rates, or through other definitions)."""
    need: set[str] = set()
    todo = [v.name() for e in roots for v in ca.symvar(ca.SX(e))]
    while todo:
        name = todo.pop()
        base = name[:-4] if name.endswith("_dot") and name[:-4] in definitions else name
        if base in definitions and base not in need:
            need.add(base)
            todo.extend(v.name() for v in ca.symvar(definitions[base]))
    return {k: v for k, v in definitions.items() if k in need}


def urdf_to_toml(path, overlay=None) -> str:
    """The model file of :func:`urdf_model_table` as TOML text, with a few comments on what is what."""
    table = urdf_model_table(path, overlay)
    plan = plan_urdf(path, overlay)
    comments = {
        "": [
            f"Model file written by `usmc models {Path(plan.robot.label).name} --toml` (docs/urdf.md).",
            "Coordinates are the URDF's moving joints; parameters are its non-zero inertial and joint-origin numbers.",
        ],
        "definitions": [
            "<link>_R.., <link>_o.: the link frame's rotation and origin; <link>_p.: its centre of mass",
            "(relative to the base position); <link>_w.: its angular velocity in the link frame.",
        ],
    }
    return model_toml(table, comments)
