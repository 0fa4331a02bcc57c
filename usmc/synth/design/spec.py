"""Typed, frozen specs of the design tables (docs/design-file.md), each parsed once by :class:`Table`.

Modes are str-valued Enums (``FreeReference.CONSTANT == "constant"``); old spellings of option
values are aliases resolved at load (``law = "eq72"`` is :attr:`NavigationLaw.LYAPUNOV`,
``duty = "eq119"`` is :attr:`DutyLaw.SCALED_BACK_EMF`).  Every spec has ``to_dict()`` (plain
TOML-able data; parsing it again gives an equal spec).  The specs read as mappings too
(``spec.get("t_end")``, ``{**spec, "k1": 2.0}``), with the keys of ``to_dict()``.

``sig`` below is the model's :class:`~usmc.models.signature.ModelSignature` (or the Model): names
and sizes, available before any derivation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum

import casadi as ca
import numpy as np

from usmc.synth.design.validate import Table, horizon_problem
from usmc.synth.motion.navigation import NavigationAcceleration, NavigationLaw
from usmc.synth.motion.trajectory import PATHS


class _Choice(str, Enum):
    """A str-valued option whose old spellings (``_aliases``) map to members."""

    @classmethod
    def _missing_(cls, value):
        target = _ALIASES.get(cls.__name__, {}).get(value)
        return cls(target) if target is not None else None

    def __str__(self) -> str:
        return str(self.value)


class FreeReference(_Choice):
    """How the free coordinates' references are formed (thesis eq 31-37)."""

    CONSTANT = "constant"
    INTEGRATED = "integrated"
    TRAJECTORY = "trajectory"


class FreeAcceleration(_Choice):
    """Desired acceleration of velocity-level free coordinates: the thesis's zero, or exact by AD."""

    ZERO = "zero"
    EXACT = "exact"


class DutyLaw(_Choice):
    """Torque to duty cycle (thesis eq 110-113, 119).

    ``motor-inverse`` (alias ``corrected``): D = (R_a tau / K_t + K_b omega) / V_s, the exact
    inverse of the motor model; ``scaled-back-emf`` (alias ``eq119``): the printed eq 119,
    D = R_a (tau + K_b omega) / (K_t V_s), whose back-emf term is scaled by R_a / K_t.
    """

    MOTOR_INVERSE = "motor-inverse"
    SCALED_BACK_EMF = "scaled-back-emf"


class ActuatorType(_Choice):
    """What the hardware takes: a torque (saturated), a DC motor's duty cycle, PWM counts."""

    TORQUE = "torque"
    DC_MOTOR = "dc-motor"
    PWM = "pwm"


class Precision(_Choice):
    """Floating-point type of the exported C and of the controller in the loop."""

    DOUBLE = "double"
    SINGLE = "single"


class AdaptiveSign(_Choice):
    """Sign of the adaptation law: eq 42's (``lyapunov``) or its opposite (``reversed``)."""

    LYAPUNOV = "lyapunov"
    REVERSED = "reversed"


_ALIASES = {
    "DutyLaw": {"corrected": "motor-inverse", "eq119": "scaled-back-emf"},
}
#: Planar path kinds of ``[navigation] path`` (``expr`` takes x and y expressions of t).
PATH_KINDS = (*PATHS, "expr")


def _plain(value):
    """Plain TOML-able data: arrays to lists, Enums to their values, None-valued keys dropped."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items() if v is not None}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return value


class _Spec(Mapping):
    """Equality, hashing and the read-only mapping view through ``to_dict()``."""

    def to_dict(self) -> dict:
        raise NotImplementedError

    def __getitem__(self, key):
        return self.to_dict()[key]

    def __iter__(self):
        return iter(self.to_dict())

    def __len__(self) -> int:
        return len(self.to_dict())

    def __eq__(self, other) -> bool:
        return type(other) is type(self) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


def _names(sig) -> dict:
    return sig.symbols.names()


@dataclass(frozen=True, eq=False)
class ControlSpec(_Spec):
    """``[control]``: tracked and free coordinates, the free references, the controller's beliefs.

    ``accept_unstable``: synthesise even when the closed loop is not stable (otherwise an
    unstable design is refused).
    """

    tracked: tuple[str, ...]
    free: tuple[str, ...]
    free_reference: FreeReference = FreeReference.CONSTANT
    free_value: dict = field(default_factory=dict)
    free_acceleration: FreeAcceleration = FreeAcceleration.ZERO
    parameters: dict = field(default_factory=dict)
    accept_unstable: bool = False

    KEYS = ("tracked", "free", "free_reference", "free_value", "free_acceleration", "parameters", "accept_unstable")

    @classmethod
    def parse(cls, t: Table, sig) -> "ControlSpec":
        t.only(cls.KEYS)
        free_reference = t.choice("free_reference", FreeReference, "constant")
        free_acc = t.choice("free_acceleration", FreeAcceleration, "zero")
        accept = t.boolean("accept_unstable", False)
        free_value_t = t.table("free_value", {})
        params_t = t.table("parameters", {})
        tracked = t.names("tracked", sig.coordinates, "coordinate")
        free = t.names("free", sig.coordinates, "coordinate")
        if len(tracked) != sig.m:
            t.fail("tracked", f"names {len(tracked)} coordinates (expected {sig.m}, one per input)")
        if sorted(tracked + free) != sorted(sig.coordinates):
            every = ", ".join(sig.coordinates)
            t.fail("free", f"tracked and free do not name every coordinate once (expected {every})")
        free_value = free_value_t.numbers(free, "free coordinate")
        return cls(tracked, free, free_reference, free_value, free_acc, parameter_values(params_t, sig), accept)

    def to_dict(self) -> dict:
        d: dict = {
            "tracked": list(self.tracked),
            "free": list(self.free),
            "free_reference": self.free_reference.value,
            "free_acceleration": self.free_acceleration.value,
            "accept_unstable": self.accept_unstable,
        }
        if self.free_value:
            d["free_value"] = dict(self.free_value)
        if self.parameters:
            d["parameters"] = dict(self.parameters)
        return d


def parameter_values(t: Table, sig) -> dict[str, float]:
    """``name = number`` over the model's parameters; positive where the model says so."""
    t.keys_in(sig.parameters, "parameter")
    return {k: t.number(k, positive=k in sig.positive) for k in t.data}


@dataclass(frozen=True, eq=False)
class GainsSpec(_Spec):
    """``[gains]``: explicit Lambda (n, positive) and Kd (n x n), or the start of a match."""

    Lambda: np.ndarray | None = None
    Kd: np.ndarray | None = None

    @classmethod
    def parse(cls, t: Table, sig) -> "GainsSpec":
        t.only(("Lambda", "Kd"))
        Lambda = t.vector("Lambda", sig.n) if "Lambda" in t else None
        if Lambda is not None and np.any(Lambda <= 0):
            i = int(np.argmax(Lambda <= 0))
            t.fail("Lambda", f"entry {i} ({sig.coordinates[i]}) is {Lambda[i]:g} (expected positive entries)")
        Kd = t.matrix("Kd", (sig.n, sig.n), "coordinates x coordinates") if "Kd" in t else None
        return cls(Lambda, Kd)

    def to_dict(self) -> dict:
        return _plain({"Lambda": self.Lambda, "Kd": self.Kd})


@dataclass(frozen=True, eq=False)
class MatchSpec(_Spec):
    """``[match]``: gain matching (thesis eq 62, 96-98, 120-125): the target and the columns.

    The target is ``K`` (m x 2n), or LQR with ``Q`` (2n, symmetric PSD) and ``R`` (m, symmetric
    PD) as diagonals or full matrices, or Bryson's rule ``bryson = {x_max, u_max}``.  ``rate``
    [Hz] (optional, None = continuous), ``delay`` (0 or 1 samples) and ``rho_max`` (0 < rho_max
    <= 1, default 0.99) set up a sampled-data match.
    """

    at: dict
    Q: np.ndarray | None = None
    R: np.ndarray | None = None
    bryson: dict | None = None
    K: np.ndarray | None = None
    columns: tuple = ()
    accept_best_fit: bool = False
    starts: int = 4
    rate: float | None = None
    delay: int = 0
    rho_max: float = 0.99

    KEYS = ("at", "Q", "R", "bryson", "K", "columns", "accept_best_fit", "starts", "rate", "delay", "rho_max")

    @classmethod
    def parse(cls, t: Table, sig) -> "MatchSpec":
        t.only(cls.KEYS)
        nx, m = 2 * sig.n, sig.m
        accept = t.boolean("accept_best_fit", False)
        starts = t.integer("starts", 4, minimum=1, maximum=1000)
        rate = t.optional_number("rate", positive=True)
        delay = t.integer("delay", 0, minimum=0, maximum=1)
        rho_max = t.number("rho_max", 0.99, positive=True, maximum=1.0)
        Q = R = K = bryson = None
        if "K" in t:
            K = t.matrix("K", (m, nx), "inputs x states")
        elif "bryson" in t:
            b = t.table("bryson").only(("x_max", "u_max"))
            bryson = {"x_max": b.vector("x_max", nx, positive=True), "u_max": b.vector("u_max", m, positive=True)}
        elif "Q" in t and "R" in t:
            Q, R = t.weight("Q", nx, definite=False), t.weight("R", m, definite=True)
        else:
            t.fail_here("has no target (expected K, or Q and R, or bryson = { x_max, u_max })")
        at = t.table("at", {}).numbers([*sig.state, *sig.inputs], "state or input")
        columns = t.names("columns", sig.state, "state", list(sig.state))
        return cls(at, Q, R, bryson, K, columns, accept, starts, rate, delay, rho_max)

    def to_dict(self) -> dict:
        d = {
            "at": dict(self.at),
            "Q": self.Q,
            "R": self.R,
            "bryson": self.bryson,
            "K": self.K,
            "columns": list(self.columns),
            "accept_best_fit": self.accept_best_fit,
            "starts": self.starts,
            "rate": self.rate,
            "delay": self.delay,
            "rho_max": self.rho_max,
        }
        return _plain(d)


@dataclass(frozen=True, eq=False)
class AdaptiveSpec(_Spec):
    """``[adaptive]``: parameters estimated online (thesis eq 38-43), gains gamma > 0, bounds."""

    parameters: tuple
    gamma: tuple
    lower: tuple | None = None
    upper: tuple | None = None
    sign: float = -1.0  # -1: the Lyapunov sign of eq 42; +1: "reversed"

    @classmethod
    def parse(cls, t: Table, sig) -> "AdaptiveSpec":
        t.only(("parameters", "gamma", "lower", "upper", "sign"))
        sign = t.choice("sign", AdaptiveSign, "lyapunov")
        params = t.names("parameters", sig.parameters, "parameter")
        gamma = tuple(t.vector("gamma", len(params), positive=True))
        lower = tuple(t.vector("lower", len(params))) if "lower" in t else None
        upper = tuple(t.vector("upper", len(params))) if "upper" in t else None
        if lower is not None and upper is not None and any(lo > hi for lo, hi in zip(lower, upper)):
            t.fail("upper", "is below lower (expected lower <= upper for each parameter)")
        return cls(params, gamma, lower, upper, -1.0 if sign is AdaptiveSign.LYAPUNOV else 1.0)

    def to_dict(self) -> dict:
        d = {
            "parameters": list(self.parameters),
            "gamma": list(self.gamma),
            "lower": None if self.lower is None else list(self.lower),
            "upper": None if self.upper is None else list(self.upper),
            "sign": "lyapunov" if self.sign < 0 else "reversed",
        }
        return _plain(d)


@dataclass(frozen=True, eq=False)
class NavigationSpec(_Spec):
    """``[navigation]``: the outer loop of thesis chapter 4 (eq 64-75).

    Attributes
    ----------
    path : str
        One of :data:`PATH_KINDS`: ``figure8`` (eq 87), ``lemniscate`` (eq 124), ``circle`` or
        ``expr`` (with ``x``, ``y`` expressions of t).
    r, omega : float
        Path size [m] (> 0) and rate [rad/s] (> 0).
    k : tuple of 5 floats
        k1, k2, k3 > 0 and k4, k5 >= 0; k3 defaults to 2 sqrt(k2) (Kanayama's advice).
    law : NavigationLaw
    acceleration : NavigationAcceleration
    heading : str
        The heading coordinate or definition (default ``phi``).
    enabled : bool
        False runs the open-loop structure of Figure 14 (desired rates from the path only).
    """

    path: str
    r: float
    omega: float
    k: tuple
    law: NavigationLaw = NavigationLaw.LYAPUNOV
    acceleration: NavigationAcceleration = NavigationAcceleration.COMMANDED
    heading: str = "phi"
    x: str | None = None
    y: str | None = None
    enabled: bool = True

    KEYS = ("path", "r", "omega", "k1", "k2", "k3", "k4", "k5", "law", "acceleration", "heading", "x", "y", "enabled")

    @classmethod
    def from_table(cls, table, label: str = "navigation") -> "NavigationSpec":
        """Parse a ``[navigation]`` table (a spec is returned as it is)."""
        if isinstance(table, NavigationSpec):
            return table
        file, _, where = label.rpartition(": ")
        return cls.parse(Table(table, where or "navigation", file or "<design>"))

    @classmethod
    def parse(cls, t: Table) -> "NavigationSpec":
        t.only(cls.KEYS)
        k1, k2 = t.number("k1", 1.0, positive=True), t.number("k2", 0.1, positive=True)
        k3 = t.number("k3", 2 * math.sqrt(k2), positive=True)
        k4, k5 = t.number("k4", 0.0, nonnegative=True), t.number("k5", 0.0, nonnegative=True)
        law = t.choice("law", NavigationLaw, "lyapunov")
        acc = t.choice("acceleration", NavigationAcceleration, "commanded")
        path = t.string("path", "figure8")
        if path not in PATH_KINDS:
            t.fail("path", f"is {path!r} (expected one of {', '.join(PATH_KINDS)})")
        x = y = None
        if path == "expr":
            x, y = (t.expression(key, {"t": ca.SX.sym("t")}) for key in ("x", "y"))
        elif "x" in t or "y" in t:
            t.fail("x" if "x" in t else "y", 'is given but path is not "expr" (expected no x, y)')
        return cls(
            path=path,
            r=t.number("r", 10.0, positive=True),
            omega=t.number("omega", 0.5, positive=True),
            k=(k1, k2, k3, k4, k5),
            law=law,
            acceleration=acc,
            heading=t.string("heading", "phi"),
            x=None if x is None else str(x),
            y=None if y is None else str(y),
            enabled=t.boolean("enabled", True),
        )

    def check_model(self, t: Table, sig) -> None:
        """Names against the model: a planar position (X, Y) and a heading."""
        if len(sig.eliminated) != 2:
            t.fail_here(f"model {sig.name!r} has no planar position (expected two eliminated coordinates X, Y)")
        if self.heading not in _names(sig) or self.heading.endswith("_dot"):
            t.fail("heading", f"{self.heading!r} is not a coordinate or definition of model {sig.name!r}")

    def path_function(self) -> ca.Function:
        from usmc.synth.motion.trajectory import planar_path_function

        return planar_path_function(self.path, self.r, self.omega, self.x, self.y)

    def to_dict(self) -> dict:
        d = {"path": self.path, "r": self.r, "omega": self.omega}
        d.update({f"k{i + 1}": float(v) for i, v in enumerate(self.k)})
        d.update(law=self.law, acceleration=self.acceleration, heading=self.heading, x=self.x, y=self.y)
        d["enabled"] = self.enabled
        return _plain(d)


@dataclass(frozen=True, eq=False)
class AnglePathSpec(_Spec):
    """``[simulation] angle_path``: a sinusoidal angle path whose Table 14 figures are reported."""

    coordinate: str
    amplitude: float
    period: float

    def to_dict(self) -> dict:
        return {"coordinate": self.coordinate, "amplitude": self.amplitude, "period": self.period}


@dataclass(frozen=True, eq=False)
class SimulationSpec(_Spec):
    """``[simulation]``: the default simulation set-up.

    Attributes
    ----------
    t_end : float
        Horizon [s], 0 < t_end <= T_END_MAX and at most STEPS_MAX steps (default 10).
    rate : float or None
        Sample rate [Hz] of sampled control with zero-order hold (> 0); None is continuous.
    initial : dict
        Initial states and eliminated coordinates by name (others 0).
    window : (t0, t1) or None
        Time window of the position-error metrics, 0 <= t0 < t1 <= t_end.
    noise : dict
        Standard deviation (>= 0) of measurement noise per state (sampled control).
    seed : int
        Seed of the noise generator (>= 0).
    angle_path : AnglePathSpec or None
    """

    t_end: float = 10.0
    rate: float | None = None
    initial: dict = field(default_factory=dict)
    window: tuple | None = None
    noise: dict = field(default_factory=dict)
    seed: int = 0
    angle_path: AnglePathSpec | None = None

    KEYS = ("t_end", "rate", "initial", "window", "noise", "seed", "angle_path")

    @classmethod
    def parse(cls, t: Table, sig) -> "SimulationSpec":
        t.only(cls.KEYS)
        t_end = t.number("t_end", 10.0, positive=True)
        rate = t.optional_number("rate", positive=True)
        problem = horizon_problem(t_end, rate)
        if problem:
            t.fail("t_end", problem)
        seed = t.integer("seed", 0, minimum=0, maximum=2**63 - 1)
        window = None
        if "window" in t:
            w = t.vector("window", 2, minimum=0.0, maximum=t_end)
            if not w[0] < w[1]:
                t.fail("window", f"is [{w[0]:g}, {w[1]:g}] (expected t0 < t1 inside [0, t_end = {t_end:g}])")
            window = (float(w[0]), float(w[1]))
        angle = None
        if "angle_path" in t:
            a = t.table("angle_path").only(("coordinate", "amplitude", "period"))
            coordinate = a.string("coordinate")
            if coordinate not in sig.coordinates:
                every = ", ".join(sig.coordinates)
                a.fail("coordinate", f"{coordinate!r} is not a coordinate (expected one of {every})")
            angle = AnglePathSpec(coordinate, a.number("amplitude", positive=True), a.number("period", positive=True))
        initial = t.table("initial", {}).numbers([*sig.state, *sig.eliminated], "state or eliminated coordinate")
        noise = t.table("noise", {}).numbers(sig.state, "state", nonnegative=True)
        return cls(t_end, rate, initial, window, noise, seed, angle)

    def to_dict(self) -> dict:
        d = {
            "t_end": self.t_end,
            "rate": self.rate,
            "initial": dict(self.initial) or None,
            "window": None if self.window is None else list(self.window),
            "noise": dict(self.noise) or None,
            "seed": self.seed,
            "angle_path": None if self.angle_path is None else self.angle_path.to_dict(),
        }
        return _plain(d)


@dataclass(frozen=True, eq=False)
class ActuatorSpec(_Spec):
    """``[actuator]``: what the hardware takes from the law's torque (docs/export.md).

    ``type = "torque"``: the torque itself, saturated at ``limit`` (per input, > 0).
    ``type = "dc-motor"``: DC motors driven by a duty cycle D in [-1, 1] (thesis eq 110-113):
    ``speed``, per input, the motor's speed as an expression of the state (relative to the
    body it is fixed to); ``K_t``, ``K_b``, ``R_a``, ``V_s`` (> 0) default to the model's
    parameters of those names; ``duty`` is the :class:`DutyLaw`.
    ``type = "pwm"``: the DC motor's duty as a signed count n = round(counts D) of a PWM timer
    (``counts`` > 0, the count of D = 1), zero where |n| < ``dead_band`` (counts, >= 0).
    """

    speed: dict
    type: ActuatorType = ActuatorType.DC_MOTOR
    K_t: float | None = None
    K_b: float | None = None
    R_a: float | None = None
    V_s: float | None = None
    duty: DutyLaw = DutyLaw.MOTOR_INVERSE
    limit: dict | None = None
    counts: int | None = None
    dead_band: int = 0

    CONSTANTS = ("K_t", "K_b", "R_a", "V_s")

    @classmethod
    def parse(cls, t: Table, sig) -> "ActuatorSpec":
        kind = t.choice("type", ActuatorType, "dc-motor")
        if kind is ActuatorType.TORQUE:
            t.only(("type", "limit"))
            raw = t.raw("limit")
            if isinstance(raw, dict):
                lim_t = t.table("limit")
                limit = lim_t.numbers(sig.inputs, "input", positive=True)
                for inp in sig.inputs:
                    if inp not in limit:
                        lim_t.fail(inp, f"missing (expected one torque limit per input: {', '.join(sig.inputs)})")
            else:
                value = t.number("limit", positive=True)
                limit = {inp: value for inp in sig.inputs}
            return cls({}, kind, limit={inp: limit[inp] for inp in sig.inputs})
        pwm = kind is ActuatorType.PWM
        t.only(("type", "speed", "duty", *cls.CONSTANTS, *(("counts", "dead_band") if pwm else ())))
        duty = t.choice("duty", DutyLaw, "motor-inverse")
        consts = {k: t.optional_number(k, positive=True) for k in cls.CONSTANTS}
        missing = [k for k, v in consts.items() if v is None and k not in sig.parameters]
        if missing:
            t.fail_here(f"needs {', '.join(missing)} (expected as model parameters or keys of [actuator])")
        counts, dead_band = None, 0
        if pwm:
            counts = t.integer("counts", minimum=1, maximum=2**24)
            dead_band = t.integer("dead_band", 0, minimum=0, maximum=counts - 1)
        s = t.table("speed")
        s.keys_in(sig.inputs, "input")
        names = _names(sig)
        speed = {}
        for inp in sig.inputs:
            if inp not in s:
                s.fail(inp, f"missing (expected one motor speed expression per input: {', '.join(sig.inputs)})")
            speed[inp] = s.expression(inp, names)
        return cls(
            speed, kind, consts["K_t"], consts["K_b"], consts["R_a"], consts["V_s"], duty, None, counts, dead_band
        )

    @property
    def motors(self) -> bool:
        """True for DC motors (``dc-motor`` and ``pwm``): a back-emf the linearisation sees."""
        return self.type is not ActuatorType.TORQUE

    def to_dict(self) -> dict:
        if self.type is ActuatorType.TORQUE:
            return _plain({"type": self.type, "limit": dict(self.limit or {})})
        d: dict = {"type": self.type, "speed": dict(self.speed), "duty": self.duty}
        d.update({k: getattr(self, k) for k in self.CONSTANTS})
        if self.type is ActuatorType.PWM:
            d.update({"counts": self.counts, "dead_band": self.dead_band})
        return _plain(d)


@dataclass(frozen=True, eq=False)
class ExportSpec(_Spec):
    """``[export]``: ``precision = "double" | "single"`` of the exported C (docs/export.md)."""

    precision: Precision = Precision.DOUBLE

    @classmethod
    def parse(cls, t: Table) -> "ExportSpec":
        t.only(("precision",))
        return cls(t.choice("precision", Precision, "double"))

    def to_dict(self) -> dict:
        return _plain({"precision": self.precision})
