"""The PDF report of a Run: pages from :class:`~usmc.reports.data.ReportData`, written atomically.

:func:`render_pages` lays out the report (A4 portrait, :mod:`usmc.reports.layout`):

1. first page: what was designed, the verdicts (model verified? controllable? closed loop
   stable? stable at the rate? tracks?), key numbers with units, warnings, a contents list
   with page numbers, and where equation numbers and file formats can be looked up;
2. model: coordinates, inputs, rolling constraints, parameters with units, and M, C, G, B
   (Cd) typeset from the simplified expressions, C q_dot grouped by products of rates, and a
   table of any entry too long to print (all are in the dynamics.json appendix);
3. verification: every check with value, tolerance and result, and a chart (the figures of
   ``usmc verify``);
4. linearisation and controllability: A, B, ranks, spanning Lie brackets, verdict;
5. synthesis: the underactuation solve, Lambda, Kd, eig sym(Kd), K_lqr, K_linearized,
   residual, closed-loop eigenvalues (table and complex plane);
6. simulation: tracking errors (planar position and heading against the path, tracked
   coordinates) of the USMC law and every baseline, the coordinates against their commands,
   the inputs (the initial transient clipped, with a note), V(t), the XY paths, the comparison
   of controllers, and the results of a parameter sweep when the Run has one.

:func:`write_pdf` writes the pages (:mod:`usmc.reports.pdfwriter`, no plotting library) to a
temporary file beside the target and renames it, so a failure leaves no half-written PDF; the
PDF has no creation date, so the same Run gives the same bytes.  Numbers are formatted by
:mod:`usmc.reports.formatting` (gains to 4 significant digits) as plain text, so that they can
be found in the PDF's text.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from usmc.errors import InputError
from usmc.reports import figures
from usmc.reports.data import appendix_path, report_data
from usmc.reports.formatting import complex_number, number, scientific
from usmc.reports.layout import SMALL, Column, Document
from usmc.reports.matrix import typeset_matrix
from usmc.reports.simulation import comparison_table, simulation_section
from usmc.reports.summary import summary_lines, title_page
from usmc.reports.text import FAIL, PASS, pretty_unit
from usmc.reports.text import math_list as _math_list
from usmc.reports.text import matrix_rows as _matrix_rows
from usmc.reports.text import tex as _tex
from usmc.reports.text import unit as _unit
from usmc.reports.typeset import typesetting

__all__ = [
    "appendix_path",
    "comparison_table",
    "files_of",
    "pretty_unit",
    "render_pages",
    "report",
    "report_files",
    "summary_lines",
    "write_pdf",
]


def _point_text(data) -> str:
    point = data.linear.operating_point
    if not point:
        return "at rest: every coordinate, rate and input 0"
    named = ", ".join(f"${_tex(data, k)}$ = {number(v)}" for k, v in point.items())
    return f"at {named} (other states and inputs 0)"


def _model(doc, data):
    doc.new_page()
    doc.heading("1  Model")
    doc.paragraph(
        f"Model '{data.model}': {data.model_description}."
        + (f" Reference: {data.model_reference}." if data.model_reference else "")
    )
    doc.math(
        [
            f"q = ({', '.join(_tex(data, c) for c in data.coordinates)}),\\quad "
            f"u = ({', '.join(_tex(data, u) for u in data.inputs)})"
        ]
    )
    units = ", ".join(f"{c} in {_unit(data, c)}" for c in data.coordinates)
    iunits = ", ".join(f"{u} in {_unit(data, u)}" for u in data.inputs)
    doc.paragraph(f"Coordinates: {units}; inputs: {iunits}.", SMALL, color="0.3")
    if data.definitions:
        doc.paragraph("Holonomic substitutions (expanded everywhere; written back as their symbol below):")
        doc.math([f"{eq.lhs} = {eq.rhs.latex or eq.rhs.text}" for eq in data.definitions])
    if data.eliminated:
        doc.paragraph(
            f"Eliminated by rolling constraints (reconstructed by integrating their rates): "
            f"{_math_list(data, data.eliminated)}."
        )
        doc.math([f"{eq.lhs} = {eq.rhs.latex or eq.rhs.text}" for eq in data.constraints])
    doc.heading("Parameters", 2)
    has_ctrl = any(p.controller_value is not None for p in data.parameters)
    cols = [Column("name"), Column("symbol", "c"), Column("value", "r"), Column("unit")]
    if has_ctrl:
        cols.append(Column("controller believes", "r"))
    rows = []
    for p in data.parameters:
        row = [p.name, f"${p.latex}$", number(p.value, 6), pretty_unit(p.unit) or "-"]
        if has_ctrl:
            row.append(number(p.controller_value, 6) if p.controller_value is not None else "same")
        rows.append(row)
    doc.table(cols, rows)
    doc.heading("Equations of motion", 2)
    cd = r" + C_{d}\,\dot{q}" if "Cd" in data.matrices else ""
    doc.math([r"M(q)\,\ddot{q} + C(q,\dot{q})\,\dot{q} + G(q)" + cd + r" = B(q)\,u"])
    choice = {
        "christoffel": "C from the Christoffel symbols of the first kind, so M_dot - 2C is skew-symmetric.",
        "christoffel+skew": "C = C_Christoffel + S, S skew-symmetric and linear in q_dot with S q_dot the "
        "residual Coriolis vector of the eliminated constraints; M_dot - 2C is skew.",
        "non-skew": "the residual Coriolis vector is not power-neutral: no skew-symmetric C exists; "
        "C reproduces the equations only.",
    }.get(data.c_choice, data.c_choice)
    doc.paragraph(
        f"Choice of C: {choice} Parameters are kept symbolic; entries are simplified with sympy "
        "(expand, trigsimp, factor, grouped by rates and trig terms).",
        SMALL,
        color="0.3",
    )
    appendix = data.appendix_name or "the dynamics.json appendix"
    for key, title in (("M", "M"), ("C", "C"), ("G", "G"), ("B", "B"), ("Cd", "C_{d}")):
        if key in data.matrices:
            mat = data.matrices[key]
            typeset_matrix(doc, title, mat.entries, symmetric=mat.symmetric, appendix=appendix)
        if key == "C" and data.coriolis is not None:
            doc.paragraph(
                "The Coriolis and centrifugal vector, grouped by products of rates (the same for every "
                "admissible choice of C):",
                SMALL,
                color="0.3",
            )
            typeset_matrix(doc, r"C\,\dot{q}", data.coriolis.entries, appendix=appendix)
    doc.paragraph(
        f"Every entry above, in plain sympy syntax and in LaTeX, is in {appendix} next to this PDF.",
        SMALL,
        color="0.3",
    )


def _verification(doc, data):
    doc.heading("2  Verification")
    doc.paragraph(
        "Numerical checks of the derived dynamics at seeded random states (usmc.models.verify); each "
        f"value is compared with its tolerance. `{data.verify_command}` prints the same figures."
    )

    def color(i, j, text):
        if j == 3:
            return PASS if text == "pass" else FAIL
        return None

    rows = [
        [c.name, scientific(c.value), scientific(c.tolerance), "pass" if c.passed else "FAIL", c.detail]
        for c in data.checks
    ]
    doc.table(
        [
            Column("check"),
            Column("value", "r"),
            Column("tolerance", "r"),
            Column("result", "c"),
            Column("what is measured", wrap=3.0),
        ],
        rows,
        size=8.5,
        highlight=color,
    )
    doc.figure(
        2.6,
        lambda axes: figures.plot_checks(data.checks, axes[0]),
        caption="Value of each check (bar) against its tolerance (tick); mass_matrix_pd must exceed "
        "its tolerance, the others must not.",
    )
    doc.paragraph(summary_lines(data)[3], weight="bold", color=PASS if data.all_checks_passed else FAIL)


def _linearisation(doc, data):
    lin = data.linear
    doc.heading("3  Linearisation and controllability")
    kind = (
        "an equilibrium"
        if lin.acceleration_residual < 1e-9
        else f"not an equilibrium (max |q_ddot| = {scientific(lin.acceleration_residual)})"
    )
    doc.paragraph(f"x_dot = A (x - x*) + B (u - u*) {_point_text(data)}; the point is {kind}.")
    labels = [f"${_tex(data, s)}$" for s in lin.state]
    doc.table(
        [Column("A")] + [Column(l, "r") for l in labels],
        _matrix_rows(lin.A, labels),
        size=8.5,
        caption="A = df/dx (rows: state rates, columns: states)",
    )
    doc.table(
        [Column("B")] + [Column(f"${_tex(data, u)}$", "r") for u in lin.inputs],
        _matrix_rows(lin.B, labels),
        size=8.5,
        caption="B = df/du",
    )
    eig = ", ".join(
        complex_number(z.real, z.imag) for z in sorted(lin.open_loop_eigenvalues, key=lambda z: (z.real, z.imag))
    )
    doc.paragraph(f"Open-loop eigenvalues of A: {eig}.")
    doc.heading("Controllability", 2)
    N = len(lin.audit_state) or len(lin.state)
    doc.bullets(
        [
            f"Linear: controllable subspace of dimension {lin.controllability_rank} of {len(lin.state)} "
            "(orthogonal staircase reduction).",
            "Uncontrollable modes (PBH): "
            + (
                "none"
                if not lin.uncontrollable_modes
                else "; ".join(
                    f"eigenvalue {m.get('eigenvalue')} (multiplicity {m.get('multiplicity', 1)}), left eigenvector "
                    + ", ".join(
                        f"{k}: {number(v) if not isinstance(v, list) else v}"
                        for k, v in m.get("left_eigenvector", {}).items()
                    )
                    for m in lin.uncontrollable_modes
                )
            )
            + ".",
            f"Nonlinear: accessibility rank {lin.accessibility_rank} of {N} at the point with Lie brackets of depth "
            f"<= {lin.depth}; generic rank nearby {lin.generic_rank}.",
            "Spanning brackets (Philip Hall words; f the drift, g_i the input fields): "
            + ", ".join(lin.brackets)
            + ".",
        ]
    )
    doc.paragraph(f"Verdict: {lin.verdict}.", weight="bold")


def _synthesis(doc, data):
    g = data.gains
    n = len(data.coordinates)
    doc.heading("4  Synthesis")
    doc.math(
        [
            r"\dot{q}_{r} = \dot{q}_{d} - \Lambda\,(q - q_{d}),\quad s = \dot{q} - \dot{q}_{r},\quad "
            r"\tau = M\,\ddot{q}_{r} + C\,\dot{q}_{r} + G - K_{d}\,s,\quad u = (B^{T}B)^{-1}B^{T}\tau"
        ]
    )
    doc.heading("Underactuation solve", 2)
    und = g.get("underactuation", {})
    rows = und.get("rows", [])
    doc.paragraph(
        "tau must lie in the range of B: with N^T B = 0 the rows N^T tau = 0 are solved for the free "
        "coordinates' desired motion."
    )
    doc.bullets([f"solved row: {r}" for r in rows] or ["none (fully actuated)"])
    levels = und.get("levels", {})
    if levels:
        doc.table(
            [Column("free coordinate", "c"), Column("solved at"), Column("reference")],
            [
                [
                    f"${_tex(data, c)}$",
                    f"{lvl} level"
                    + (" (desired position integrated as a controller state)" if lvl == "velocity" else ""),
                    data.free_reference,
                ]
                for c, lvl in levels.items()
            ],
        )
    if "denominator_min_relative" in und:
        doc.paragraph(
            f"Denominator of the solve over 400 sampled states: min |den| / median |den| = "
            f"{number(und['denominator_min_relative'])}."
        )
    singular = und.get("singular_states", [])
    if singular:
        names = list(singular[0])
        doc.table(
            [Column("singular state")] + [Column(f"${_tex(data, k)}$", "r") for k in names],
            [[str(k + 1)] + [number(s[c]) for c in names] for k, s in enumerate(singular)],
            size=8.0,
            caption="States where the solve's denominator vanishes (found by bisection between samples "
            "of opposite sign)",
        )
    doc.heading("Gains", 2)
    coords = [f"${_tex(data, c)}$" for c in data.coordinates]
    doc.table(
        [Column("")] + [Column(c, "r") for c in coords],
        [["Lambda (diagonal)"] + [number(v) for v in g["Lambda"]]],
        caption="Lambda: sliding surface s = q_dot - q_r_dot (1/s)",
    )
    doc.table(
        [Column("Kd")] + [Column(f"$s_{{{k + 1}}}$", "r") for k in range(n)],
        _matrix_rows(g["Kd"], [f"row {k + 1} ({c})" for k, c in enumerate(coords)]),
        caption="Kd: tau = ... - Kd s (Kd need not be symmetric)",
    )
    eig = g.get("sym_Kd_eigenvalues", [])
    pd = "positive definite" if eig and min(eig) > 0 else "NOT positive definite"
    doc.paragraph(f"Eigenvalues of sym(Kd) = (Kd + Kd^T)/2: {', '.join(number(v) for v in eig)} ({pd}).")
    states = [f"${_tex(data, s)}$" for s in g.get("state", [])]
    inputs = [f"${_tex(data, u)}$" for u in data.inputs]

    if g.get("K_lqr") is not None:
        doc.table(
            [Column("K target")] + [Column(s, "r") for s in states],
            _matrix_rows(g["K_lqr"], inputs),
            size=8.5,
            caption=f"Target gains ({data.match_target}); u = -K (x - x_d)",
        )
    doc.table(
        [Column("K linearised")] + [Column(s, "r") for s in states],
        _matrix_rows(g["K_linearized"], inputs),
        size=8.5,
        caption="Linearisation of the USMC law at the operating point, u = -K (x - x_d)",
    )
    if data.gains_origin == "matched":
        matched = ", ".join(f"${_tex(data, c)}$" for c in g.get("columns", []))
        doc.paragraph(
            f"Matched columns: {matched}. Residual {scientific(g.get('residual'))}; exact: "
            f"{'yes' if g.get('exact') else 'no'}."
        )
    else:
        doc.paragraph("Gains are explicit (no matching); K linearised is what they amount to near the point.")
    sets = {"open loop": data.linear.open_loop_eigenvalues}
    for k, v in g.get("closed_loop_eigenvalues", {}).items():
        sets[k.replace("_", " ")] = v
    rows = []
    for k, v in sets.items():
        z = figures.as_complex(v)
        z = sorted(z, key=lambda c: (c.real, c.imag))
        rows.append([k, ", ".join(complex_number(c.real, c.imag) for c in z) or "-"])
    cols = [Column("system"), Column("eigenvalues (1/s)", wrap=5.2)]
    doc.heading("Closed-loop eigenvalues", 2, keep=doc.table_height(cols, rows, 8.5))
    doc.table(cols, rows, size=8.5)
    doc.figure(
        3.0,
        lambda axes: figures.plot_eigenvalues(sets, axes[0]),
        caption="Eigenvalues of A (open loop) and of A - B K for the linearised USMC law"
        + (" and the LQR target." if g.get("K_lqr") is not None else "."),
    )
    warnings = g.get("warnings", [])
    if warnings:
        doc.heading("Warnings", 2)
        doc.bullets(warnings)


# --------------------------------------------------------------------------- entry points


def render_pages(data) -> list:
    """Lay out the report of ``data`` and return its pages (:class:`usmc.reports.canvas.Page`, A4 portrait)."""
    with typesetting():
        doc = Document(footer=f"usmc report: {data.design} (model {data.model})")
        title_page(doc, data)
        _model(doc, data)
        _verification(doc, data)
        _linearisation(doc, data)
        _synthesis(doc, data)
        simulation_section(doc, data)
        return doc.finish()


def write_pdf(data, path) -> Path:
    """Write the report of ``data`` to ``path`` (PDF), atomically.

    The pages are written to a temporary file in the target's folder, which is renamed to
    ``path`` only when complete; on any error it is removed and the error re-raised, so no
    half-written PDF is left (an existing file at ``path`` stays as it was).

    Parameters
    ----------
    data : ReportData
    path : str or Path

    Returns
    -------
    Path

    Raises
    ------
    InputError
        When the folder of ``path`` does not exist or is not writable.
    """
    metadata = {
        "Title": f"usmc report: {data.design}",
        "Subject": f"model {data.model}",
        "Creator": "usmc",
        "Author": "usmc",
    }  # no creation date: the same report, byte for byte, on every run
    return write_pages(lambda: render_pages(data), path, metadata)


def write_pages(pages, path, metadata: dict | None = None) -> Path:
    """Write pages (or a callable making them) as a PDF, atomically (see :func:`write_pdf`).

    Text is drawn from its mathtext parses with Type 3 fonts made of the glyphs' outlines (the
    text can be extracted; nothing is subset by a font library), and the glyph outlines are kept
    in the user cache folder (:class:`usmc.reports.glyphs.GlyphOutlines`)."""
    from usmc import interrupt
    from usmc.reports.glyphs import GlyphOutlines
    from usmc.reports.pdfwriter import PdfWriter

    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"{path}: folder {folder} does not exist")
    if path.exists() and not path.is_file():  # a folder, a device (/dev/null): the rename would replace it
        raise InputError(f"{path}: exists and is not a regular file (expected a file name)")
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as err:
        raise InputError(f"{path}: cannot write in {folder} ({err.strerror})") from None
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        with typesetting():
            made = pages() if callable(pages) else pages
            glyphs = GlyphOutlines()
            writer = PdfWriter(metadata or {"Creator": "usmc"}, glyphs)
            for page in made:
                writer.add_page(page.width * 72.0, page.height * 72.0, page.render(writer))
            body = writer.tobytes()
            glyphs.save()
        tmp.write_bytes(body)
        interrupt.check()  # a SIGINT/SIGTERM during rendering: write nothing
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def files_of(data, pdf_name: str = "report.pdf") -> dict:
    """The report of ``data`` as files: ``{pdf_name: bytes, appendix name: text}`` (nothing written).

    ``data`` comes from :func:`usmc.reports.data.report_data` (its appendix named after
    ``pdf_name``).
    """
    import json

    with tempfile.TemporaryDirectory() as tmp:
        body = write_pdf(data, Path(tmp) / pdf_name).read_bytes()
    return {pdf_name: body, data.appendix_name: json.dumps(data.appendix, indent=1) + "\n"}


def report_files(run, pdf_name: str = "report.pdf") -> dict:
    """The report of a Run as files: ``{pdf_name: bytes, appendix name: text}`` (nothing written).

    Parameters
    ----------
    run : usmc.synth.run.Run
    pdf_name : str
    """
    return files_of(report_data(run, pdf_name), pdf_name)


def report(run, out) -> Path:
    """``usmc report DESIGN --out FILE.pdf``: write the PDF of a Run and its dynamics.json appendix.

    Parameters
    ----------
    run : usmc.synth.run.Run
    out : str or Path
        The PDF; the appendix goes beside it (:func:`appendix_path`).

    Returns
    -------
    Path
        The PDF.
    """
    from usmc.writing import write_file

    out = Path(out)
    appendix = appendix_path(out)
    data = report_data(run, out.name)
    write_pdf(data, out)
    import json

    write_file(appendix, json.dumps(data.appendix, indent=1) + "\n")
    return out
