"""Export the sampled controller step as embedded C and standalone Python.

One exporter per target (:mod:`usmc.synth.export.c`, :mod:`usmc.synth.export.python`) behind the
registry of :mod:`usmc.synth.export.common`; :func:`render_all` renders every registered target.
"""

from __future__ import annotations

from usmc import progress
from usmc.errors import ExportError
from usmc.synth.export.c import CExporter
from usmc.synth.export.common import EXPORTERS, Exporter, ExportInfo, export_info, register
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
    "register",
    "render_all",
]


def render_all(syn, dt: float = 0.01) -> dict[str, str]:
    """Every registered exporter's files for a synthesis result's step Function.

    Parameters
    ----------
    syn : SynthesisResult
    dt : float
        Sample time in s.

    Returns
    -------
    dict
        ``controller.c``, ``controller.h``, ``controller_main.c``, ``controller.py`` -> content, and
        ``update.h``, ``update.c``, ``update.py`` for a design with ``[estimation]``.
    """
    progress.stage("generating the C and Python code of the controller step")
    controller = build_controller(syn)
    function = step_function(syn, dt, controller=controller)
    info = export_info(syn, dt, controller=controller)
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
