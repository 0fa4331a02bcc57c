"""The time series and verdict of one closed-loop run."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class SimulationResult:
    """Time series and verdict of one closed-loop run.

    Attributes
    ----------
    t : (N,) array [s]
    x : (N, 2n) plant state (q, q_dot)
    qe : (N, ne) eliminated coordinates (X, Y)
    z : (N, nz) controller state (``z_names``)
    u : (N, m) inputs applied to the plant (torques after the motor model)
    duty : (N, m) duty cycles, or empty without a motor model
    V : (N,) 1/2 s^T M s of the USMC sliding vector (nan for baselines)
    energy : (N,) total energy T + V of the plant for free motion (no controller: no column V),
        or empty
    desired : (N, n) desired positions of every coordinate
    desired_rate : (N, n) desired rates (the navigation's commands for the tracked coordinates)
    path : (N, 2) desired planar position, or empty
    verdict : "ok" | "diverged" | "unstable" (the run's linearised loop is unstable, whatever
        its bounds did); t_diverged, reason
    """

    design: str
    controller: str
    t: np.ndarray
    x: np.ndarray
    qe: np.ndarray
    z: np.ndarray
    u: np.ndarray
    duty: np.ndarray
    V: np.ndarray
    desired: np.ndarray
    path: np.ndarray
    z_names: list
    state: list
    verdict: str
    t_diverged: float | None
    reason: str = ""
    metrics: dict = field(default_factory=dict)
    eliminated: list = field(default_factory=list)
    inputs: list = field(default_factory=list)
    desired_rate: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    energy: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def q(self) -> np.ndarray:
        """(N, n) coordinates: the first half of ``x``."""
        return self.x[:, : self.x.shape[1] // 2]

    @property
    def outcome(self) -> str:
        """The verdict with when and why the run ended: ``ok``, ``diverged at t = 1.234 s (why)``,
        ``unstable: why`` (a bounded run of a loop unstable at its rate has no time of divergence)."""
        if self.verdict == "ok":
            return "ok"
        if self.t_diverged is None:
            return f"{self.verdict}: {self.reason}" if self.reason else self.verdict
        return f"{self.verdict} at t = {self.t_diverged:.4g} s" + (f" ({self.reason})" if self.reason else "")

    def to_dict(self) -> dict:
        return {
            "design": self.design,
            "controller": self.controller,
            "verdict": self.verdict,
            "t_diverged": self.t_diverged,
            "reason": self.reason,
            "metrics": self.metrics,
        }

    def columns(self) -> dict:
        """Named columns of the time series (the CSV's, without ``t``).

        ``V`` (the sliding vector's Lyapunov function) for a controlled run, ``E`` (the plant's
        total energy) for free motion.
        """
        cols: dict = {}
        for j, name in enumerate(self.state):
            cols[name] = self.x[:, j]
        for j, name in enumerate(self.eliminated):
            cols[name] = self.qe[:, j]
        for j, name in enumerate(self.z_names):
            cols[name] = self.z[:, j]
        for j, name in enumerate(self.inputs):
            cols[name] = self.u[:, j]
        for j in range(self.duty.shape[1] if self.duty.ndim == 2 else 0):
            cols[f"duty_{self.inputs[j]}"] = self.duty[:, j]
        if self.energy.size:
            cols["E"] = self.energy
        else:
            cols["V"] = self.V
        for j, name in enumerate(self.state[: self.desired.shape[1]]):
            cols[f"{name}_d"] = self.desired[:, j]
        for j in range(self.path.shape[1] if self.path.ndim == 2 else 0):
            cols[("X_d", "Y_d")[j] if j < 2 else f"path{j}"] = self.path[:, j]
        return cols

    def to_csv(self) -> str:
        """The time series as CSV text (one row per sample, named columns)."""
        cols = {"t": self.t, **self.columns()}
        names = list(cols)
        rows = [",".join(names)]
        data = np.column_stack([cols[k] for k in names])
        rows += [",".join(f"{v:.10g}" for v in row) for row in data]
        return "\n".join(rows) + "\n"

    # Python API (usmc.synth.api): repr, notebook table, plot, data frame.
    def __repr__(self) -> str:
        from usmc.synth.api import simulation_repr

        return simulation_repr(self)

    def _repr_html_(self) -> str:
        from usmc.synth.api import simulation_html

        return simulation_html(self)

    def plot(self, units: dict | None = None):
        """Coordinates against their desired values and the inputs (a matplotlib Figure)."""
        from usmc.synth.api import simulation_plot

        return simulation_plot(self, units)

    def to_dataframe(self):
        """The time series as a pandas DataFrame indexed by t [s] (needs pandas)."""
        from usmc.synth.api import simulation_dataframe

        return simulation_dataframe(self)

    def position_error(self, path: np.ndarray | None = None) -> np.ndarray:
        """|(X, Y) - (X_d, Y_d)| over time (planar designs), against ``path`` (N, 2) when given,
        else the run's desired path (empty without one)."""
        path = self.path if path is None else path
        if path.size == 0:
            return np.zeros(0)
        xy = [self.eliminated.index(c) for c in ("X", "Y")] if {"X", "Y"} <= set(self.eliminated) else [0, 1]
        return np.hypot(*(self.qe[:, xy] - path).T)
