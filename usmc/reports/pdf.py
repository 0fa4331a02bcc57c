"""The PDF report of a Run: a Typst document compiled by the ``typst`` package.

:func:`source` fills the template (``template.typ``, package data) with the first page and
sections 1-5 made from :class:`~usmc.reports.data.ReportData` (what each shows:
docs/report.md).  Typst numbers the sections, writes the outline as PDF bookmarks, breaks
tables across pages with their header repeated, and embeds its own fonts (system fonts are
ignored, so the PDF does not depend on the machine).  The document has no date: the same Run
gives the same bytes.  Figures are SVG files (:mod:`usmc.reports.render`).  Every file goes
through :mod:`usmc.writing`.
"""

from __future__ import annotations

import json
import tempfile
from importlib.resources import files as package_files
from pathlib import Path

from usmc.errors import InputError
from usmc.reports.data import appendix_path, report_data
from usmc.reports.document import linearisation_section, model_section, synthesis_section, verification_section
from usmc.reports.markup import esc, string
from usmc.reports.render import Figures
from usmc.reports.simulation import comparison_table, simulation_section
from usmc.reports.summary import title_page

__all__ = ["appendix_path", "comparison_table", "compile_pdf", "files_of", "report", "report_files", "source"]

FIGURES = "figures"


def template() -> str:
    """The Typst template (package data)."""
    return package_files("usmc.reports").joinpath("template.typ").read_text(encoding="utf-8")


def source(data, figs: Figures) -> str:
    """The report's Typst source; its figures are added to ``figs``."""
    title = f"usmc report: {data.design}"
    body = [
        title_page(data),
        model_section(data),
        verification_section(data, figs),
        linearisation_section(data),
        synthesis_section(data, figs),
        simulation_section(data, figs),
    ]
    head = (
        f"#show: report.with(title: {string(title)}, subject: {string('model ' + data.model)}, "
        f"footer: [{esc(f'usmc report: {data.design} (model {data.model})')}])\n\n"
    )
    return template() + "\n" + head + "".join(body)


def compile_pdf(typ: str, figure_files: dict[str, bytes]) -> bytes:
    """Compile Typst source whose images are ``figures/<name>`` to PDF bytes (nothing kept).

    Raises
    ------
    RuntimeError
        When Typst refuses the document (a defect of the report, not of the input).
    """
    import typst

    with tempfile.TemporaryDirectory(prefix="usmc-report-") as tmp:
        root = Path(tmp)
        (root / FIGURES).mkdir()
        for name, body in figure_files.items():
            (root / FIGURES / name).write_bytes(body)
        (root / "report.typ").write_text(typ, encoding="utf-8")
        try:
            return typst.compile(str(root / "report.typ"), root=str(root), ignore_system_fonts=True, font_paths=[])
        except Exception as err:  # typst's own error type: the message names the line
            raise RuntimeError(f"the report's Typst source did not compile: {err}") from None


def files_of(data, pdf_name: str = "report.pdf", with_source: bool = False, use_cache: bool = True) -> dict:
    """The report as files by relative name: the PDF, the dynamics.json appendix and, with
    ``with_source``, ``NAME.typ`` and the SVG figures it includes (``NAME.figures/``)."""
    figs = Figures(FIGURES, use_cache)
    typ = source(data, figs)
    out: dict = {pdf_name: compile_pdf(typ, figs.files)}
    out[data.appendix_name or appendix_path(pdf_name).name] = json.dumps(data.appendix, indent=1) + "\n"
    if with_source:
        stem = Path(pdf_name).stem
        folder = f"{stem}.figures"
        out[f"{stem}.typ"] = typ.replace(f'image("{FIGURES}/', f'image("{folder}/')
        out.update({f"{folder}/{name}": body for name, body in figs.files.items()})
    return out


def report_files(run, pdf_name: str = "report.pdf", with_source: bool = False) -> dict:
    """The report of a Run as files (see :func:`files_of`); nothing is written."""
    return files_of(report_data(run, pdf_name), pdf_name, with_source)


def report(run, out, with_source: bool = False) -> Path:
    """``usmc report DESIGN --out FILE.pdf``: write the PDF of a Run and its dynamics.json beside it
    (and, with ``with_source``, FILE.typ and the folder FILE.figures of its figures); the PDF's path.

    Each file is written atomically (:mod:`usmc.writing`): on any error nothing is half-written.
    """
    from usmc.writing import write_files

    out = Path(out)
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"{out}: folder {folder} does not exist")
    made = report_files(run, out.name, with_source)
    figures = [name for name in made if "/" in name]
    if figures:
        (folder / figures[0].split("/")[0]).mkdir(exist_ok=True)
    write_files({folder / name: body for name, body in made.items()})
    return out
