"""Figures of a report.  Each takes plain data and an ``ax`` and returns the figure.

With ``ax=None`` a new :class:`matplotlib.figure.Figure` with constrained layout is made, so
the functions work standalone (notebooks, tests under Agg); on a report page ``ax`` is a
:class:`usmc.reports.plot.Axes`, which draws the same calls without matplotlib.  No function
touches pyplot's global state.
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


def _label(name_latex: str, unit: str) -> str:
    return f"${name_latex}$ ({unit})" if unit else f"${name_latex}$"


def plot_checks(checks, ax=None):
    """Bar chart of each verification check's |value| against its tolerance (log scale).

    Parameters
    ----------
    checks : sequence of objects with ``name, passed, value, tolerance``
        :class:`usmc.reports.data.CheckRow` or :class:`usmc.models.verify.Check`.
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib.figure.Figure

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
    ax.plot(
        tick_x,
        tick_y,
        linestyle="none",
        marker="|",
        markersize=16,
        markeredgewidth=2.2,
        color="black",
        label="tolerance",
    )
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
    ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=2, fontsize=7, frameon=False, borderaxespad=0.2)
    ax.grid(axis="x", which="major", alpha=0.3)
    return ax.figure


def plot_eigenvalues(sets: dict, ax=None):
    """Eigenvalues in the complex plane, one marker style per set.

    Parameters
    ----------
    sets : dict label -> sequence of complex, or of [re, im] pairs
        E.g. ``{"open loop": eig(A), "usmc": eig(A - B K_lin), "lqr": eig(A - B K_lqr)}``.
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    ax = _axes(ax)
    markers = ("x", "o", "s", "^", "D", "v")
    for k, (label, values) in enumerate(sets.items()):
        z = as_complex(values)
        if z.size == 0:
            continue
        z = np.where(np.abs(z.imag) <= 1e-9 * np.maximum(1.0, np.abs(z)), z.real + 0j, z)  # rounding noise
        marker, color = markers[k % len(markers)], SERIES_COLORS[k % len(SERIES_COLORS)]
        if marker in "x+":
            ax.scatter(z.real, z.imag, marker=marker, s=40, c=color, linewidths=1.4, label=label, zorder=3)
        else:
            ax.scatter(
                z.real,
                z.imag,
                marker=marker,
                s=44,
                facecolors="none",
                edgecolors=color,
                linewidths=1.3,
                label=label,
                zorder=3,
            )
    ax.axvline(0.0, color="0.5", linewidth=0.8)
    ax.axhline(0.0, color="0.5", linewidth=0.8)
    ax.set_xlabel(r"Re $\lambda$ (1/s)")
    ax.set_ylabel(r"Im $\lambda$ (1/s)")
    all_z = np.concatenate([as_complex(v) for v in sets.values()] + [np.zeros(1)])
    re = all_z.real
    if np.ptp(re) > 0 and np.max(np.abs(re)) / max(np.min(np.abs(re[np.abs(re) > 1e-9]), initial=1.0), 1e-9) > 50:
        ax.set_xscale("symlog", linthresh=1.0)
    ax.margins(x=0.06, y=0.12)
    if np.all(np.abs(all_z.imag) <= 1e-9 * np.maximum(1.0, np.abs(all_z))):
        ax.set_ylim(-1.0, 1.0)  # all real: a symmetric band instead of a zoom into rounding noise
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    return ax.figure


def as_complex(values) -> np.ndarray:
    """Complex array from complex numbers or [re, im] pairs (the gains.json form)."""
    arr = np.asarray(values)
    if arr.size == 0:
        return np.zeros(0, complex)
    if arr.ndim == 2 and arr.shape[1] == 2 and not np.iscomplexobj(arr):
        return arr[:, 0] + 1j * arr[:, 1]
    return arr.astype(complex).ravel()


def plot_tracking(t, actual, desired, name_latex: str, unit: str, ax=None, label="actual", t_diverged=None):
    """One coordinate against its desired path.

    Parameters
    ----------
    t : (N,) array [s]
    actual, desired : (N,) arrays
    name_latex : str
        Mathtext symbol of the coordinate (``\\psi_{r}``).
    unit : str
    ax : matplotlib Axes, optional
    t_diverged : float, optional
        Marked with a vertical line.

    Returns
    -------
    matplotlib.figure.Figure
    """
    ax = _axes(ax)
    ax.plot(t, actual, color=SERIES_COLORS[0], linewidth=1.8, alpha=0.85, label=label)
    ax.plot(t, desired, color="black", linestyle="--", linewidth=0.9, label="desired")  # on top: stays visible
    if t_diverged is not None:
        ax.axvline(t_diverged, color=FAIL_COLOR, linewidth=0.8, linestyle=":", label="diverged")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(_label(name_latex, unit))
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    return ax.figure


def plot_inputs(t, u, names_latex, units, ax=None):
    """Inputs over time.

    Parameters
    ----------
    t : (N,) array [s]
    u : (N, m) array
    names_latex, units : sequences of str, one per input
    ax : matplotlib Axes, optional
    """
    ax = _axes(ax)
    u = np.asarray(u).reshape(len(t), -1)
    for j in range(u.shape[1]):
        ax.plot(t, u[:, j], color=SERIES_COLORS[j % 6], linewidth=1.1, label=f"${names_latex[j]}$")
    ax.set_xlabel("t (s)")
    same = len(set(units)) == 1
    ax.set_ylabel(f"input ({units[0]})" if same and units else "input")
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    return ax.figure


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
    _fit_first(ax, runs, desired)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=6.5, loc="best")
    ax.grid(alpha=0.3)
    return ax.figure


#: Other runs may span this many times the first run's range before the axis is fitted to the first.
FIT_FACTOR = 3.0


def _fit_first(ax, runs, desired) -> None:
    """Fit the y-axis to the first run (and the command) when another run, a diverging baseline,
    would flatten it; a note in the axes says so."""
    if len(runs) < 2:
        return
    first = [np.asarray(runs[0][2], float)] + ([np.asarray(desired[1], float)] if desired is not None else [])
    values = np.concatenate([v[np.isfinite(v)] for v in first])
    others = np.concatenate([np.asarray(v, float)[np.isfinite(np.asarray(v, float))] for _, _, v in runs[1:]])
    if values.size == 0 or others.size == 0:
        return
    lo, hi = float(values.min()), float(values.max())
    span = max(hi - lo, 1e-9, 0.05 * max(abs(lo), abs(hi)))
    if others.min() >= lo - FIT_FACTOR * span and others.max() <= hi + FIT_FACTOR * span:
        return
    ax.set_ylim(lo - 0.15 * span, hi + 0.15 * span)
    ax.annotate(
        f"axis fitted to {runs[0][0]}; other runs leave it",
        (0.01, 0.02),
        xycoords="axes fraction",
        fontsize=6.0,
        color="0.3",
    )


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

    Returns
    -------
    (figure, peak) : the figure and the clipped peak (None when nothing is clipped)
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
        ax.annotate(
            f"axis clipped: initial peak {peak:.4g}",
            (0.99, 0.02),
            xycoords="axes fraction",
            ha="right",
            va="bottom",
            fontsize=6.5,
            color="0.3",
        )
    ax.set_xlabel("t (s)")
    same = len(set(units)) == 1
    ax.set_ylabel(f"{controller} input ({units[0]})" if same and units else f"{controller} input")
    ax.legend(fontsize=6.5, loc="upper right")
    ax.grid(alpha=0.3)
    return ax.figure, peak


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
    if len(runs) > 1:
        ref = [np.column_stack([runs[0][1], runs[0][2]])] + (
            [np.asarray(desired)] if desired is not None and np.size(desired) else []
        )
        pts = np.vstack([p[np.all(np.isfinite(p), axis=1)] for p in ref])
        others = np.vstack([np.column_stack([x, y]) for _, x, y in runs[1:]])
        others = others[np.all(np.isfinite(others), axis=1)]
        if pts.size and others.size:
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            span = np.maximum(hi - lo, 1e-6)
            if np.any(others.min(axis=0) < lo - FIT_FACTOR * span) or np.any(
                others.max(axis=0) > hi + FIT_FACTOR * span
            ):
                ax.set_xlim(lo[0] - 0.1 * span[0], hi[0] + 0.1 * span[0])
                ax.set_ylim(lo[1] - 0.1 * span[1], hi[1] + 0.1 * span[1])
                ax.annotate(
                    f"axes fitted to {runs[0][0]}; other runs leave them",
                    (0.01, 0.02),
                    xycoords="axes fraction",
                    fontsize=6.0,
                    color="0.3",
                )
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=6.5, loc="best")
    ax.grid(alpha=0.3)
    return ax.figure


def plot_sweep(values, label: str, ax=None):
    """Histogram of one metric over the runs of a sweep."""
    ax = _axes(ax)
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size:
        ax.hist(v, bins=min(30, max(5, int(np.sqrt(v.size)))), color=SERIES_COLORS[0], alpha=0.8)
    ax.set_xlabel(label)
    ax.set_ylabel("runs")
    ax.grid(alpha=0.3)
    return ax.figure


def plot_lyapunov(t, V, ax=None):
    """V(t) = 1/2 s^T M s of the USMC sliding vector (log scale when positive)."""
    ax = _axes(ax)
    V = np.asarray(V, float)
    ok = np.isfinite(V)
    ax.plot(np.asarray(t)[ok], V[ok], color=SERIES_COLORS[3], linewidth=1.2)
    if np.any(ok) and np.all(V[ok] > 0):
        ax.set_yscale("log")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(r"$V = s^{T} M s\,/\,2$ (J)")
    ax.grid(alpha=0.3)
    return ax.figure


def plot_path(X, Y, desired=None, ax=None, desired_label="desired path", label="actual"):
    """The planar path (X, Y) of a non-holonomic design, with the desired one.

    Parameters
    ----------
    X, Y : (N,) arrays [m]
    desired : (N, 2) array, optional
    """
    ax = _axes(ax)
    ax.plot(X, Y, color=SERIES_COLORS[0], linewidth=1.8, alpha=0.85, label=label)
    if desired is not None and np.size(desired):
        d = np.asarray(desired)
        ax.plot(d[:, 0], d[:, 1], color="black", linestyle="--", linewidth=0.9, label=desired_label)
    ax.plot(X[:1], Y[:1], marker="o", color=SERIES_COLORS[0], linestyle="none", markersize=4, label="start")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    return ax.figure


def simulation_figure(res, coordinate_units=None):
    """One figure of a run: each coordinate against its desired path, inputs, V(t), XY path.

    Parameters
    ----------
    res : usmc.synth.sim.runner.SimulationResult
    coordinate_units : mapping name -> unit, optional (coordinates in rad and inputs in N m unless given)
    """
    from matplotlib.figure import Figure

    from usmc.reports.latex import symbol_latex

    n = res.desired.shape[1]
    panels = n + 2 + (1 if res.path.size else 0)
    cols = 2
    rows = (panels + 1) // 2
    fig = Figure(figsize=(10.0, 2.6 * rows), layout="constrained")
    axes = [fig.add_subplot(rows, cols, i + 1) for i in range(panels)]
    units = dict(coordinate_units or {})
    for i in range(n):
        name = res.state[i]
        plot_tracking(
            res.t,
            res.x[:, i],
            res.desired[:, i],
            symbol_latex(name),
            units.get(name, "rad"),
            ax=axes[i],
            t_diverged=res.t_diverged,
        )
    input_units = [units.get(u, "N m") for u in res.inputs]
    plot_inputs(res.t, res.u, [symbol_latex(u) for u in res.inputs], input_units, ax=axes[n])
    plot_lyapunov(res.t, res.V, ax=axes[n + 1])
    if res.path.size:
        plot_path(res.qe[:, 0], res.qe[:, 1], res.path, ax=axes[n + 2])
    fig.suptitle(
        f"{res.design}: {res.controller} controller, {res.verdict}"
        + (f" at t = {res.t_diverged:.2f} s" if res.t_diverged is not None else "")
    )
    return fig


def simulation_png(res, units=None, dpi: int = 110) -> bytes:
    """:func:`simulation_figure` rendered to PNG bytes (Agg, no pyplot state); ``units`` by name."""
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = simulation_figure(res, units)
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()
