"""PDF reports of a :class:`~usmc.synth.run.Run`: they render it and compute nothing of their own.

>>> from usmc.synth.run import run                     # doctest: +SKIP
>>> from usmc.reports import report
>>> report(run("segbot"), "segbot.pdf")                # A4, atomic; dynamics.json beside it

The modules, from the Run's data to the PDF, are listed in docs/architecture.md.
"""

from usmc.reports.data import ReportData, collect
from usmc.reports.pdf import report, report_files

__all__ = ["ReportData", "collect", "report", "report_files"]
