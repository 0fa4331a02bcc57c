"""The simulation section of a report: tracking errors, coordinates, inputs, paths, comparison, sweep."""

from __future__ import annotations

import numpy as np

from usmc.reports import figures
from usmc.reports.formatting import number
from usmc.reports.layout import SMALL, Column
from usmc.reports.text import FAIL, PASS
from usmc.reports.text import tex as _tex
from usmc.reports.text import unit as _unit


def _panels(doc, panels, caption: str, height_per_row: float = 2.3):
    """Panels (callables taking an ``ax``) two per row, in one figure block with a caption."""
    nrows = (len(panels) + 1) // 2
    notes: list[str] = []

    def draw(axes):
        for ax, fn in zip(axes, panels):
            fn(ax)
        for ax in axes[len(panels) :]:
            ax.set_visible(False)
        if _one_legend(axes[: len(panels)]):
            notes.append(" The key is in the first panel.")

    doc.figure(
        height_per_row * nrows,
        draw,
        ncols=2,
        nrows=nrows,
        hspace=0.15,
        wspace=0.25,
        caption=lambda: caption + "".join(notes),
    )


def _one_legend(axes) -> bool:
    """Keep the legend of the first panel only where a panel's legend lists no run the first
    one does not (the same controllers in the same colours): one key per figure, not one per
    panel.  Returns whether any legend was removed."""
    legends = [ax.get_legend() for ax in axes]
    if len(legends) < 2 or legends[0] is None:
        return False
    first = {t.get_text() for t in legends[0].get_texts()}
    removed = False
    for lg in legends[1:]:
        if lg is not None and {t.get_text() for t in lg.get_texts()} <= first:
            lg.remove()
            removed = True
    return removed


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


def simulation_section(doc, data):
    """Section 5: the runs of a Run, the comparison of controllers and a sweep (see :mod:`usmc.reports.pdf`)."""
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
