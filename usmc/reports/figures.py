"""Figures of a report.  Each takes plain data and an ``ax`` and returns the figure.

With ``ax=None`` a new :class:`matplotlib.figure.Figure` with constrained layout is made, so
the functions work standalone (notebooks, tests under Agg); the report passes the Axes of its
own figure (:mod:`usmc.reports.render`).  No function touches pyplot's global state.  Keys
sit above the axes and notes below them, never over the data.
"""

from __future__ import annotations

import numpy as np

from usmc.reports.formatting import scientific

PASS_COLOR = "#2e7d32"
FAIL_COLOR = "#c62828"
SERIES_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")
#: Values at or below this are drawn at the floor of the log-scale check chart.
LOG_FLOOR = 1e-18


def _axes(ax, size=(5.0, 3.0)):
    if ax is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=size, layout="constrained")
        ax = fig.add_subplot()
    return ax


def finish(ax, ncol: int | None = None, fontsize: float = 7.0, grid: str | None = "both"):
    """The key above the axes (:func:`key_above`), a light grid (on ``grid``'s axes, none for
    None); the figure."""
    key_above(ax, ncol, fontsize)
    if grid:
        ax.grid(axis=grid, alpha=0.3)
    return ax.figure


def key_above(ax, ncol: int | None = None, fontsize: float = 7.0) -> None:
    """The legend above the axes, in one row when it fits (outside the data)."""
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return
    ax.legend(
        loc="lower left",
        bbox_to_anchor=(0.0, 1.01),
        ncol=ncol or min(len(labels), 3),
        fontsize=fontsize,
        frameon=False,
        borderaxespad=0.1,
        handlelength=1.8,
        columnspacing=1.0,
    )


def note_below(ax, text: str) -> None:
    """A note under the axes' x label (outside the data)."""
    ax.set_xlabel(f"{ax.get_xlabel()}\n{text}" if ax.get_xlabel() else text)


def plot_checks(checks, ax=None):
    """Bar chart of each verification check's |value| against its tolerance (log scale).

    Parameters
    ----------
    checks : sequence of objects with ``name, passed, value, tolerance``
        :class:`usmc.models.verify.Check`.

    Notes
    -----
    Bars are green when the check passed, red otherwise; the tolerance is a black tick.  A
    check whose value must exceed its tolerance (``mass_matrix_pd``: min eigenvalue > 0) has no
    tick when the tolerance is 0 and is labelled "> 0"; a value of exactly 0 sits at the floor.
    """
    ax = _axes(ax)
    names = [c.name for c in checks]
    y = np.arange(len(checks))[::-1]
    values = np.array([max(abs(float(c.value)), LOG_FLOOR) if np.isfinite(c.value) else 1e3 for c in checks])
    tols = [float(c.tolerance) for c in checks]
    colors = [PASS_COLOR if c.passed else FAIL_COLOR for c in checks]
    ax.barh(y, values, left=LOG_FLOOR * 0.1, color=colors, height=0.55, label="|value|")
    ax.set_xscale("log")
    tick_y = [yy for yy, t in zip(y, tols) if t > 0]
    tick_x = [t for t in tols if t > 0]
    ax.plot(tick_x, tick_y, "|", markersize=16, markeredgewidth=2.2, color="black", label="tolerance")
    finite = [v for v in list(values) + tick_x if v > 0]
    lo = max(min(finite) / 100.0, LOG_FLOOR * 0.1)
    hi = max(finite)
    for yy, c, v, t in zip(y, checks, values, tols):
        note = ("> " + scientific(t)) if c.name == "mass_matrix_pd" else ("<= " + scientific(t))
        ax.annotate(f"{scientific(c.value)} ({note})", (max(v, t) * 4.0, yy), va="center", fontsize=7)
    ax.set_yticks(y, names)
    ax.set_ylim(-0.6, len(checks) - 0.4)
    ax.set_xlim(lo, hi * 1e7)
    ax.set_xlabel("|value| and tolerance (log scale; units of each check, see table)")
    return finish(ax, ncol=2, grid="x")


def _points(ax, z, marker: str, color: str, label: str, size: float | None = None, width: float | None = None):
    """Complex numbers as markers above the grid: ``x`` and ``+`` drawn in ``color``, other
    markers hollow with a ``color`` edge."""
    if marker in "x+":
        style = dict(c=color, s=size or 40, linewidths=width or 1.4)
    else:
        style = dict(facecolors="none", edgecolors=color, s=size or 44, linewidths=width or 1.3)
    ax.scatter(z.real, z.imag, marker=marker, label=label, zorder=3, **style)


def plot_eigenvalues(sets: dict, ax=None):
    """Eigenvalues in the complex plane, one marker style per set.

    Parameters
    ----------
    sets : dict label -> sequence of complex, or of [re, im] pairs
        E.g. ``{"open loop": eig(A), "usmc": eig(A - B K_lin), "lqr": eig(A - B K_lqr)}``.
    """
    ax = _axes(ax)
    markers = ("x", "o", "s", "^", "D", "v")
    for k, (label, values) in enumerate(sets.items()):
        z = as_complex(values)
        if z.size == 0:
            continue
        z = np.where(np.abs(z.imag) <= 1e-9 * np.maximum(1.0, np.abs(z)), z.real + 0j, z)  # rounding noise
        _points(ax, z, markers[k % len(markers)], SERIES_COLORS[k % len(SERIES_COLORS)], label)
    ax.axvline(0.0, color="0.5", linewidth=0.8)
    ax.axhline(0.0, color="0.5", linewidth=0.8)
    ax.set(xlabel=r"Re $\lambda$ (1/s)", ylabel=r"Im $\lambda$ (1/s)")
    all_z = np.concatenate([as_complex(v) for v in sets.values()] + [np.zeros(1)])
    re = all_z.real
    if np.ptp(re) > 0 and np.max(np.abs(re)) / max(np.min(np.abs(re[np.abs(re) > 1e-9]), initial=1.0), 1e-9) > 50:
        ax.set_xscale("symlog", linthresh=1.0)
    ax.margins(x=0.06, y=0.12)
    if np.all(np.abs(all_z.imag) <= 1e-9 * np.maximum(1.0, np.abs(all_z))):
        ax.set_ylim(-1.0, 1.0)  # all real: a symmetric band instead of a zoom into rounding noise
    return finish(ax)


def plot_sampled_eigenvalues(rate: float, values, ax=None):
    """Eigenvalues of the sampled (ZOH) loop in the z-plane, with the unit circle: a sampled
    loop is stable when every eigenvalue lies inside it.

    Parameters
    ----------
    rate : float
        The sample rate [Hz] (in the legend).
    values : sequence of complex, or of [re, im] pairs
    """
    ax = _axes(ax)
    z = as_complex(values)
    w = np.linspace(0.0, 2.0 * np.pi, 361)
    ax.plot(np.cos(w), np.sin(w), color="0.35", linewidth=0.9, label="unit circle")
    inside = np.abs(z) < 1.0
    _points(ax, z[inside], "o", SERIES_COLORS[0], f"inside (stable) at {rate:g} Hz", size=40)
    if np.any(~inside):
        _points(ax, z[~inside], "x", FAIL_COLOR, "on or outside (unstable)", size=44, width=1.5)
    ax.axhline(0.0, color="0.6", linewidth=0.6)
    ax.axvline(0.0, color="0.6", linewidth=0.6)
    r = max(1.1, float(np.max(np.abs(z), initial=0.0)) * 1.1)
    ax.set(xlim=(-r, r), ylim=(-r, r), aspect="equal", xlabel="Re z", ylabel="Im z")
    return finish(ax, ncol=1)


def as_complex(values) -> np.ndarray:
    """Complex array from complex numbers or [re, im] pairs (the gains.json form)."""
    arr = np.asarray(values)
    if arr.size == 0:
        return np.zeros(0, complex)
    if arr.ndim == 2 and arr.shape[1] == 2 and not np.iscomplexobj(arr):
        return arr[:, 0] + 1j * arr[:, 1]
    return arr.astype(complex).ravel()


#: Line style per controller: the USMC run bold, baselines thinner and dashed-dotted.
STYLES = {
    "usmc": dict(color=SERIES_COLORS[0], linewidth=1.6),
    "linear": dict(color=SERIES_COLORS[1], linewidth=1.0, linestyle="-."),
    "pfl-collocated": dict(color=SERIES_COLORS[2], linewidth=1.0, linestyle=":"),
    "pfl-noncollocated": dict(color=SERIES_COLORS[4], linewidth=1.0, linestyle=(0, (5, 2))),
    "adaptive": dict(color=SERIES_COLORS[3], linewidth=1.3),
}


def _style(name: str) -> dict:
    return dict(STYLES.get(name, dict(color=SERIES_COLORS[5], linewidth=1.0)))


def plot_compare(runs, ylabel: str, ax=None, desired=None, t_diverged=None, zero_line=False):
    """One quantity over time for several controllers, with the command dashed in black.

    Parameters
    ----------
    runs : sequence of (controller, t, values)
    ylabel : str
    desired : (t, values), optional
        The command, drawn on top.
    t_diverged : dict controller -> float, optional
        Marked with a dotted vertical line in the controller's colour.
    zero_line : bool
        A thin line at 0 (for errors).
    """
    ax = _axes(ax)
    for name, t, v in runs:
        ax.plot(t, v, label=name, **_style(name))
    if desired is not None:
        ax.plot(desired[0], desired[1], color="black", linestyle="--", linewidth=0.9, label="command")
    for name, td in (t_diverged or {}).items():
        if td is not None:
            ax.axvline(td, color=_style(name)["color"], linewidth=0.8, linestyle=":")
    if zero_line:
        ax.axhline(0.0, color="0.5", linewidth=0.6)
    ax.set_xlabel("t (s)")
    _fit_first(ax, runs, desired)
    ax.set_ylabel(ylabel)
    return finish(ax, fontsize=6.5)


#: Other runs may span this many times the first run's range before the axis is fitted to the first.
FIT_FACTOR = 3.0


def _fit_first(ax, runs, desired) -> None:
    """Fit the y-axis to the first run (and the command) when another run, a diverging baseline,
    would flatten it; a note under the axes says so."""
    if len(runs) > 1:
        first = [np.asarray(runs[0][2], float)] + ([np.asarray(desired[1], float)] if desired is not None else [])
        others = [np.asarray(v, float) for _, _, v in runs[1:]]
        if _fit(ax, [v[:, None] for v in first], [v[:, None] for v in others], 0.15):
            note_below(ax, f"axis fitted to {runs[0][0]}; other runs leave it")


def _fit(ax, first, others, pad: float) -> bool:
    """Limit the axes to the points ``first`` (arrays (N, k): k = 1 the y-axis, k = 2 x and y),
    padded by ``pad`` of their span, when ``others`` leave them by more than
    :data:`FIT_FACTOR` spans; whether it did."""
    pts, rest = (np.vstack(a) for a in (first, others))
    pts, rest = (a[np.all(np.isfinite(a), axis=1)] for a in (pts, rest))
    if pts.size == 0 or rest.size == 0:
        return False
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = np.maximum(hi - lo, np.maximum(1e-9, 0.05 * np.maximum(abs(lo), abs(hi))))
    if np.all(rest.min(axis=0) >= lo - FIT_FACTOR * span) and np.all(rest.max(axis=0) <= hi + FIT_FACTOR * span):
        return False
    limits = [(a - pad * s, b + pad * s) for a, b, s in zip(lo, hi, span)]
    if len(limits) == 2:
        ax.set_xlim(*limits[0])
    ax.set_ylim(*limits[-1])
    return True


def transient_limits(t, values, fraction: float = 0.05):
    """y-limits that show the signal after its initial transient: the range over t >= fraction * t_end
    (padded 10 %), and the peak of the transient when it lies outside (else None).

    Returns
    -------
    (lo, hi, peak) : floats, peak None when nothing is clipped
    """
    t = np.asarray(t, float)
    v = np.asarray(values, float).reshape(len(t), -1)
    finite = np.isfinite(v)
    if len(t) < 4 or not finite.any():
        return None
    late = t >= t[0] + fraction * (t[-1] - t[0])
    tail = v[late][np.isfinite(v[late])]
    if tail.size == 0:
        return None
    lo, hi = float(np.min(tail)), float(np.max(tail))
    pad = 0.1 * max(hi - lo, 1e-12 + 0.05 * max(abs(lo), abs(hi)))
    lo, hi = lo - pad, hi + pad
    full = v[finite]
    peak = float(full[np.argmax(np.abs(full))])
    if lo <= peak <= hi or (hi - lo) > 0.5 * (float(np.max(full)) - float(np.min(full))):
        return None
    return lo, hi, peak


def plot_inputs_clipped(t, u, names_latex, units, ax=None, limits=None, controller="usmc"):
    """Inputs over time, the initial transient clipped when it would hide the rest (noted in the axes).

    Parameters
    ----------
    t : (N,) array [s]
    u : (N, m) array
    names_latex, units : sequences of str, one per input
    limits : (lo, hi), optional
        Input limits, drawn as grey lines (the duty cycle's +-1).
    """
    ax = _axes(ax)
    u = np.asarray(u).reshape(len(t), -1)
    for j in range(u.shape[1]):
        ax.plot(t, u[:, j], color=SERIES_COLORS[j % 6], linewidth=1.0, label=f"${names_latex[j]}$")
    if limits is not None:
        for v in limits:
            ax.axhline(v, color="0.35", linewidth=0.9, linestyle="--")
    clip = transient_limits(t, u)
    peak = None
    if clip is not None:
        lo, hi, peak = clip
        if limits is not None:
            lo, hi = min(lo, limits[0] * 1.05), max(hi, limits[1] * 1.05)
        ax.set_ylim(lo, hi)
    ax.set_xlabel("t (s)")
    if peak is not None:
        note_below(ax, f"axis clipped: initial peak {peak:.4g}")
    same = len(set(units)) == 1
    ax.set_ylabel(f"{controller} input ({units[0]})" if same and units else f"{controller} input")
    return finish(ax, fontsize=6.5)


def plot_paths(runs, desired=None, ax=None, desired_label="desired path"):
    """Planar paths (X, Y) of several controllers, with the desired path dashed.

    Parameters
    ----------
    runs : sequence of (controller, X, Y)
    desired : (N, 2) array, optional
    """
    ax = _axes(ax)
    for name, X, Y in runs:
        ax.plot(X, Y, label=name, **_style(name))
    if desired is not None and np.size(desired):
        d = np.asarray(desired)
        ax.plot(d[:, 0], d[:, 1], color="black", linestyle="--", linewidth=0.9, label=desired_label)
    if runs:
        _, X, Y = runs[0]
        ax.plot(X[:1], Y[:1], marker="o", color="black", linestyle="none", markersize=3.5, label="start")
    has_desired = desired is not None and np.size(desired)
    first = [np.column_stack([runs[0][1], runs[0][2]])] + ([np.asarray(desired)] if has_desired else [])
    fitted = len(runs) > 1 and _fit(ax, first, [np.column_stack([x, y]) for _, x, y in runs[1:]], 0.1)
    ax.set_xlabel("X (m)")
    if fitted:
        note_below(ax, f"axes fitted to {runs[0][0]}; other runs leave them")
    ax.set_ylabel("Y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    return finish(ax, fontsize=6.5)


def plot_sweep(values, label: str, ax=None):
    """Histogram of one metric over the runs of a sweep."""
    ax = _axes(ax)
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size:
        ax.hist(v, bins=min(30, max(5, int(np.sqrt(v.size)))), color=SERIES_COLORS[0], alpha=0.8)
    ax.set(xlabel=label, ylabel="runs")
    return finish(ax)


def plot_survival_line(values, survived, name: str, nominal=None, bounds=(), ax=None, title: str = ""):
    """Verdict against the varied value of a one-axis sweep: survived (1) or diverged (0) per
    grid value, the nominal value dashed and the boundaries found dotted.

    Parameters
    ----------
    values : (N,) array
        Grid values.
    survived : (N,) array of 0/1 (or the fraction of runs that survived at each value)
    name : str
        The varied name (axis label).
    nominal : float, optional
    bounds : sequence of float
        Survival boundaries (the midpoints of the bisected brackets).
    """
    ax = _axes(ax)
    v, ok = np.asarray(values, float), np.asarray(survived, float)
    order = np.argsort(v)
    ax.step(v[order], ok[order], where="mid", color="0.5", linewidth=0.8)
    ax.scatter(v[ok >= 0.5], ok[ok >= 0.5], color=PASS_COLOR, s=18, zorder=3, label="survived")
    ax.scatter(v[ok < 0.5], ok[ok < 0.5], color=FAIL_COLOR, marker="x", s=22, zorder=3, label="diverged")
    if nominal is not None:
        ax.axvline(nominal, color="black", linestyle="--", linewidth=0.9, label="nominal")
    for k, b in enumerate(bounds):
        ax.axvline(b, color=SERIES_COLORS[3], linestyle=":", linewidth=1.2, label="boundary" if k == 0 else None)
    ax.set_ylim(-0.15, 1.15)
    ax.set_yticks([0.0, 1.0], ["diverged", "survived"])
    ax.set_xlabel(name)
    if title:
        ax.set_title(title, fontsize=8, loc="left", pad=16)
    return finish(ax, ncol=4, fontsize=6.5)


def plot_survival_map(xs, ys, grid, names, nominal=None, ax=None, title: str = ""):
    """Survival over a two-axis grid: green where the run survived, red where it diverged
    (the fraction that survived per cell where several runs share it), the boundary between
    them drawn as the 0.5 contour, the nominal point starred.

    Parameters
    ----------
    xs, ys : (nx,), (ny,) arrays
        Grid values of the two axes.
    grid : (ny, nx) array
        Fraction of the runs at each point that survived (nan where none ran).
    names : (str, str)
    nominal : (float, float), optional
    """
    ax = _axes(ax)
    xs, ys, g = np.asarray(xs, float), np.asarray(ys, float), np.asarray(grid, float)
    ax.pcolormesh(xs, ys, g, cmap="RdYlGn", vmin=0.0, vmax=1.0, shading="nearest")
    if len(xs) > 1 and len(ys) > 1 and np.nanmin(g) < 0.5 < np.nanmax(g):
        ax.contour(xs, ys, np.nan_to_num(g, nan=0.0), levels=[0.5], colors="black", linewidths=1.2)
        ax.plot([], [], color="black", linewidth=1.2, label="boundary")
    if nominal is not None:
        ax.plot([nominal[0]], [nominal[1]], marker="*", color="black", markersize=10, linestyle="none", label="nominal")
    ax.set(xlabel=names[0], ylabel=names[1])
    if title:
        ax.set_title(title, fontsize=8, loc="left", pad=16)
    return finish(ax, ncol=2, fontsize=6.5, grid=None)


def plot_lyapunov(t, V, ax=None):
    """V(t) = 1/2 s^T M s of the USMC sliding vector (log scale when positive)."""
    ax = _axes(ax)
    V = np.asarray(V, float)
    ok = np.isfinite(V)
    ax.plot(np.asarray(t)[ok], V[ok], color=SERIES_COLORS[3], linewidth=1.2)
    if np.any(ok) and np.all(V[ok] > 0):
        ax.set_yscale("log")
    ax.set(xlabel="t (s)", ylabel=r"$V = s^{T} M s\,/\,2$ (J)")
    return finish(ax)
