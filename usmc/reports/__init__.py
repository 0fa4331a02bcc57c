"""PDF reports of a :class:`~usmc.synth.run.Run`: they render it and compute nothing of their own.

>>> from usmc.synth.run import run                     # doctest: +SKIP
>>> from usmc.reports import report
>>> report(run("segbot"), "segbot.pdf")                # A4, atomic; dynamics.json beside it

The modules, from the Run's data to the PDF, are listed in docs/architecture.md.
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
