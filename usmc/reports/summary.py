"""The first page of a report: what was designed, verdicts, key numbers, contents."""

from __future__ import annotations

from usmc.reports.formatting import complex_number, number, scientific
from usmc.reports.layout import SMALL, Column
from usmc.reports.text import FAIL, PASS
from usmc.reports.text import math_list as _math_list
from usmc.reports.text import tex as _tex
from usmc.reports.text import unit as _unit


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


def title_page(doc, data):
    """Page 1 (see :mod:`usmc.reports.pdf`)."""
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
