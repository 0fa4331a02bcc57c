"""Export the sampled controller step as embedded C and standalone Python.

One exporter per target (:mod:`usmc.synth.export.c`, :mod:`usmc.synth.export.python`) behind the
registry of :mod:`usmc.synth.export.common`; :func:`render_all` renders every registered target.
"""

from __future__ import annotations

from usmc import progress
from usmc.errors import ExportError
from usmc.synth.export.c import CExporter
from usmc.synth.export.common import EXPORTERS, Exporter, ExportInfo, export_info, register
from usmc.synth.export.hardware import hardware_step
from usmc.synth.export.python import PYTHON_OPERATIONS, PythonExporter
from usmc.synth.law.controller import build_controller, step_function

__all__ = [
    "EXPORTERS",
    "PYTHON_OPERATIONS",
    "CExporter",
    "ExportError",
    "ExportInfo",
    "Exporter",
    "PythonExporter",
    "export_info",
    "hardware_step",
    "register",
    "render_all",
]


def render_all(syn, dt: float | None = None, precision: str | None = None) -> dict[str, str]:
    """Every registered exporter's files for a synthesis result's step Function.

    The step runs at the rate the synthesis judged its sampled loop at (``syn.rate``): no export
    runs at a rate it was not judged at.  Its ``u`` is what the hardware takes, through the
    design's ``[actuator]`` (:func:`usmc.synth.export.hardware.hardware_step`).

    Parameters
    ----------
    syn : Synthesis
    dt : float, optional
        Sample time in s; must be 1 / ``syn.rate`` (the default).
    precision : str, optional
        ``"double"`` or ``"single"``; default the design's ``[export] precision``.

    Returns
    -------
    dict
        ``controller.c``, ``controller.h``, ``controller_main.c``, ``controller.py`` -> content, and
        ``update.h``, ``update.c``, ``update.py`` for a design with ``[estimation]``.
    """
    dt = judged_dt(syn, dt)
    precision = str(precision if precision is not None else syn.design.export.precision)
    progress.stage(f"generating the C and Python code of the controller step ({precision} precision)")
    controller = build_controller(syn)
    function = hardware_step(syn.design, step_function(syn, dt, controller=controller))
    info = export_info(syn, dt, controller=controller, precision=precision)
    files: dict[str, str] = {}
    for name, cls in EXPORTERS.items():
        rendered = cls(function, info).render()
        clash = sorted(set(files) & set(rendered))
        if clash:
            raise ExportError(f"exporter {name!r} renders {', '.join(clash)}, already rendered by another exporter")
        files.update(rendered)
    if getattr(syn.design, "estimation", None) is not None:
        from usmc.synth.export.update import render_update

        files.update(render_update(syn, dt))  # usmc_update: sensors to duty cycles
    return files


def judged_dt(syn, dt: float | None = None) -> float:
    """1 / ``syn.rate``, the sample time the synthesis was judged at; ``dt`` must agree with it."""
    if syn.rate is None:
        raise ExportError(f"design {syn.design.name!r}: the synthesis has no rate (expected a judged sample rate)")
    judged = 1.0 / float(syn.rate)
    if dt is not None and abs(float(dt) - judged) > 1e-12 * judged:
        raise ExportError(
            f"design {syn.design.name!r}: sample time {float(dt):g} s is not the {judged:g} s ({float(syn.rate):g} Hz) "
            "the loop was judged at (expected the synthesis of that rate)"
        )
    return judged
