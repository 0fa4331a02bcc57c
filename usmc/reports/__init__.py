"""PDF reports of a :class:`~usmc.synth.run.Run`: they render it and compute nothing of their own.

>>> from usmc.synth.run import run                     # doctest: +SKIP
>>> from usmc.reports import report
>>> report(run("segbot"), "segbot.pdf")                # A4, atomic; dynamics.json beside it

Modules: :mod:`~usmc.reports.data` (the Run as plain report data),
:mod:`~usmc.reports.dynamics` (readable M, C, G, B, cached per model; the dynamics.json
appendix), :mod:`~usmc.models.symbolic` (SX -> sympy, bounded simplification),
:mod:`~usmc.reports.typstmath` (names and expressions as Typst math),
:mod:`~usmc.reports.formatting` (numbers), :mod:`~usmc.reports.markup` (Typst markup),
:mod:`~usmc.reports.figures` (plots that take an ``ax``), :mod:`~usmc.reports.render`
(figures as cached SVG), :mod:`~usmc.reports.summary`, :mod:`~usmc.reports.document` and
:mod:`~usmc.reports.simulation` (the sections), :mod:`~usmc.reports.pdf` (the Typst document
compiled to PDF); ``template.typ`` is the Typst template.
"""

__all__ = ["ReportData", "collect", "report", "report_files"]


def __getattr__(name):
    if name in ("ReportData", "collect"):
        from usmc.reports import data

        return getattr(data, name)
    if name in ("report", "report_files"):
        from usmc.reports import pdf

        return getattr(pdf, name)
    raise AttributeError(name)
