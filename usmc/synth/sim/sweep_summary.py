"""A finished sweep's figures: success fraction with a Wilson interval, the volume fraction
with its uncertainty (:func:`volume_fraction`), survival boundaries refined by bisection (and
along every grid line with ``refine``: :mod:`usmc.synth.sim.sweep_refine`), worst case, and the
verdict map or its 2-D projections (roa.png).

* ``ci95``: the Wilson score interval of the success fraction k / n at 95 %
  (z = 1.959964): (p + z^2 / 2n +- z sqrt(p (1 - p) / n + z^2 / 4n^2)) / (1 + z^2 / n).
* ``boundaries``: for each grid axis, along the line through the nominal point (the design's
  initial value, or offset 0 when relative; the other axes at nominal, plant parameters at
  nominal; if the nominal run diverges, the surviving grid value nearest to it, ``centre``),
  the grid values are run outwards on each side until the first failure; the
  bracket [last success, first failure] is then halved ``REFINE`` times with extra runs.
  ``lower`` / ``upper`` are the midpoints of the final brackets (null with a reason when the
  nominal run fails or the grid's edge survives).
* ``worst_case``: the earliest divergence, else the largest value of the primary metric
  (``mean_position_error`` where the design has one, else the first ``rms_error``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from usmc.synth.sim.sweep import FIXED_COLUMNS, RESULT_COLUMNS, SweepSpec, csv_lines, read_runs, spec_simulator

Z95 = 1.959963984540054
REFINE = 10


def wilson(k: int, n: int) -> list:
    """Wilson score interval (95 %) of a binomial proportion k / n; [0, 1] if n = 0."""
    if n == 0:
        return [0.0, 1.0]
    p = k / n
    den = 1 + Z95**2 / n
    centre = (p + Z95**2 / (2 * n)) / den
    half = Z95 / den * math.sqrt(p * (1 - p) / n + Z95**2 / (4 * n * n))
    return [max(0.0, centre - half), min(1.0, centre + half)]


def nominal_metric_names(spec: SweepSpec) -> list[str]:
    """Metric columns: the scalar metrics of a nominal run of each controller (sorted union)."""
    names: set[str] = set()
    for c in spec.controllers:
        sim = spec_simulator(spec, c)
        res = sim.run({}, {}, spec.t_end, False)
        from usmc.synth.sim.compiled import flatten

        names.update(f"metric.{k}" for k in flatten(res.metrics))
    return sorted(names)


def _float(text: str) -> float | None:
    return float(text) if text not in ("", None) else None


def survival(spec: SweepSpec, controller: str, name: str, value: float) -> tuple[bool, float | None]:
    """One run along an axis (other axes and plant at nominal): (survived, t_diverged)."""
    res = spec_simulator(spec, controller).run({name: value}, {}, spec.t_end, spec.relative)
    return res.verdict == "ok", res.t_diverged


def boundary(spec: SweepSpec, design, controller: str, axis, refine: int = REFINE) -> dict:
    """Survival boundary on either side of the nominal point along one axis (module docstring)."""
    from usmc.synth.sim.sweep import nominal_initial

    v0 = 0.0 if spec.relative else nominal_initial(design)[axis.name]
    out: dict = {"nominal": v0, "refinements": refine}
    values = axis.values()
    if not survival(spec, controller, axis.name, v0)[0]:
        # The region nearest the nominal point: centred on the closest grid value that survives.
        near = sorted(values, key=lambda v: abs(v - v0))
        alive = next((float(v) for v in near if survival(spec, controller, axis.name, float(v))[0]), None)
        if alive is None:
            return {**out, "lower": None, "upper": None, "reason": "no run along the axis survives"}
        out.update(centre=alive, centre_reason="the nominal run diverges; centred on the nearest surviving grid value")
        v0 = alive
    for side, outward in (("lower", values[values < v0][::-1]), ("upper", values[values > v0])):
        ok, fail = v0, None
        for v in outward:
            if survival(spec, controller, axis.name, float(v))[0]:
                ok = float(v)
            else:
                fail = float(v)
                break
        if fail is None:
            out[side] = None
            out[f"{side}_reason"] = f"survives to the grid's edge ({ok:.6g})"
            continue
        for _ in range(refine):
            mid = 0.5 * (ok + fail)
            if survival(spec, controller, axis.name, mid)[0]:
                ok = mid
            else:
                fail = mid
        out[side] = 0.5 * (ok + fail)
        out[f"{side}_bracket"] = sorted([ok, fail])
    return out


def _primary(rows: list[dict]) -> str | None:
    keys = rows[0].keys() if rows else []
    if "metric.mean_position_error" in keys:
        return "metric.mean_position_error"
    rms = sorted(k for k in keys if k.startswith("metric.rms_error."))
    return rms[0] if rms else None


def worst_case(rows: list[dict], planned: list[str]) -> dict | None:
    """The earliest divergence, else the run with the largest primary metric."""
    if not rows:
        return None
    div = [r for r in rows if r["verdict"] != "ok"]
    pick = lambda r: {"run": int(r["run"]), **{c: _float(r[c]) for c in planned}, "verdict": r["verdict"]}
    if div:
        r = min(div, key=lambda r: (_float(r["t_diverged"]) or 0.0, int(r["run"])))
        return {**pick(r), "t_diverged": _float(r["t_diverged"]), "reason": r["reason"]}
    key = _primary(rows)
    if key is None:
        return None
    vals = [(v, r) for r in rows if (v := _float(r.get(key, ""))) is not None]
    if not vals:
        return None
    v, r = max(vals, key=lambda vr: vr[0])
    return {**pick(r), "metric": key[len("metric.") :], "value": v}


def volume_fraction(spec: SweepSpec, rows: list[dict]) -> dict | None:
    """The estimated fraction of the swept box (states and parameters) whose runs stay bounded.

    * quasi-random (``sobol``): the mean over :data:`usmc.synth.sim.sweep.SOBOL_BLOCKS`
      independently scrambled Sobol' blocks, with the standard error of that mean (std of the
      block fractions / sqrt(blocks)): randomised-QMC error, not a binomial interval;
    * Monte-Carlo draws without a grid: the fraction k / n and its standard error
      sqrt(p (1 - p) / n) (independent draws);
    * a grid (no draws): the fraction of grid points (deterministic, no statistical error) and
      the bounds of the cells: the fraction of grid cells all of whose 2^d corners survive, and
      of those with any corner surviving (the region's share lies between them when the grid
      resolves it).
    """
    if not rows:
        return None
    ok = np.array([r["verdict"] == "ok" for r in rows], dtype=float)
    if spec.sobol:
        from usmc.synth.sim.sweep import SOBOL_BLOCKS

        per = len(ok) // SOBOL_BLOCKS
        blocks = ok[: per * SOBOL_BLOCKS].reshape(SOBOL_BLOCKS, per).mean(axis=1)
        return {
            "estimate": float(blocks.mean()),
            "standard_error": float(blocks.std(ddof=1) / math.sqrt(SOBOL_BLOCKS)),
            "method": f"randomised QMC: {SOBOL_BLOCKS} independently scrambled Sobol' blocks of {per} points",
        }
    if spec.vary and not spec.grid:
        p = float(ok.mean())
        return {
            "estimate": p,
            "standard_error": math.sqrt(p * (1 - p) / len(ok)),
            "method": f"Monte-Carlo: {len(ok)} independent draws, binomial standard error",
        }
    if spec.vary or not spec.grid:
        return None
    shape = tuple(a.n for a in spec.grid)
    names = [a.name for a in spec.grid]
    index = [{float(v): i for i, v in enumerate(a.values())} for a in spec.grid]
    cube = np.zeros(shape, dtype=bool)
    for r, good in zip(rows, ok):
        cube[tuple(ix[float(r[n])] for ix, n in zip(index, names))] = bool(good)
    corners_all, corners_any = cube.copy(), cube.copy()
    for d in range(cube.ndim):
        if shape[d] < 2:
            continue
        a, b = [slice(None)] * cube.ndim, [slice(None)] * cube.ndim
        a[d], b[d] = slice(None, -1), slice(1, None)
        corners_all = corners_all[tuple(a)] & corners_all[tuple(b)]
        corners_any = corners_any[tuple(a)] | corners_any[tuple(b)]
    return {
        "estimate": float(cube.mean()),
        "cells_inside": float(corners_all.mean()),
        "cells_touching": float(corners_any.mean()),
        "method": "grid: fraction of grid points (deterministic); bounds: cells with all / any corners surviving",
    }


def summarise(spec: SweepSpec, design, rows: list[dict], bisect: bool = True) -> dict:
    """summary.json: per controller success fraction, ci95 (Wilson), boundaries, worst case."""
    planned = [a.name for a in spec.grid] + [v.name for v in spec.vary]
    by: dict = {}
    for c in spec.controllers:
        mine = [r for r in rows if r["controller"] == c]
        k = sum(r["verdict"] == "ok" for r in mine)
        by[c] = {
            "runs": len(mine),
            "successes": k,
            "success_fraction": k / len(mine) if mine else None,
            "ci95": wilson(k, len(mine)),
            "boundaries": {a.name: boundary(spec, design, c, a) for a in spec.grid}
            if bisect and not spec.sobol
            else {},
            "worst_case": worst_case(mine, planned),
            "volume_fraction": volume_fraction(spec, mine),
        }
    first = by[spec.controllers[0]]
    out = {
        "design": design.name,
        "sweep": spec.to_dict(),
        "runs": len(rows),
        "controller": spec.controllers[0],
        "success_fraction": first["success_fraction"],
        "ci95": first["ci95"],
        "ci95_method": "Wilson score interval, 95 %",
        "boundaries": first["boundaries"],
        "worst_case": first["worst_case"],
        "volume_fraction": first["volume_fraction"],
        "controllers": by,
    }
    if spec.refine is not None:
        from usmc.synth.sim.sweep_refine import refine

        out["refined"] = refine(spec, rows, spec.refine)
    return out


def write_results(spec: SweepSpec, design, folder: Path, cols: list[str], bisect: bool = True) -> dict:
    """Rewrite runs.csv sorted by run, then write summary.json and roa.png (each atomically)."""
    from usmc import jsonio
    from usmc.writing import write_file

    path = folder / "runs.csv"
    _, rows = read_runs(path)
    unique = {int(r["run"]): r for r in rows}
    rows = [unique[i] for i in sorted(unique)]
    write_file(path, csv_lines(cols, [dict(zip(cols, cols))]) + csv_lines(cols, rows))
    summary = summarise(spec, design, rows, bisect)
    write_file(folder / "summary.json", jsonio.dumps(summary) + "\n")
    write_file(folder / "roa.png", roa_png(spec, design, rows, summary))
    return summary


def roa_png(spec: SweepSpec, design, rows: list[dict], summary: dict) -> bytes:
    """Verdict map over the first two grid axes (success fraction per cell), nominal point
    starred, one panel per controller; for one axis a strip, without a grid a histogram of the
    first varied parameter by verdict."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from usmc.synth.sim.sweep import nominal_initial

    nominal = nominal_initial(design)
    ctrls = list(spec.controllers)
    if spec.sobol or len(spec.grid) >= 3:
        fig = _projections(spec, rows, summary, nominal)
        fig.suptitle(f"{design.name}: verdicts of {len(rows)} runs, 2-D projections")
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=90)
        plt.close(fig)
        return buf.getvalue()
    fig, axes = plt.subplots(1, len(ctrls), figsize=(5 * len(ctrls), 4), squeeze=False)
    for ax, c in zip(axes[0], ctrls):
        mine = [r for r in rows if r["controller"] == c]
        ok = np.array([r["verdict"] == "ok" for r in mine], dtype=float)
        frac = summary["controllers"][c]["success_fraction"]
        ax.set_title(f"{c}: success {frac:.3f}" if frac is not None else c)
        if len(spec.grid) >= 2:
            a1, a2 = spec.grid[0], spec.grid[1]
            x = np.array([float(r[a1.name]) for r in mine])
            y = np.array([float(r[a2.name]) for r in mine])
            xs, ys = a1.values(), a2.values()
            grid = _cell_means(x, y, xs, ys, ok)
            ax.imshow(grid, origin="lower", aspect="auto", extent=_extent(xs, ys), cmap="RdYlGn", vmin=0, vmax=1)
            n1 = 0.0 if spec.relative else nominal[a1.name]
            n2 = 0.0 if spec.relative else nominal[a2.name]
            ax.plot([n1], [n2], "k*", ms=14, label="nominal")
            pts = [p for p in summary.get("refined", {}).get("points", []) if p["controller"] == c]
            if pts:
                px = [p["boundary"] if p["axis"] == a1.name else p["at"][a1.name] for p in pts]
                py = [p["boundary"] if p["axis"] == a2.name else p["at"][a2.name] for p in pts]
                ax.plot(px, py, "k.", ms=3, label="refined boundary")
            ax.set_xlabel(a1.name)
            ax.set_ylabel(a2.name)
        elif spec.grid:
            a1 = spec.grid[0]
            x = np.array([float(r[a1.name]) for r in mine])
            xs = a1.values()
            fr = [ok[x == v].mean() if np.any(x == v) else np.nan for v in xs]
            ax.scatter(xs, fr, c=fr, cmap="RdYlGn", vmin=0, vmax=1, edgecolors="k")
            ax.axvline(0.0 if spec.relative else nominal[a1.name], color="k", ls="--", label="nominal")
            for p in summary.get("refined", {}).get("points", []):
                if p["controller"] == c:
                    ax.axvline(p["boundary"], color="tab:blue", lw=0.8)
            ax.set_xlabel(a1.name)
            ax.set_ylabel("success fraction")
            ax.set_ylim(-0.05, 1.05)
        else:
            v = spec.vary[0]
            vals = np.array([float(r[v.name]) for r in mine])
            bins = np.linspace(vals.min(), vals.max(), 21) if len(vals) else 10
            ax.hist([vals[ok == 1], vals[ok == 0]], bins=bins, stacked=True, color=["tab:green", "tab:red"])
            ax.set_xlabel(v.name)
            ax.set_ylabel("runs (green ok, red diverged)")
        ax.legend(loc="best", fontsize=8) if spec.grid else None
    fig.suptitle(f"{design.name}: verdicts of {len(rows)} runs")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def _projections(spec: SweepSpec, rows: list[dict], summary: dict, nominal: dict):
    """One row of panels per controller, one panel per pair of swept names: quasi-random points
    coloured by verdict, or a grid's success fraction averaged over the other axes."""
    import itertools

    import matplotlib.pyplot as plt

    names = [a.name for a in spec.grid] + [v.name for v in spec.vary]
    pairs = list(itertools.combinations(range(len(names)), 2))[:6] or [(0, 0)]
    ctrls = list(spec.controllers)
    fig, axes = plt.subplots(
        len(ctrls), len(pairs), figsize=(max(6.0, 3.6 * len(pairs)), 3.2 * len(ctrls)), squeeze=False
    )
    for row_axes, c in zip(axes, ctrls):
        mine = [r for r in rows if r["controller"] == c]
        ok = np.array([r["verdict"] == "ok" for r in mine], dtype=float)
        vals = {n: np.array([float(r[n]) for r in mine]) for n in names}
        vf = summary["controllers"][c].get("volume_fraction") or {}
        for ax, (i, j) in zip(row_axes, pairs):
            x, y = vals[names[i]], vals[names[j]]
            if spec.sobol:
                ax.scatter(x, y, c=ok, cmap="RdYlGn", vmin=0, vmax=1, s=4, linewidths=0)
            else:
                xs, ys = spec.grid[i].values(), spec.grid[j].values()
                frac = _cell_means(x, y, xs, ys, ok)
                ax.imshow(frac, origin="lower", aspect="auto", extent=_extent(xs, ys), cmap="RdYlGn", vmin=0, vmax=1)
            if names[i] in nominal and names[j] in nominal:
                nx = 0.0 if spec.relative else nominal[names[i]]
                ny = 0.0 if spec.relative else nominal[names[j]]
                ax.plot([nx], [ny], "k*", ms=10)
            ax.set_xlabel(names[i])
            ax.set_ylabel(names[j])
            est = vf.get("estimate")
            ax.set_title(f"{c}: volume {est:.3f}" if est is not None else c, fontsize=9)
    return fig


def _cell_means(x, y, xs, ys, ok) -> np.ndarray:
    """(len(ys), len(xs)) mean of ``ok`` over the runs at each pair of grid values (NaN: none)."""
    ix = {float(v): i for i, v in enumerate(xs)}
    iy = {float(v): j for j, v in enumerate(ys)}
    total, count = np.zeros((len(ys), len(xs))), np.zeros((len(ys), len(xs)))
    cols = np.array([ix[float(v)] for v in x], dtype=int)
    rows = np.array([iy[float(v)] for v in y], dtype=int)
    np.add.at(total, (rows, cols), ok)
    np.add.at(count, (rows, cols), 1.0)
    with np.errstate(invalid="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1.0), np.nan)


def _extent(xs, ys):
    dx = (xs[1] - xs[0]) / 2 if len(xs) > 1 else 0.5
    dy = (ys[1] - ys[0]) / 2 if len(ys) > 1 else 0.5
    return (xs[0] - dx, xs[-1] + dx, ys[0] - dy, ys[-1] + dy)


__all__ = ["FIXED_COLUMNS", "RESULT_COLUMNS", "boundary", "summarise", "wilson", "write_results"]
