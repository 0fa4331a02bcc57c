"""Figures of a report.  Each takes plain data and an ``ax`` and returns the figure (STYLE 9).

With ``ax=None`` a new :class:`matplotlib.figure.Figure` with constrained layout is made, so
the functions work standalone (notebooks, tests under Agg) and inside the report's pages.
No function touches pyplot's global state.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from usmc.reports.formatting import scientific

PASS_COLOR = "#2e7d32"
FAIL_COLOR = "#c62828"
SERIES_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")
#: Values at or below this are drawn at the floor of the log-scale check chart.
LOG_FLOOR = 1e-18


def _axes(ax, size=(5.0, 3.0)):
    if ax is None:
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
    coordinate_units : mapping name -> unit, optional (radians unless given)
    """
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
    plot_inputs(res.t, res.u, [symbol_latex(u) for u in res.inputs], ["N m"] * len(res.inputs), ax=axes[n])
    plot_lyapunov(res.t, res.V, ax=axes[n + 1])
    if res.path.size:
        plot_path(res.qe[:, 0], res.qe[:, 1], res.path, ax=axes[n + 2])
    fig.suptitle(
        f"{res.design}: {res.controller} controller, {res.verdict}"
        + (f" at t = {res.t_diverged:.2f} s" if res.t_diverged is not None else "")
    )
    return fig


def simulation_png(res, dpi: int = 110) -> bytes:
    """:func:`simulation_figure` rendered to PNG bytes (Agg, no pyplot state)."""
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = simulation_figure(res)
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()
