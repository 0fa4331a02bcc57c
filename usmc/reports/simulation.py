"""Section 5 of the report as Typst markup: the runs (tracking errors, coordinates, inputs,
paths), the comparison of controllers, and a sweep read with the Run (``report --sweep``)."""

from __future__ import annotations

import numpy as np

from usmc.reports import figures
from usmc.reports.formatting import number
from usmc.reports.markup import bullets, esc, heading, note, panels, paragraph, sym, table, unit
from usmc.reports.render import Figures
from usmc.reports.typstmath import symbol_mathtext


def integration_text(data) -> str:
    """How the simulated loop ran: sampled with a zero-order hold at the design's rate, or the
    continuous law integrated by CVODES."""
    if data.sample_rate:
        return (
            f"sampled at {number(data.sample_rate)} Hz with a zero-order hold (the law's generated C evaluated every "
            f"{number(1.0 / data.sample_rate)} s, the plant integrated between samples)"
        )
    return "continuous: the law and the plant integrated together by CVODES"


def _label(data, name: str, what: str = "") -> str:
    """An axis label: ``what`` and the mathtext symbol of ``name``, with its unit."""
    u = data.units.get(name, "")
    return f"{what}${symbol_mathtext(name)}$" + (f" ({u})" if u else "")


def _error_panels(data, figs: Figures) -> str:
    runs = list(data.series.values())
    td = {r.controller: r.t_diverged for r in runs}
    items = []
    if data.planar_runs:
        series = [(r.controller, r.t, data.planar_runs[r.controller].position_error) for r in runs]
        items.append((figs.add(figures.plot_compare, series, "|p - p_d| (m)", t_diverged=td), "planar position error"))
    if any(p.heading_error.size for p in data.planar_runs.values()):
        series = [(r.controller, r.t, data.planar_runs[r.controller].heading_error) for r in runs]
        path = figs.add(figures.plot_compare, series, r"$\phi - \phi_{d}$ (rad)", t_diverged=td, zero_line=True)
        items.append((path, "heading error"))
    flat = []
    for c in data.tracked:
        i = data.coordinates.index(c)
        if all(np.nanmax(np.abs(r.q[:, i] - r.desired[:, i]), initial=0.0) < 1e-9 for r in runs):
            flat.append(c)
            continue
        series = [(r.controller, r.t, r.q[:, i] - r.desired[:, i]) for r in runs]
        path = figs.add(figures.plot_compare, series, _label(data, c, "error of "), t_diverged=td, zero_line=True)
        items.append((path, f"error of {sym(data, c)}"))
    caption = (
        "Tracking errors of every controller over time"
        + (
            ": the planar position error $|p - p_d|$ against the desired path, the heading error $phi - phi_d$ "
            "($phi_d$ the direction of the desired path's tangent), and the error of each tracked coordinate"
            if data.planar
            else ": the error of each tracked coordinate"
        )
        + ". Dotted vertical lines: end of a diverged run."
    )
    if flat:
        caption += (
            f" The commands of {', '.join(sym(data, c) for c in flat)} follow the measured motion (the navigation "
            "loop sets them), so their errors are zero and not drawn."
        )
    return panels(items, caption) if items else note(caption)


def _coordinate_panels(data, figs: Figures) -> str:
    runs = list(data.series.values())
    s = data.simulation
    td = {r.controller: r.t_diverged for r in runs}
    items = []
    for c in list(data.tracked) + list(data.free):
        i = data.coordinates.index(c)
        show = c in data.tracked or data.free_desired_given
        series = [(r.controller, r.t, r.q[:, i]) for r in runs]
        desired = (s.t, s.desired[:, i]) if show else None
        items.append(
            (figs.add(figures.plot_compare, series, _label(data, c), desired=desired, t_diverged=td), sym(data, c))
        )
    caption = (
        "Tracked coordinates against their commands (dashed black), then the free coordinates, for every controller."
    )
    if data.free and not data.free_desired_given:
        caption += " The free coordinates have no command (the design gives none): only their motion is drawn."
    return panels(items, caption)


def _input_panels(data, figs: Figures) -> str:
    s = data.simulation
    names = [symbol_mathtext(u) for u in data.inputs]
    items = []
    if s.duty.size:
        duty_names = [f"D_{{{n}}}" for n in data.inputs]
        duty = figs.add(figures.plot_inputs_clipped, s.t, s.duty, duty_names, ["duty"] * len(names), limits=(-1.0, 1.0))
        items.append((duty, "duty cycles"))
    units = [data.units.get(u, "") for u in data.inputs]
    items.append((figs.add(figures.plot_inputs_clipped, s.t, s.u, names, units), "inputs"))
    if np.any(np.isfinite(s.V)):
        items.append((figs.add(figures.plot_lyapunov, s.t, s.V), "$V = s^T M s / 2$"))
    planar = data.planar_runs.get("usmc")
    if planar is not None:
        ix, iy = data.eliminated.index("X"), data.eliminated.index("Y")
        label = "reference path" if "reference" in planar.label else planar.label
        paths = [(r.controller, r.qe[:, ix], r.qe[:, iy]) for r in data.series.values()]
        items.append((figs.add(figures.plot_paths, paths, planar.path, desired_label=label), "planar paths"))
    caption = (
        "Inputs of the USMC run"
        + (" (duty cycles with their limits ±1, dashed, and the motor torques)" if s.duty.size else "")
        + "; when the initial transient would hide the rest, the axis is clipped and its peak noted under it. "
        + ("$V = s^T M s / 2$ of the sliding vector. " if np.any(np.isfinite(s.V)) else "")
        + (f"Planar paths of every controller against the {esc(planar.label)} (dashed)." if planar else "")
    )
    return panels(items, caption)


def comparison_table(data, markup: bool = False) -> tuple[list[str], list[list[str]]]:
    """The comparison of controllers as (header, rows): one column per controller that ran, one
    row per figure (verdict, time of divergence, max |free coordinate|, rms errors of the tracked
    ones, peak inputs, V at the end, mean planar position error, why a run ended).  Plain text,
    or with ``markup`` Typst markup with the symbols typeset."""
    runs = list(data.series.values())

    def label(plain: str, marked: str, name: str = "") -> str:
        unit_text = f" ({unit(data, name)})" if name and unit(data, name) else ""
        if not markup:
            return plain.format(name) + unit_text
        return marked.format(data.symbols.get(name, f'"{name}"')) + esc(unit_text)

    def values(key: str, name: str | None = None) -> list:
        got = [r.metrics.get(key) for r in runs]
        return [number(v.get(name) if name is not None and isinstance(v, dict) else v) for v in got]

    rows = [["verdict"] + [r.verdict for r in runs], ["t diverged (s)"] + [number(r.t_diverged) for r in runs]]
    rows += [[label("max |{}|", "max $abs({})$", c)] + values("max_abs", c) for c in data.free]
    rows += [[label("rms error of {}", "rms error of ${}$", c)] + values("rms_error", c) for c in data.tracked]
    rows += [[label("peak |{}|", "peak $abs({})$", u)] + values("peak_input", u) for u in data.inputs]
    rows.append([label("V final (J)", "$V$ final (J)")] + values("V_final"))
    if any(r.metrics.get("mean_position_error") is not None for r in runs):
        rows.append([label("mean |p - p_d| (m)", "mean $abs(p - p_d)$ (m)")] + values("mean_position_error"))
    if any(r.reason for r in runs):
        rows.append(["why it ended"] + [r.reason or "-" for r in runs])
    header = ["figure"] + [r.controller for r in runs]
    if markup:
        return [esc(h) for h in header], [[row[0]] + [esc(c) for c in row[1:]] for row in rows]
    return header, rows


def _comparison(data) -> str:
    out = [heading(2, "Comparison of controllers", "sec-comparison")]
    header, rows = comparison_table(data, markup=True)
    caption = (
        "Same design, reference and initial state for every controller. A run ends as 'diverged' at an integration "
        "failure, at $|theta| > pi/2$, or (baselines) when a coordinate exceeds ten times the largest value of the "
        "USMC run; as 'unstable' when its loop is unstable at its sample rate."
    )
    if len(header) > 1:
        verdicts = lambda i, j, c: ("good" if c == "ok" else "bad") if i == 0 and j > 0 else None
        out.append(table(header, rows, highlight=verdicts, caption=caption))
    if data.skipped:
        out.append(paragraph("Not applicable to this model:"))
        out.append(bullets([esc(f"{name}: {why}") for name, why in data.skipped.items()]))
    return "".join(out)


def simulation_section(data, figs: Figures) -> str:
    s = data.simulation
    out = [heading(1, "Simulation", "sec-simulation")]
    if s is None:
        out.append(paragraph("The USMC law was not simulated."))
    else:
        init = ", ".join(f"{sym(data, k)} = {esc(number(v))}" for k, v in data.initial.items()) or "all zero"
        others = [k for k in data.series if k != "usmc"]
        out.append(
            paragraph(
                f"USMC law in closed loop with the plant for {esc(number(s.t[-1]))} s, "
                f"{esc(integration_text(data))}; initial state: {init}. *Verdict: {esc(s.outcome)}.* "
                f"Compared with: {esc(', '.join(others) or 'none')}, same reference and initial state."
            )
        )
        rate_scan = (data.gains.get("sampled") or {}).get("min_stable_rate")
        if rate_scan is not None:
            text = f"Slowest stable sample rate of the linearised loop (rate scan): {esc(number(rate_scan))} Hz."
            out.append(paragraph(text))
        out.append(_error_panels(data, figs))
        out.append(_coordinate_panels(data, figs))
        out.append(_input_panels(data, figs))
    out.append(_comparison(data))
    if data.sweep is not None:
        out.append(sweep_section(data, figs))
    return "".join(out)


# --------------------------------------------------------------------------- sweep


def _survival_figure(sw, controller: str, names: list, relative: bool, figs: Figures) -> str:
    """One controller's survival over the grid: a map over the first two axes with the nominal
    point, or the verdict against the one axis with the nominal value and the boundaries found."""
    bounds = sw.summary["controllers"][controller].get("boundaries") or {}
    if len(names) >= 2:
        xs, ys, grid = sw.survival_map(controller, names[:2])
        centre = tuple((bounds.get(n) or {}).get("centre", 0.0 if relative else np.nan) for n in names[:2])
        nominal = centre if all(isinstance(v, (int, float)) and np.isfinite(v) for v in centre) else None
        return figs.add(figures.plot_survival_map, xs, ys, grid, tuple(names[:2]), nominal=nominal, title=controller)
    keys, frac = sw.survival(controller, names[:1])
    got = bounds.get(names[0])
    entry: dict = got if isinstance(got, dict) else {}
    mid = entry.get("centre")
    ends = [float(entry[k]) for k in ("lower", "upper") if isinstance(entry.get(k), (int, float))]
    at = float(mid) if isinstance(mid, (int, float)) else None
    values = [k[0] for k in keys]
    return figs.add(figures.plot_survival_line, values, frac, names[0], nominal=at, bounds=ends, title=controller)


def sweep_section(data, figs: Figures) -> str:
    """The sweep read with the Run: survival over the grid per controller side by side, the
    boundaries found, and the share of runs that survived (a count over a deterministic grid,
    not an estimate with an uncertainty)."""
    sw = data.sweep
    summary = sw.summary
    grid = sw.grid()
    spec = summary.get("sweep") or {}
    kind = "Initial state sweep" if grid and not spec.get("vary") else ("Parameter sweep" if not grid else "Sweep")
    out = [heading(2, kind, "sec-sweep")]
    relative = bool(spec.get("relative"))
    what = []
    if grid:
        what.append(
            "grid of initial values "
            + ", ".join(f"{n} from {number(lo)} to {number(hi)} in {k} steps" for n, lo, hi, k in grid)
            + (" (offsets from the design's initial state)" if relative else "")
        )
    if spec.get("vary"):
        what.append(f"{spec.get('samples')} samples of the plant parameters " + ", ".join(spec["vary"]))
    out.append(
        paragraph(
            esc(
                f"{sw.folder}: {'; '.join(what) or 'runs'}; {summary.get('runs')} runs of {spec.get('t_end')} s. "
                "Each run is deterministic: the table gives how many of the planned runs survived."
            )
        )
    )
    names = [n for n, *_ in grid]

    def bound(entry: dict, name: str, side: str) -> str:
        return number(((entry.get("boundaries") or {}).get(name) or {}).get(side))

    rows = [
        [esc(c), esc(f"{e.get('successes')} of {e.get('runs')}"), esc(number(e.get("success_fraction")))]
        + [esc(f"{bound(e, n, 'lower')} / {bound(e, n, 'upper')}") for n in names]
        for c, e in (summary.get("controllers") or {}).items()
    ]
    header = ["controller", "runs survived", "share"] + [f"boundary of {esc(n)} (lower / upper)" for n in names]
    caption = (
        "Survival per controller; boundaries along each grid axis through the nominal point, refined by bisection "
        "(- where the grid's edge survives or the nominal run fails)."
    )
    out.append(table(header, rows, caption=caption))
    controllers = list(summary.get("controllers") or {})
    items = [(_survival_figure(sw, c, names, relative, figs), esc(c)) for c in controllers] if grid else []
    if items:
        caption = "Survival over the grid, one panel per controller: " + (
            "green survived, red diverged; the black line is the boundary between them, the star the nominal point."
            if len(grid) >= 2
            else "each grid value survived or diverged; dashed the nominal value, dotted the boundaries found."
        )
        out.append(panels(items, caption))
    elif not grid:
        numeric = [c for c in sw.columns if sum(isinstance(r.get(c), float) for r in sw.rows) == len(sw.rows) > 0]
        metrics = [c for c in numeric if any(k in c for k in ("error", "max", "rms", "peak", "V"))][:4]
        hist = [(figs.add(figures.plot_sweep, [r[c] for r in sw.rows], c), esc(c)) for c in metrics]
        if hist:
            text = f"Distribution of each metric over the {len(sw.rows)} runs of the sweep (runs.csv)."
            out.append(panels(hist, text))
    return "".join(out)
