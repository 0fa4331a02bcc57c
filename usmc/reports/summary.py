"""The first page of a report: what was designed, the verdicts (each linked to the section it
rests on), key numbers with units, warnings and the contents."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from usmc.reports.formatting import complex_number, number, scientific
from usmc.reports.markup import esc, link, note, paragraph, sym, syms, table, unit

#: Where the equation numbers of the report can be looked up.
CITATION = (
    "Equation numbers (eq N) refer to the thesis Sliding Mode Control Trajectory Tracking Implementation on "
    "Underactuated Dynamic Systems (cited in usmc's README); file formats and conventions are in usmc's docs/ folder."
)


def summary_lines(data) -> list[str]:
    """What was synthesised, tracked/free, gains, checks: four lines of markup."""
    g = data.gains
    levels = g.get("underactuation", {}).get("levels", {})
    what = esc(
        f"Synthesised: a USMC tracking controller (thesis eq 37) for design '{data.design}' "
        f"on model '{data.model}' ({data.model_description})."
    )
    free = "; ".join(f"{sym(data, c)} solved at {esc(levels.get(c, '?'))} level" for c in data.free)
    if data.free:
        track = (
            f"Tracked: {syms(data, data.tracked)}; free: {syms(data, data.free)} "
            f"({esc(data.free_reference)} reference; {free})."
        )
    else:
        track = f"Tracked: {syms(data, data.tracked)} (fully actuated)."
    if data.gains_origin == "matched":
        how = "exact match" if g.get("exact") else "best fit, NOT exact"
        gains = esc(
            f"Gains: matched to the {data.match_target} by IPOPT on {len(g.get('columns', []))} columns: "
            f"{how} (residual {scientific(g.get('residual'))})."
        )
    else:
        eig = g.get("sym_Kd_eigenvalues", [])
        pd = "positive definite" if eig and min(eig) > 0 else "NOT positive definite"
        gains = esc(f"Gains: explicit, from the design file (sym(Kd) {pd}).")
    failed = [c.name for c in data.checks if not c.passed]
    if failed:
        checks = f"Verification: {len(failed)} of {len(data.checks)} checks FAILED ({', '.join(failed)})."
    else:
        checks = f"Verification: all {len(data.checks)} checks passed ({', '.join(c.name for c in data.checks)})."
    return [what, track, gains, esc(checks)]


def key_numbers(data) -> list[list[str]]:
    """Rows (quantity, value with unit) of the first page's key numbers, as markup."""
    g = data.gains
    rows = [["Λ (diagonal)", esc(", ".join(number(v) for v in g["Lambda"]) + " 1/s")]]
    rows.append(["eig sym(Kd)", esc(", ".join(number(v) for v in g.get("sym_Kd_eigenvalues", [])))])
    if data.gains_origin == "matched":
        exact = "exact" if g.get("exact") else "NOT exact"
        rows.append(["gain match residual", esc(f"{scientific(g.get('residual'))} ({exact})")])
    worst = ((g.get("closed_loop") or {}).get("worst_mode") or {}).get("eigenvalue")
    if worst is not None:
        rows.append(["slowest closed-loop mode", esc(f"{complex_number(worst[0], worst[1])} 1/s")])
    sampled = g.get("sampled") or {}
    if sampled:
        rate = esc(number(sampled.get("rate")))
        rows.append([f"spectral radius at {rate} Hz", esc(number(sampled.get("spectral_radius")))])
        if sampled.get("min_stable_rate") is not None:
            rows.append(["slowest stable rate (rate scan)", esc(f"{number(sampled['min_stable_rate'])} Hz")])
    s = data.simulation
    if s is not None:
        m = s.metrics
        for c, v in (m.get("rms_error") or {}).items():
            rows.append([f"rms error of {sym(data, c)} (usmc)", esc(f"{number(v)} {unit(data, c)}")])
        max_abs = m.get("max_abs") or {}
        rows += [[f"max {_abs(data, c)} (usmc)", esc(f"{number(max_abs.get(c))} {unit(data, c)}")] for c in data.free]
        for u, v in (m.get("peak_input") or {}).items():
            rows.append([f"peak {_abs(data, u)} (usmc)", esc(f"{number(v)} {unit(data, u)}")])
        if m.get("mean_position_error") is not None:
            rows.append(["mean $|p - p_d|$ (usmc)", esc(f"{number(m['mean_position_error'])} m")])
    return rows


def _abs(data, name: str) -> str:
    return "$abs(" + data.symbols.get(name, f'"{name}"') + ")$"


def title_page(data) -> str:
    """Page 1 as markup."""
    out = [f'#text(17pt, weight: "bold")[USMC report: {esc(data.design)}]\n\n']
    if data.design_description:
        out.append(paragraph(f"#text(11pt)[{esc(data.design_description)}]"))
    if data.thesis:
        out.append(note(esc(data.thesis)))
    lines = summary_lines(data)
    out += [paragraph(line) for line in lines[:3]]
    out.append(paragraph(f"#{'good' if data.all_checks_passed else 'bad'}[{lines[3]}]"))
    rows = [[link(v.section, esc(v.question)), esc(v.answer), esc(v.detail)] for v in data.verdicts]
    out.append(
        table(
            ["question", "answer", "on what it rests"],
            rows,
            align="lll",
            widths=["auto", "auto", "1fr"],
            caption="Verdicts (each question links to the section it rests on)",
            highlight=lambda i, j, c: ("good" if data.verdicts[i].good else "bad") if j == 1 else None,
        )
    )
    out.append(
        table(["quantity", "value"], key_numbers(data), align="ll", widths=["auto", "1fr"], caption="Key numbers")
    )
    for w in data.gains.get("warnings", []):
        out.append(paragraph(f"#bad[Warning:] {esc(w)}"))
    out.append('#text(11.5pt, weight: "bold")[Contents]\n#outline(title: none, depth: 1)\n\n')
    out.append(note(esc(CITATION)))
    out.append(note(esc(f"Design source: {data.design_source}. Written by usmc {data.version or _version()}.")))
    return "".join(out)


def _version() -> str:
    try:
        return version("usmc")
    except PackageNotFoundError:  # not installed: no version to report
        return "(development)"
