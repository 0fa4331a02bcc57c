"""Survival boundaries along grid lines by bisection, reusing the grid's finished runs.

A grid line is one axis with every other axis fixed at one of its grid values.  Along a line,
each pair of neighbouring grid values whose verdicts differ (one run ``ok``, the other not)
brackets a crossing of the survival boundary.  Every bracket [inside, outside] is halved,
all brackets of the sweep together (one batched call per round), until its width is at most
the tolerance: ceil(log2(step / tol)) rounds, i.e. that many runs per crossing on top of the
grid.  The boundary point is the midpoint of the final bracket, within tol / 2 of a crossing
inside it (of the only one if the verdict changes once between the two grid values).
"""

from __future__ import annotations

import math

import numpy as np

from usmc.synth.sim.sweep import SweepSpec, run_chunk


def crossings(spec: SweepSpec, rows: list[dict]) -> list[dict]:
    """The brackets of the grid: controller, axis, the fixed values of the other axes, inside and
    outside (neighbouring grid values, the first surviving)."""
    out = []
    names = [a.name for a in spec.grid]
    for c in spec.controllers:
        ok = {tuple(float(r[n]) for n in names): r["verdict"] == "ok" for r in rows if r["controller"] == c}
        for i, axis in enumerate(spec.grid):
            values = [float(v) for v in axis.values()]
            others = [[float(v) for v in a.values()] for j, a in enumerate(spec.grid) if j != i]
            for fixed in _product(others):
                line = [ok.get(fixed[:i] + (v,) + fixed[i:]) for v in values]
                for k in range(len(values) - 1):
                    a, b = line[k], line[k + 1]
                    if a is None or b is None or a == b:
                        continue
                    inside, outside = (values[k], values[k + 1]) if a else (values[k + 1], values[k])
                    at = {n: v for n, v in zip((n for j, n in enumerate(names) if j != i), fixed)}
                    out.append({"controller": c, "axis": axis.name, "at": at, "inside": inside, "outside": outside})
    return out


def _product(lists: list[list[float]]) -> list[tuple]:
    import itertools

    return list(itertools.product(*lists))


def refine(spec: SweepSpec, rows: list[dict], tol: float) -> dict:
    """Bisect every bracket of :func:`crossings` to width <= tol (module docstring).

    Returns ``{"tolerance", "grid_runs", "runs", "points": [{controller, axis, at, boundary,
    bracket: [inside, outside]}]}`` where ``runs`` counts the bisection runs.
    """
    brackets = crossings(spec, rows)
    n_runs = 0
    while True:
        active = [b for b in brackets if abs(b["outside"] - b["inside"]) > tol]
        if not active:
            break
        planned = []
        for k, b in enumerate(active):
            mid = 0.5 * (b["inside"] + b["outside"])
            planned.append({"run": k, "controller": b["controller"], **b["at"], b["axis"]: mid})
        results = run_chunk(spec, planned)
        n_runs += len(planned)
        for b, p, r in zip(active, planned, results):
            b["inside" if r["verdict"] == "ok" else "outside"] = p[b["axis"]]
    points = [
        {
            "controller": b["controller"],
            "axis": b["axis"],
            "at": b["at"],
            "boundary": 0.5 * (b["inside"] + b["outside"]),
            "bracket": [b["inside"], b["outside"]],
        }
        for b in brackets
    ]
    return {"tolerance": tol, "grid_runs": len(rows), "runs": n_runs, "points": points}


def rounds(step: float, tol: float) -> int:
    """Bisection runs per crossing for a grid step and tolerance: ceil(log2(step / tol))."""
    return max(0, math.ceil(np.log2(step / tol) - 1e-12))
