"""PDF reports of a :class:`~usmc.synth.run.Run`: they render it and compute nothing of their own.

>>> from usmc.synth.run import run                     # doctest: +SKIP
>>> from usmc.reports import report
>>> report(run("segbot"), "segbot.pdf")                # A4, atomic; dynamics.json beside it

Modules: :mod:`~usmc.reports.data` (the Run as plain report data),
:mod:`~usmc.reports.dynamics` (readable M, C, G, B, cached per model; the dynamics.json
appendix), :mod:`~usmc.reports.expressions` (SX -> sympy, bounded simplification),
:mod:`~usmc.reports.latex` (names and mathtext), :mod:`~usmc.reports.formatting` (numbers),
:mod:`~usmc.reports.figures` (plots that take an ``ax``), :mod:`~usmc.reports.layout`
(blocks flowed onto pages), :mod:`~usmc.reports.canvas` (pages as PDF content),
:mod:`~usmc.reports.plot` (axes drawn on a page), :mod:`~usmc.reports.typeset` (strings as
mathtext parses), :mod:`~usmc.reports.pdfwriter` (the PDF file), :mod:`~usmc.reports.pdf`
(the report).
"""

__all__ = ["ReportData", "collect", "render_pages", "report", "write_pdf"]


def __getattr__(name):
    if name in ("ReportData", "collect"):
        from usmc.reports import data

        return getattr(data, name)
    if name in ("render_pages", "report", "write_pdf"):
        from usmc.reports import pdf

        return getattr(pdf, name)
    raise AttributeError(name)
