"""The single-precision controller in the closed loop, against the double one (docs/export.md).

:func:`precision_comparison` runs a sampled design twice with the same plant, the same
integrator (CVODES from sample to sample, the sampled runner's reference) and the same
held-input map, once with the exported double step and once with the exported
single-precision C compiled into a shared library (``cc -O2``, :data:`usmc.synth.export.cortex.COMMON_FLAGS`)
and called each sample through :mod:`ctypes`.  Both steps output what the hardware takes
(:func:`usmc.synth.export.hardware.hardware_step`); the plant holds
:meth:`usmc.synth.design.actuator.Actuator.held` of it.  Reported: the largest difference of
that command between the single step and the double step at the single run's states, the two
verdicts, and the change of the tracking metrics (the mean position error per lap, the rms
errors of the tracked coordinates).
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from usmc.errors import DesignError, ExportError
from usmc.models.integrator import cvodes
from usmc.synth.export.cortex import COMMON_FLAGS
from usmc.synth.export.hardware import hardware_step
from usmc.synth.law.controller import step_function
from usmc.synth.sim.result import SimulationResult
from usmc.synth.sim.runner import compiled_loop, held_loop
from usmc.synth.sim.setup import finish, prepare


@dataclass(frozen=True)
class PrecisionComparison:
    """The runs of :func:`precision_comparison` and what changed.

    Attributes
    ----------
    double, single : SimulationResult
    max_input_difference : float
        max over the single run's samples and inputs of |u_single - u_double| (command units).
    command_unit : str
    metric_changes : dict
        Relative change (single / double - 1) of each compared metric, by name.
    """

    double: SimulationResult
    single: SimulationResult
    max_input_difference: float
    command_unit: str
    metric_changes: dict

    def to_dict(self) -> dict:
        return {
            "verdict_double": self.double.verdict,
            "verdict_single": self.single.verdict,
            "max_input_difference": self.max_input_difference,
            "command_unit": self.command_unit,
            "metric_changes": dict(self.metric_changes),
        }


class SingleStep:
    """The exported single-precision ``usmc_step`` compiled for the host and called through ctypes."""

    def __init__(self, files: dict[str, str], sizes: tuple[int, int, int, int, int]):
        cc = shutil.which("cc")
        if cc is None:
            raise ExportError("cc not found (expected a host C compiler for the single-precision controller)")
        self._tmp = tempfile.TemporaryDirectory(prefix="usmc-single-")
        work = Path(self._tmp.name)
        for name in ("controller.c", "controller.h"):
            (work / name).write_text(files[name])
        lib = work / "controller.so"
        cmd = [cc, "-O2", "-shared", "-fPIC", *COMMON_FLAGS, "controller.c", "-lm", "-o", str(lib)]
        done = subprocess.run(cmd, cwd=work, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise ExportError(f"the single-precision controller did not compile ({done.stderr.strip()[:200]})")
        self.lib = ctypes.CDLL(str(lib))
        self.lib.usmc_step.restype = ctypes.c_int
        self.nx, self.nqe, self.nz, self.np, self.nu = sizes
        F = ctypes.c_float
        self._buf = [(F * max(k, 1))() for k in (self.nx, self.nqe, self.nz, self.np, self.nu, self.nz)]

    def __call__(self, t, x, qe, z, p) -> tuple[np.ndarray, np.ndarray, int]:
        bx, bqe, bz, bp, bu, bzo = self._buf
        for buf, values in ((bx, x), (bqe, qe), (bz, z), (bp, p)):
            for i, v in enumerate(values):
                buf[i] = float(v)
        status = self.lib.usmc_step(ctypes.c_float(float(t)), bx, bqe, bz, bp, bu, bzo)
        return np.array(bu[: self.nu], float), np.array(bzo[: self.nz], float), int(status)


def _run(setup, F, step, act) -> tuple[SimulationResult, list[np.ndarray], list[np.ndarray]]:
    """The sampled loop with ``step(t, x, qe, z, p) -> (command, z_next, status)``, the command
    held through the actuator map; also the controller's inputs at each sample."""
    states: list[np.ndarray] = []

    def held(t, xm, qe, z, p):
        cmd, z_next, status = step(t, xm, qe, z, p)
        return (np.array(act.held(cmd)).ravel() if act is not None else cmd), z_next, status

    T, W, holds, verdict, t_div, reason = held_loop(
        setup, F, held, lambda t, x, qe, z: states.append(np.r_[t, x, qe, z])
    )
    return finish(setup, T, W, holds, verdict, t_div, reason), states, list(holds)


def tracking_metrics(res: SimulationResult) -> dict[str, float]:
    """The compared metrics: mean position error per lap (``lap_k``), rms errors (``rms_error_<coordinate>``)."""
    m = res.metrics
    out: dict[str, float] = {}
    pos = m.get("position_error") if isinstance(m.get("position_error"), dict) else None
    if pos:
        out.update({f"lap_{k + 1}": float(v) for k, v in enumerate(pos.get("laps", []))})
        out["mean_position_error"] = float(pos["mean"])
    for key, value in m.items():
        if isinstance(value, dict) and "rms" in value and key != "position_error":
            out[f"{key}_rms"] = float(value["rms"])
    for coordinate, value in (m.get("rms_error") or {}).items():
        out[f"rms_error_{coordinate}"] = float(value)
    return out


def precision_comparison(
    design,
    synthesis=None,
    t_end: float | None = None,
    initial: dict | None = None,
    rate: float | None = None,
    window: tuple | None = None,
) -> PrecisionComparison:
    """Run ``design`` with the double and the single-precision controller (module docstring).

    ``t_end``, ``initial``, ``rate``, ``window`` as :func:`usmc.synth.sim.runner.simulate`'s.
    """
    from usmc.synth.export import render_all

    syn = synthesis
    if syn is None:
        from usmc.synth.pipeline import synthesize

        syn = synthesize(design)
    setup = prepare(design, "usmc", t_end=t_end, synthesis=syn, initial=initial, rate=rate, window=window)
    if setup.rate is None:
        raise DesignError(f"design {design.name!r}: has no sample rate (expected a sampled design)")
    model = setup.model
    sizes = (2 * model.n, len(model.eliminated), len(setup.ctrl.z_names), len(model.parameters), model.m)
    single = SingleStep(render_all(syn, setup.dt, precision="single"), sizes)  # refuses an unjudged rate
    double_fn = hardware_step(design, step_function(syn, setup.dt, controller=setup.ctrl))

    def double(t, x, qe, z, p):
        out = double_fn(t=t, x=x, qe=qe, z=z, p=p)
        return out["u"].full().ravel(), out["z_next"].full().ravel(), int(out["status"])

    F = cvodes("zoh", compiled_loop(setup).dae, [setup.dt])
    act = setup.act_ctrl
    res_d, _, _ = _run(setup, F, double, act)
    res_s, states, _ = _run(setup, F, single, act)
    nx, nqe = sizes[0], sizes[1]
    worst = 0.0
    for row in states:
        t, x, qe, z = row[0], row[1 : 1 + nx], row[1 + nx : 1 + nx + nqe], row[1 + nx + nqe :]
        us = single(t, x, qe, z, setup.p_ctrl)[0]
        ud = double(t, x, qe, z, setup.p_ctrl)[0]
        worst = max(worst, float(np.max(np.abs(us - ud))))
    md, ms = tracking_metrics(res_d), tracking_metrics(res_s)
    changes = {k: (ms[k] / md[k] - 1.0 if md[k] else math.inf) for k in md if k in ms}
    unit = {"torque": "N m", "dc-motor": "1", "pwm": "counts"}[
        str(design.actuator.type) if design.actuator else "torque"
    ]
    return PrecisionComparison(res_d, res_s, worst, unit, changes)
