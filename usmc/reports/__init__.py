"""PDF reports of a design: collect plain data once, then lay out and write the PDF.

>>> from usmc.reports import collect, write_pdf      # doctest: +SKIP
>>> data = collect("segbot")                          # verify, audit, synthesize, simulate
>>> write_pdf(data, "segbot.pdf")                     # A4, atomic

:func:`report` does both (``usmc report DESIGN --out FILE.pdf``).  Modules:
:mod:`~usmc.reports.data` (collection), :mod:`~usmc.reports.expressions` (SX -> sympy,
guarded simplification), :mod:`~usmc.reports.latex` (names and mathtext),
:mod:`~usmc.reports.formatting` (numbers), :mod:`~usmc.reports.figures` (plots that take an
``ax``), :mod:`~usmc.reports.layout` (pages), :mod:`~usmc.reports.pdf` (the report).
"""

from usmc.reports.data import ReportData, collect
from usmc.reports.pdf import render_pages, report, write_pdf

__all__ = ["ReportData", "collect", "render_pages", "report", "write_pdf"]
