"""``[estimation]``: the estimators of the exported sensor-to-duty loop (thesis chapter 5).

The lean coordinate is estimated by a complementary filter of a rate gyro and an accelerometer
(thesis eq 118), the wheel coordinates by a linear discrete observer on quantised encoder counts
(thesis Appendix C), and the eliminated coordinates (X, Y) by dead reckoning through the model's
rolling constraints.  See docs/design-file.md for the keys; :mod:`usmc.synth.estimate` builds the
estimators from this spec.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from usmc.synth.design.spec import _plain, _Spec
from usmc.synth.design.validate import Table

#: eq 118's weight of the integrated gyro, used when neither ``a`` nor ``tau`` is given.
A_EQ118 = 0.998


@dataclass(frozen=True, eq=False)
class SensorNoiseSpec(_Spec):
    """``[estimation.noise]``: the simulated sensors' imperfections (seeded).

    ``gyro`` [rad/s] and ``accel`` [m/s^2] are white-noise standard deviations per sample,
    ``gyro_bias`` [rad/s] a constant gyro offset; ``seed`` seeds the generator.
    """

    gyro: float = 0.0
    gyro_bias: float = 0.0
    accel: float = 0.0
    seed: int = 0

    KEYS = ("gyro", "gyro_bias", "accel", "seed")

    @classmethod
    def parse(cls, t: Table) -> "SensorNoiseSpec":
        t.only(cls.KEYS)
        return cls(
            gyro=t.number("gyro", 0.0, nonnegative=True),
            gyro_bias=t.number("gyro_bias", 0.0),
            accel=t.number("accel", 0.0, nonnegative=True),
            seed=t.integer("seed", 0, minimum=0, maximum=2**63 - 1),
        )

    def to_dict(self) -> dict:
        return {"gyro": self.gyro, "gyro_bias": self.gyro_bias, "accel": self.accel, "seed": self.seed}


@dataclass(frozen=True, eq=False)
class EstimationSpec(_Spec):
    """``[estimation]``: lean filter, encoder observer, dead reckoning, simulated sensor noise.

    Attributes
    ----------
    lean : str
        The coordinate of the complementary filter (its rate is the gyro reading).
    a, tau : float or None
        eq 118's weight a (0 < a < 1) or a time constant tau [s] (a = tau / (tau + dt)); at most
        one is given, neither means a = 0.998 (eq 118).
    encoders : tuple of str
        Coordinates measured by one encoder each.
    relative_to : str or None
        The lean coordinate when the encoders are fixed to the leaning body: an encoder then
        reads ``coordinate - relative_to`` (a motor encoder turns with the body).
    counts_per_rev, gear_ratio : float
        Encoder counts per motor revolution and motor revolutions per wheel revolution; one
        count is 2 pi / (counts_per_rev gear_ratio) rad of the wheel.
    poles : tuple of 2 floats or None
        Poles of the observer's error dynamics, each in [0, 1).
    acceleration_noise : float or None
        Standard deviation [rad/s^2] of the wheel's acceleration as white noise held over a
        sample: the process noise of a steady-state Kalman gain (used when ``poles`` is absent).
    count_noise : float or None
        Standard deviation [counts] of the reading (default the quantisation's 1/sqrt(12)).
    height : float
        Distance [m] of the accelerometer from the lean's pivot along the body (sensor model).
    forward : str or None
        The pivot's travel [m] as an expression of the coordinates (sensor model: its second
        derivative is the body's own acceleration seen by the accelerometer).
    noise : SensorNoiseSpec
    """

    lean: str
    encoders: tuple
    counts_per_rev: float
    gear_ratio: float = 1.0
    a: float | None = None
    tau: float | None = None
    relative_to: str | None = None
    poles: tuple | None = None
    acceleration_noise: float | None = None
    count_noise: float | None = None
    height: float = 0.0
    forward: str | None = None
    noise: SensorNoiseSpec = field(default_factory=SensorNoiseSpec)

    KEYS = (
        "lean",
        "a",
        "tau",
        "encoders",
        "relative_to",
        "counts_per_rev",
        "gear_ratio",
        "poles",
        "acceleration_noise",
        "count_noise",
        "height",
        "forward",
        "noise",
    )

    @classmethod
    def parse(cls, t: Table, sig) -> "EstimationSpec":
        t.only(cls.KEYS)
        coords = list(sig.coordinates)
        lean = t.string("lean")
        if lean not in coords:
            t.fail("lean", f"{t._owner()} has no coordinate {lean!r} (expected one of: {', '.join(coords)})")
        if "a" in t and "tau" in t:
            t.fail("tau", "is given with a (expected a or tau, not both)")
        a = t.optional_number("a", positive=True)
        if a is not None and not a < 1.0:
            t.fail("a", f"is {a:g} (expected 0 < a < 1)")
        tau = t.optional_number("tau", positive=True)
        encoders = t.names("encoders", coords, "coordinate")
        if lean in encoders:
            t.fail("encoders", f"names the lean coordinate {lean!r} (expected it estimated by the filter only)")
        missing = [c for c in coords if c != lean and c not in encoders]
        if missing:
            t.fail("encoders", f"leaves {', '.join(missing)} unmeasured (expected every coordinate but the lean)")
        relative_to = None
        if "relative_to" in t:
            relative_to = t.string("relative_to")
            if relative_to != lean:
                t.fail("relative_to", f"is {relative_to!r} (expected the lean coordinate {lean!r}, or no key)")
        poles = acc = None
        if "poles" in t:
            poles = tuple(float(v) for v in t.vector("poles", 2, minimum=0.0))
            if any(not v < 1.0 for v in poles):
                t.fail("poles", f"are {list(poles)} (expected each in [0, 1))")
            if "acceleration_noise" in t:
                t.fail("acceleration_noise", "is given with poles (expected poles or noise levels, not both)")
        elif "acceleration_noise" in t:
            acc = t.number("acceleration_noise", positive=True)
        else:
            t.fail_here("has no observer (expected poles = [p1, p2] or acceleration_noise for a Kalman gain)")
        forward = None
        if "forward" in t:
            forward = str(t.expression("forward", sig.symbols.names()))
        return cls(
            lean=lean,
            encoders=encoders,
            counts_per_rev=t.number("counts_per_rev", positive=True),
            gear_ratio=t.number("gear_ratio", 1.0, positive=True),
            a=a,
            tau=tau,
            relative_to=relative_to,
            poles=poles,
            acceleration_noise=acc,
            count_noise=t.optional_number("count_noise", positive=True),
            height=t.number("height", 0.0),
            forward=forward,
            noise=SensorNoiseSpec.parse(t.table("noise", {})),
        )

    def weight(self, dt: float) -> float:
        """eq 118's a at sample time dt: given, tau / (tau + dt), or 0.998."""
        if self.a is not None:
            return float(self.a)
        if self.tau is not None:
            return float(self.tau / (self.tau + dt))
        return A_EQ118

    @property
    def count(self) -> float:
        """One encoder count in rad of the wheel: 2 pi / (counts_per_rev gear_ratio)."""
        import math

        return 2.0 * math.pi / (self.counts_per_rev * self.gear_ratio)

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.KEYS if k not in ("encoders", "poles", "noise")}
        d["encoders"] = list(self.encoders)
        d["poles"] = None if self.poles is None else list(self.poles)
        d["noise"] = self.noise.to_dict()
        return _plain(d)
