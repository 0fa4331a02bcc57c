"""The PDF report: pages from :class:`~usmc.reports.data.ReportData`, written atomically.

:func:`render_pages` lays out the report (A4 portrait, :mod:`usmc.reports.layout`):

1. summary: what was synthesised, in three lines, and whether every check passed;
2. model: coordinates, inputs, rolling constraints, parameters with units, and M, C, G, B
   (Cd) typeset from the simplified expressions;
3. verification: every check with value, tolerance and result, and a chart;
4. linearisation and controllability: A, B, ranks, spanning Lie brackets, verdict;
5. synthesis: the underactuation solve, Lambda, Kd, eig sym(Kd), K_lqr, K_linearized,
   residual, closed-loop eigenvalues (table and complex plane);
6. simulation: tracked and free coordinates against their desired paths, inputs, V(t), the XY
   path of planar designs, and the comparison of controllers.

:func:`write_pdf` writes the pages with ``PdfPages`` to a temporary file beside the target and
renames it, so a failure leaves no half-written PDF.  Numbers are formatted by
:mod:`usmc.reports.formatting` (gains to 4 significant digits) as plain text, so that they can
be found in the PDF's text.
"""

from __future__ import annotations

import os
import re
import tempfile
from dataclasses import replace
from pathlib import Path

import matplotlib
import numpy as np

from usmc.errors import InputError
from usmc.reports import figures
from usmc.reports.formatting import complex_number, number, scientific
from usmc.reports.layout import BODY, SMALL, Column, Document, mathtext_cache

PASS, FAIL = "#2e7d32", "#c62828"


# --------------------------------------------------------------------------- helpers


def _tex(data, name: str) -> str:
    return data.latex_names.get(name, name)


def _math_list(data, names) -> str:
    return ", ".join(f"${_tex(data, n)}$" for n in names)


_SUPERSCRIPTS = str.maketrans("0123456789-", "\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079\u207b")


def pretty_unit(unit: str) -> str:
    """``kg m^2`` -> ``kg m\u00b2``, ``m/s^2`` -> ``m/s\u00b2`` (Unicode superscripts, plain text)."""
    return re.sub(r"\^\{?(-?\d+)\}?", lambda m: m.group(1).translate(_SUPERSCRIPTS), unit or "")


def _unit(data, name: str) -> str:
    return pretty_unit(data.units.get(name, ""))


def _matrix_rows(matrix, row_labels, fmt=number):
    return [[label] + [fmt(v) for v in row] for label, row in zip(row_labels, np.asarray(matrix, float))]


def _point_text(data) -> str:
    point = data.linear.operating_point
    if not point:
        return "at rest: every coordinate, rate and input 0"
    named = ", ".join(f"${_tex(data, k)}$ = {number(v)}" for k, v in point.items())
    return f"at {named} (other states and inputs 0)"


def summary_lines(data) -> list[str]:
    """The three lines of page 1 (what was synthesised) and the verification line.

    Returns
    -------
    list of str
        [what, tracked/free, gains, checks]; plain text with mathtext symbols.
    """
    g = data.gains
    levels = g.get("underactuation", {}).get("levels", {})
    what = (
        f"Synthesised: a USMC tracking controller (thesis eq 37) for design '{data.design}' "
        f"on model '{data.model}' ({data.model_description})."
    )
    free = "; ".join(f"${_tex(data, c)}$ solved at {levels.get(c, '?')} level" for c in data.free)
    track = (
        f"Tracked: {_math_list(data, data.tracked)}; free: {_math_list(data, data.free)} "
        f"({data.free_reference} reference; {free})."
        if data.free
        else f"Tracked: {_math_list(data, data.tracked)} (fully actuated)."
    )
    if data.gains_origin == "matched":
        exact = g.get("exact")
        how = "exact match" if exact else "best fit, NOT exact"
        gains = (
            f"Gains: matched to {data.match_target} by IPOPT on {len(g.get('columns', []))} columns: "
            f"{how} (residual {scientific(g.get('residual'))})."
        )
    else:
        eig = g.get("sym_Kd_eigenvalues", [])
        pd = "positive definite" if eig and min(eig) > 0 else "NOT positive definite"
        gains = f"Gains: explicit, from the design file (sym(Kd) {pd})."
    failed = [c.name for c in data.checks if not c.passed]
    if failed:
        checks = f"Verification: {len(failed)} of {len(data.checks)} checks FAILED ({', '.join(failed)})."
    else:
        checks = f"Verification: all {len(data.checks)} checks passed ({', '.join(c.name for c in data.checks)})."
    return [what, track, gains, checks]


# --------------------------------------------------------------------------- sections


#: Where the equation numbers of the report can be looked up.
CITATION = (
    "Equation numbers (eq N) refer to the thesis Sliding Mode Control Trajectory Tracking Implementation on "
    "Underactuated Dynamic Systems (cited in usmc's README); file formats and conventions are in usmc's docs/ folder."
)

SECTIONS = (
    "1  Model",
    "2  Verification",
    "3  Linearisation and controllability",
    "4  Synthesis",
    "5  Simulation",
)


def key_numbers(data) -> list[list[str]]:
    """Rows (quantity, value with unit) of the first page's key numbers."""
    g = data.gains
    rows = []
    rows.append(["Lambda (diagonal)", ", ".join(number(v) for v in g["Lambda"]) + " 1/s"])
    eig = g.get("sym_Kd_eigenvalues", [])
    rows.append(["eig sym(Kd)", ", ".join(number(v) for v in eig)])
    if data.gains_origin == "matched":
        rows.append(
            ["gain match residual", f"{scientific(g.get('residual'))} ({'exact' if g.get('exact') else 'NOT exact'})"]
        )
    loop = g.get("closed_loop") or {}
    worst = (loop.get("worst_mode") or {}).get("eigenvalue")
    if worst is not None:
        rows.append(["slowest closed-loop mode", f"{complex_number(worst[0], worst[1])} 1/s"])
    sampled = g.get("sampled") or {}
    if sampled:
        rows.append([f"spectral radius at {number(sampled.get('rate'))} Hz", number(sampled.get("spectral_radius"))])
    usmc_row = next((r for r in data.comparison if r.controller == "usmc" and not r.skipped), None)
    if usmc_row is not None:
        for c, v in usmc_row.rms_error.items():
            rows.append([f"rms error {c} (usmc)", f"{number(v)} {_unit(data, c)}"])
        for c, v in usmc_row.max_abs.items():
            rows.append([f"max |{c}| (usmc)", f"{number(v)} {_unit(data, c)}"])
        for u, v in usmc_row.peak_input.items():
            rows.append([f"peak |{u}| (usmc)", f"{number(v)} {_unit(data, u)}"])
        if usmc_row.mean_position_error is not None:
            rows.append(["mean |p - p_d| (usmc)", f"{number(usmc_row.mean_position_error)} m"])
    return rows


def _title(doc, data):
    doc.heading(f"USMC report: {data.design}", 0)
    if data.design_description:
        doc.paragraph(data.design_description, 10.5, color="0.2")
    if data.thesis:
        doc.paragraph(data.thesis, SMALL, color="0.35")
    doc.space(0.1)
    lines = summary_lines(data)
    for line in lines[:3]:
        doc.paragraph(line, 10, gap=0.06)
    doc.paragraph(lines[3], 10, weight="bold", color=PASS if data.all_checks_passed else FAIL, gap=0.12)

    def color(i, j, text):
        if j == 1:
            return PASS if data.verdicts[i].good else FAIL
        return None

    doc.table(
        [Column("question"), Column("answer"), Column("on what it rests", wrap=3.6)],
        [[v.question, v.answer, v.detail] for v in data.verdicts],
        size=8.5,
        caption="Verdicts",
        highlight=color,
    )
    doc.table([Column("quantity"), Column("value", wrap=4.5)], key_numbers(data), size=8.5, caption="Key numbers")
    for w in data.gains.get("warnings", []):
        doc.paragraph(f"Warning: {w}", SMALL, color=FAIL)
    doc.heading("Contents", 2, keep=1.2)
    doc.contents(SECTIONS)
    doc.paragraph(CITATION, SMALL, color="0.4")
    doc.paragraph(
        f"Design source: {data.design_source}. Written by usmc {data.version or _version()}.", SMALL, color="0.4"
    )


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("usmc")
    except Exception:  # noqa: BLE001 - not installed: no version to report
        return "(development)"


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
            doc.matrix(title, mat.entries, symmetric=mat.symmetric, appendix=appendix)
        if key == "C" and data.coriolis is not None:
            doc.paragraph(
                "The Coriolis and centrifugal vector, grouped by products of rates (the same for every "
                "admissible choice of C):",
                SMALL,
                color="0.3",
            )
            doc.matrix(r"C\,\dot{q}", data.coriolis.entries, appendix=appendix)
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


def _panels(doc, panels, caption: str, height_per_row: float = 2.3):
    """Panels (callables taking an ``ax``) two per row, in one figure block with a caption."""
    nrows = (len(panels) + 1) // 2

    def draw(axes):
        for ax, fn in zip(axes, panels):
            fn(ax)
        for ax in axes[len(panels) :]:
            ax.set_visible(False)

    doc.figure(height_per_row * nrows, draw, ncols=2, nrows=nrows, hspace=0.15, wspace=0.25, caption=caption)


def _runs(data) -> list:
    """The runs to plot: usmc first, then the baselines and adaptive, as simulated."""
    return [data.series[k] for k in data.series]


def _error_figures(doc, data):
    runs = _runs(data)
    td = {r.controller: r.t_diverged for r in runs}
    panels = []
    if data.planar and any(r.position_error.size for r in runs):
        panels.append(
            lambda ax: figures.plot_compare(
                [(r.controller, r.t, r.position_error) for r in runs if r.position_error.size],
                "|p - p_d| (m)",
                ax,
                t_diverged=td,
            )
        )
    if any(r.heading_error.size for r in runs):
        panels.append(
            lambda ax: figures.plot_compare(
                [(r.controller, r.t, r.heading_error) for r in runs if r.heading_error.size],
                r"$\phi - \phi_{d}$ (rad)",
                ax,
                t_diverged=td,
                zero_line=True,
            )
        )
    flat = []
    for c in data.tracked:
        i = data.coordinates.index(c)
        if all(np.nanmax(np.abs(r.q[:, i] - r.desired[:, i]), initial=0.0) < 1e-9 for r in runs):
            flat.append(c)
            continue
        panels.append(
            lambda ax, i=i, c=c: figures.plot_compare(
                [(r.controller, r.t, r.q[:, i] - r.desired[:, i]) for r in runs],
                f"error of ${_tex(data, c)}$ ({_unit(data, c)})",
                ax,
                t_diverged=td,
                zero_line=True,
            )
        )
    caption = (
        "Tracking errors of every controller over time: "
        + (
            "planar position error |p - p_d| against the desired path, heading error phi - phi_d "
            "(phi_d the direction of the desired path's tangent), "
            if data.planar
            else ""
        )
        + "and the error of each tracked coordinate. Dotted vertical lines: end of a diverged run."
        + (
            f" The commands of {', '.join(flat)} follow the measured motion (the navigation loop sets them), "
            "so their errors are zero and not drawn."
            if flat
            else ""
        )
    )
    if not panels:
        doc.paragraph(caption, SMALL, color="0.25")
        return
    _panels(doc, panels, caption)


def _coordinate_figures(doc, data):
    runs = _runs(data)
    s = data.simulation
    td = {r.controller: r.t_diverged for r in runs}
    panels = []
    for c in list(data.tracked) + list(data.free):
        i = data.coordinates.index(c)
        show = c in data.tracked or data.free_desired_given
        panels.append(
            lambda ax, i=i, c=c, show=show: figures.plot_compare(
                [(r.controller, r.t, r.q[:, i]) for r in runs],
                f"${_tex(data, c)}$ ({_unit(data, c)})",
                ax,
                desired=(s.t, s.desired[:, i]) if show else None,
                t_diverged=td,
            )
        )
    free_note = (
        ""
        if not data.free or data.free_desired_given
        else " The free coordinates have no command (the design gives none): only their motion is drawn."
    )
    _panels(
        doc,
        panels,
        "Tracked coordinates against their commands (dashed black), then the free coordinates, for every "
        "controller." + free_note,
    )


def _input_figures(doc, data):
    s = data.simulation
    names = [_tex(data, u) for u in data.inputs]
    notes = []
    panels = []
    if s.duty.size:
        panels.append(
            lambda ax: notes.append(
                figures.plot_inputs_clipped(
                    s.t, s.duty, [f"D_{{{n}}}" for n in data.inputs], ["duty"] * len(names), ax, (-1.0, 1.0)
                )[1]
            )
        )
    units = [_unit(data, u) for u in data.inputs]
    panels.append(lambda ax: notes.append(figures.plot_inputs_clipped(s.t, s.u, names, units, ax)[1]))
    if np.any(np.isfinite(s.V)):
        panels.append(lambda ax: figures.plot_lyapunov(s.t, s.V, ax))
    if data.planar and s.qe.shape[1] >= 2:
        ix, iy = s.qe_names.index("X"), s.qe_names.index("Y")
        panels.append(
            lambda ax: figures.plot_paths(
                [(r.controller, r.qe[:, ix], r.qe[:, iy]) for r in _runs(data)],
                s.path,
                ax,
                desired_label=_short_path_label(s.path_label),
            )
        )
    caption = (
        "Inputs of the USMC run"
        + (" (duty cycles with their limits +-1, dashed, and the motor torques)" if s.duty.size else "")
        + "; when the initial transient would hide the rest, the axis is clipped and its peak noted. "
        + ("V = s^T M s / 2 of the sliding vector. " if np.any(np.isfinite(s.V)) else "")
        + ("Planar paths of every controller against the " + s.path_label + " (dashed)." if data.planar else "")
    )
    _panels(doc, panels, caption)


def _sweep_figures(doc, data):
    sw = data.sweep
    doc.heading("Parameter sweep", 2)
    scalars = [
        [k, number(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)]
        for k, v in sw.summary.items()
        if not isinstance(v, (dict, list))
    ]
    if scalars:
        doc.table(
            [Column("summary"), Column("value", wrap=4.5)], scalars, size=8.5, caption=f"{sw.folder}/summary.json"
        )
    numeric = [c for c in sw.columns if sum(isinstance(r.get(c), float) for r in sw.rows) == len(sw.rows) > 0]
    metrics = [c for c in numeric if any(k in c for k in ("error", "max", "rms", "peak", "V"))][:4]
    if metrics:
        panels = [lambda ax, c=c: figures.plot_sweep([r[c] for r in sw.rows], c, ax) for c in metrics]
        _panels(doc, panels, f"Distribution of each metric over the {len(sw.rows)} runs of the sweep (runs.csv).")


def _simulation(doc, data):
    s = data.simulation
    doc.heading("5  Simulation", keep=5.4 if s is not None else 0.0)
    if s is None:
        doc.paragraph("The USMC law was not simulated.")
    else:
        init = ", ".join(f"${_tex(data, k)}$ = {number(v)}" for k, v in s.initial.items()) or "all zero"
        verdict = s.verdict if s.t_diverged is None else f"{s.verdict} at t = {number(s.t_diverged)} s ({s.reason})"
        others = [k for k in data.series if k != "usmc"]
        doc.paragraph(
            f"USMC law in closed loop with the plant (CVODES), {number(s.t[-1])} s; initial state: {init}. "
            f"Verdict: {verdict}. Compared with: {', '.join(others) or 'none'}, same reference and initial state."
        )
        _error_figures(doc, data)
        _coordinate_figures(doc, data)
        _input_figures(doc, data)
    _comparison(doc, data)
    if data.sweep is not None:
        _sweep_figures(doc, data)


def _short_path_label(label: str) -> str:
    return "reference path" if "reference" in label else label


def comparison_table(data) -> tuple[list[str], list[list[str]]]:
    """The comparison of controllers as (header, rows): one column per controller that ran,
    one row per figure (verdict, time of divergence, max |free coordinate|, rms errors of the
    tracked ones, peak inputs, V at the end, mean planar position error)."""
    ran = [r for r in data.comparison if not r.skipped]
    header = ["figure"] + [r.controller for r in ran]
    rows = [["verdict"] + [r.verdict for r in ran], ["t diverged (s)"] + [number(r.t_diverged) for r in ran]]
    rows += [[f"max |{c}| ({_unit(data, c)})"] + [number(r.max_abs.get(c)) for r in ran] for c in data.free]
    rows += [[f"rms error {c} ({_unit(data, c)})"] + [number(r.rms_error.get(c)) for r in ran] for c in data.tracked]
    rows += [[f"peak |{u}| ({_unit(data, u)})"] + [number(r.peak_input.get(u)) for r in ran] for u in data.inputs]
    rows.append(["V final (J)"] + [number(r.V_final) for r in ran])
    if any(r.mean_position_error is not None for r in ran):
        rows.append(["mean |p - p_d| (m)"] + [number(r.mean_position_error) for r in ran])
    reasons = [r.reason for r in ran]
    if any(reasons):
        rows.append(["why it ended"] + [r.reason or "-" for r in ran])
    return header, rows


_COMPARISON_CAPTION = (
    "Same design, reference and initial state for every controller. A run ends as 'diverged' at "
    "an integration failure, at |theta| > pi/2, or (baselines) when a coordinate exceeds ten "
    "times the largest value of the USMC run."
)


def _comparison(doc, data):
    skipped = [r for r in data.comparison if r.skipped]
    header, rows = comparison_table(data)
    ncol = len(header) - 1
    wrap = max(1.0, (doc.width - 1.9) / max(ncol, 1) - 0.15)
    cols = [Column(header[0])] + [Column(h, "r", wrap=wrap) for h in header[1:]]
    doc.heading(
        "Comparison of controllers", 2, keep=doc.table_height(cols, rows, caption=_COMPARISON_CAPTION) if ncol else 0.0
    )
    if ncol:

        def color(i, j, text):
            return FAIL if i == 0 and j > 0 and text != "ok" else (PASS if i == 0 and j > 0 else None)

        doc.table(cols, rows, highlight=color, caption=_COMPARISON_CAPTION)
    if skipped:
        doc.paragraph("Not applicable to this model:", SMALL)
        doc.bullets([f"{r.controller}: {r.skipped}" for r in skipped], SMALL)


# --------------------------------------------------------------------------- entry points


def render_pages(data) -> list:
    """Lay out the report of ``data`` and return its pages (matplotlib Figures, A4 portrait)."""
    with (
        mathtext_cache(),
        matplotlib.rc_context(
            {
                "font.size": BODY,
                "axes.titlesize": 9,
                "axes.labelsize": 8.5,
                "xtick.labelsize": 7.5,
                "ytick.labelsize": 7.5,
                "legend.fontsize": 7,
                "mathtext.fontset": "dejavusans",
            }
        ),
    ):
        doc = Document(footer=f"usmc report: {data.design} (model {data.model})")
        _title(doc, data)
        _model(doc, data)
        _verification(doc, data)
        _linearisation(doc, data)
        _synthesis(doc, data)
        _simulation(doc, data)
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
        "CreationDate": None,  # the same report, byte for byte, on every run
    }
    return write_pages(lambda: render_pages(data), path, metadata)


def write_pages(pages, path, metadata: dict | None = None) -> Path:
    """Write figures (or a callable making them) as the pages of a PDF, atomically (see
    :func:`write_pdf`); fonts are embedded as TrueType so that the text can be extracted."""
    from matplotlib.backends.backend_pdf import PdfPages

    from usmc import interrupt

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
        with mathtext_cache(), matplotlib.rc_context({"pdf.fonttype": 42}):
            figs = pages() if callable(pages) else pages
            with PdfPages(tmp, metadata=metadata or {"Creator": "usmc", "CreationDate": None}) as pdf:
                for fig in figs:
                    pdf.savefig(fig)
        interrupt.check()  # a SIGINT/SIGTERM during rendering: write nothing
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def appendix_path(pdf_path) -> Path:
    """Where the ``dynamics.json`` appendix of a report goes: ``dynamics.json`` beside ``report.pdf``,
    ``NAME.dynamics.json`` beside any other ``NAME.pdf``."""
    pdf_path = Path(pdf_path)
    name = "dynamics.json" if pdf_path.stem == "report" else f"{pdf_path.stem}.dynamics.json"
    return pdf_path.with_name(name)


def report_files(run, pdf_name: str = "report.pdf") -> dict:
    """The report of a Run as files: ``{pdf_name: bytes, appendix name: text}`` (nothing written).

    Parameters
    ----------
    run : usmc.synth.run.Run
    pdf_name : str
    """
    import json

    from usmc.reports.data import collect

    appendix = appendix_path(pdf_name).name
    data = replace(collect(run), appendix_name=appendix)
    with tempfile.TemporaryDirectory() as tmp:
        pdf = write_pdf(data, Path(tmp) / pdf_name)
        body = pdf.read_bytes()
    return {pdf_name: body, appendix: json.dumps(data.appendix, indent=1, sort_keys=False) + "\n"}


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
    from usmc.reports.data import collect
    from usmc.writing import write_file

    out = Path(out)
    appendix = appendix_path(out)
    data = replace(collect(run), appendix_name=appendix.name)
    write_pdf(data, out)
    import json

    write_file(appendix, json.dumps(data.appendix, indent=1) + "\n")
    return out
