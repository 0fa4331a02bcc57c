"""Plot axes for report pages, drawn straight into the page's PDF content.

:class:`Axes` implements the part of matplotlib's ``Axes`` interface that the report's figures
use (``plot``, ``scatter``, ``barh``, ``hist``, ``axhline``/``axvline``, ``annotate``, limits,
linear/log/symlog scales, equal aspect, ``legend``, ``grid``), so that the functions of
:mod:`usmc.reports.figures` draw the same figure into a matplotlib ``Axes`` (notebooks,
``Run.plot()``) or onto a report page, where no plotting library is imported.  Ticks and their
labels follow matplotlib's defaults (:mod:`usmc.reports.ticks`); sizes are the report's
(tick labels 7.5 pt, axis labels 8.5 pt, keys 7 pt).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usmc.reports import ticks
from usmc.reports.canvas import PT, Content
from usmc.reports.marks import LEGEND_SIZE, Artist, Legend, dash, markers
from usmc.reports.typeset import measure, parse

TICK_SIZE = 7.5
LABEL_SIZE = 8.5
TICK_LEN = 3.5
TICK_PAD = 3.5
LABEL_PAD = 4.0
SPINE = 0.8
GRID = "#b0b0b0"
CYCLE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")


@dataclass
class _Scale:
    kind: str = "linear"
    linthresh: float = 1.0

    def forward(self, v):
        v = np.asarray(v, float)
        if self.kind == "log":
            with np.errstate(divide="ignore", invalid="ignore"):
                return np.where(v > 0, np.log10(np.where(v > 0, v, 1.0)), np.nan)
        if self.kind == "symlog":
            return ticks.symlog_transform(v, self.linthresh)
        return v


class Axes:
    """Plot axes on a :class:`usmc.reports.canvas.Page` (the matplotlib subset the report uses).

    Parameters
    ----------
    page : Page
        The page it is drawn on (the axes adds itself to ``page.axes``).
    box : (x, y_top, width, height)
        The axes' frame in inches from the page's top left.
    """

    def __init__(self, page, box):
        page.axes.append(self)
        self.figure = page
        self.box = tuple(box)
        self.artists: list[Artist] = []
        self.notes: list[tuple] = []  # annotate: (text, x, y, coords, ha, va, size, color)
        self._xlabel = self._ylabel = ""
        self._xlim: tuple | None = None
        self._ylim: tuple | None = None
        self._scale = {"x": _Scale(), "y": _Scale()}
        self._margins = {"x": 0.05, "y": 0.05}
        self._aspect_equal = False
        self._yticks: tuple | None = None
        self._grid: dict | None = None
        self._legend: Legend | None = None
        self._visible = True
        self._cycle = 0

    # ----------------------------------------------------------- matplotlib-style setters
    def _next_color(self) -> str:
        color = CYCLE[self._cycle % len(CYCLE)]
        self._cycle += 1
        return color

    def plot(
        self,
        x,
        y,
        color=None,
        linewidth=1.5,
        linestyle="-",
        alpha=1.0,
        label=None,
        marker=None,
        markersize=6.0,
        markeredgewidth=1.0,
        zorder=2.0,
        **_,
    ):
        a = Artist(
            "line",
            np.asarray(x, float).ravel(),
            np.asarray(y, float).ravel(),
            color or self._next_color(),
            linewidth,
            linestyle,
            alpha,
            label,
            marker,
            markersize,
            markeredgewidth,
            zorder=zorder,
        )
        self.artists.append(a)
        return [a]

    def scatter(
        self,
        x,
        y,
        marker="o",
        s=36.0,
        c=None,
        linewidths=1.0,
        label=None,
        zorder=1.0,
        facecolors=None,
        edgecolors=None,
        **_,
    ):
        color = edgecolors or c or self._next_color()
        face = "none" if facecolors == "none" else (facecolors or color)
        a = Artist(
            "line",
            np.asarray(x, float).ravel(),
            np.asarray(y, float).ravel(),
            color,
            linewidths,
            "none",
            1.0,
            label,
            marker,
            float(np.sqrt(s)),
            linewidths,
            face,
            zorder,
        )
        self.artists.append(a)
        return a

    def barh(self, y, width, left=0.0, color=None, height=0.8, label=None, **_):
        y = np.asarray(y, float).ravel()
        w = np.asarray(width, float).ravel()
        base = np.broadcast_to(np.asarray(left, float), w.shape).astype(float)
        colors = list(color) if isinstance(color, (list, tuple)) else [color or self._next_color()] * w.size
        a = Artist("bars", base + w, y, colors[0], label=label, zorder=1.0, colors=colors, base=base, thick=height)
        self.artists.append(a)
        return a

    def hist(self, values, bins=10, color=None, alpha=1.0, **_):
        counts, edges = np.histogram(np.asarray(values, float), bins=bins)
        mids = (edges[:-1] + edges[1:]) / 2
        color = color or self._next_color()
        a = Artist(
            "bars",
            mids,
            counts.astype(float),
            color,
            alpha=alpha,
            zorder=1.0,
            colors=[color] * counts.size,
            base=np.zeros(counts.size),
            thick=float(edges[1] - edges[0]),
            horizontal=False,
        )
        self.artists.append(a)
        return counts, edges, a

    def axhline(self, y=0.0, color="black", linewidth=1.5, linestyle="-", label=None, **_):
        a = Artist("hline", np.array([np.nan]), np.array([float(y)]), color, linewidth, linestyle, label=label)
        self.artists.append(a)
        return a

    def axvline(self, x=0.0, color="black", linewidth=1.5, linestyle="-", label=None, **_):
        a = Artist("vline", np.array([float(x)]), np.array([np.nan]), color, linewidth, linestyle, label=label)
        self.artists.append(a)
        return a

    def annotate(self, text, xy, xycoords="data", ha="left", va="baseline", fontsize=None, color="black", **_):
        self.notes.append((text, float(xy[0]), float(xy[1]), xycoords, ha, va, float(fontsize or 9.0), color))

    def set_xlabel(self, s):
        self._xlabel = s

    def set_ylabel(self, s):
        self._ylabel = s

    def get_xlabel(self):
        return self._xlabel

    def get_ylabel(self):
        return self._ylabel

    def set_xlim(self, lo, hi=None):
        self._xlim = (float(lo), float(hi)) if hi is not None else tuple(map(float, lo))

    def set_ylim(self, lo, hi=None):
        self._ylim = (float(lo), float(hi)) if hi is not None else tuple(map(float, lo))

    def get_xlim(self):
        return self._limits("x")

    def get_ylim(self):
        return self._limits("y")

    def set_xscale(self, kind, linthresh=1.0, **_):
        self._scale["x"] = _Scale(kind, linthresh)

    def set_yscale(self, kind, linthresh=1.0, **_):
        self._scale["y"] = _Scale(kind, linthresh)

    def get_xscale(self):
        return self._scale["x"].kind

    def get_yscale(self):
        return self._scale["y"].kind

    def margins(self, x=None, y=None):
        if x is not None:
            self._margins["x"] = x
        if y is not None:
            self._margins["y"] = y

    def set_aspect(self, aspect, adjustable="datalim", **_):
        self._aspect_equal = aspect == "equal"

    def set_yticks(self, locs, labels=None):
        self._yticks = (np.asarray(locs, float), list(labels) if labels is not None else None)

    def grid(self, visible=True, axis="both", which="major", alpha=1.0, **_):
        self._grid = {"axis": axis, "alpha": alpha} if visible else None

    def legend(self, loc="best", fontsize=None, bbox_to_anchor=None, ncol=1, frameon=True, borderaxespad=0.5, **_):
        entries = [a for a in self.artists if a.label and not a.label.startswith("_")]
        self._legend = (
            Legend(self, entries, loc, float(fontsize or LEGEND_SIZE), bbox_to_anchor, ncol, frameon, borderaxespad)
            if entries
            else None
        )
        return self._legend

    def get_legend(self):
        return self._legend

    def get_lines(self) -> list[Artist]:
        """The lines and markers drawn with :meth:`plot` and :meth:`scatter`."""
        return [a for a in self.artists if a.kind == "line"]

    def set_visible(self, v):
        self._visible = bool(v)

    def get_visible(self):
        return self._visible

    # ----------------------------------------------------------- limits and transforms
    def _data_range(self, axis: str) -> tuple[float, float] | None:
        vals = []
        for a in self.artists:
            if a.kind == "bars":
                pos, base = (a.x, a.base) if a.horizontal else (a.y, a.base)
                if (axis == "x") == a.horizontal:
                    vals += [pos, base]
                else:
                    centre = a.y if a.horizontal else a.x
                    vals += [centre - a.thick / 2, centre + a.thick / 2]
            elif a.kind == "hline":
                if axis == "y":
                    vals.append(a.y)
            elif a.kind == "vline":
                if axis == "x":
                    vals.append(a.x)
            else:
                vals.append(a.x if axis == "x" else a.y)
        if not vals:
            return None
        v = np.concatenate([np.asarray(u, float).ravel() for u in vals])
        v = v[np.isfinite(v)]
        if self._scale[axis].kind == "log":
            v = v[v > 0]
        return (float(v.min()), float(v.max())) if v.size else None

    def _limits(self, axis: str) -> tuple[float, float]:
        fixed = self._xlim if axis == "x" else self._ylim
        if fixed is not None:
            return fixed
        rng = self._data_range(axis)
        scale = self._scale[axis]
        if rng is None:
            return (1.0, 10.0) if scale.kind == "log" else (0.0, 1.0)
        return ticks.auto_limits(rng[0], rng[1], scale.kind, self._margins[axis], linthresh=scale.linthresh)

    def _views(self, frame) -> tuple[tuple[float, float], tuple[float, float]]:
        xlim, ylim = self._limits("x"), self._limits("y")
        if self._aspect_equal and self._scale["x"].kind == "linear" and self._scale["y"].kind == "linear":
            _, _, fw, fh = frame
            dx, dy = xlim[1] - xlim[0], ylim[1] - ylim[0]
            if dx > 0 and dy > 0:  # widen the range that is too narrow for equal units
                if dx / fw > dy / fh:
                    c, half = (ylim[0] + ylim[1]) / 2, dx / fw * fh / 2
                    ylim = (c - half, c + half)
                else:
                    c, half = (xlim[0] + xlim[1]) / 2, dy / fh * fw / 2
                    xlim = (c - half, c + half)
        return xlim, ylim

    def frame(self) -> tuple[float, float, float, float]:
        """(x, y, w, h) of the axes frame in points from the page's bottom left."""
        x0, top, w, h = self.box
        return x0 * PT, (self.figure.height - top - h) * PT, w * PT, h * PT

    def _axis_ticks(self, axis: str, view, length_pt: float):
        """Major tick positions (data), their labels, minor positions and the offset text."""
        lo, hi = sorted(view)
        scale = self._scale[axis]
        if axis == "y" and self._yticks is not None:
            locs, labels = self._yticks
            return locs, labels or [f"{v:g}" for v in locs], np.zeros(0), ""
        nb = ticks.tick_space(length_pt, TICK_SIZE, axis)
        if scale.kind == "log":
            major, minor = ticks.log_ticks(lo, hi, nb)
            inside = (major >= lo * (1 - 1e-9)) & (major <= hi * (1 + 1e-9))
            major = major[inside]
            minor = minor[(minor >= lo) & (minor <= hi)]
            return major, ticks.format_log(major), minor, ""
        if scale.kind == "symlog":
            major = ticks.symlog_ticks(lo, hi, scale.linthresh)
            major = major[(major >= lo) & (major <= hi)]
            return major, ticks.format_symlog(major), np.zeros(0), ""
        locs = ticks.linear_ticks(lo, hi, nb)
        labels, offset = ticks.format_linear(locs, lo, hi)  # all of them, as matplotlib formats them
        slack = 1e-10 * max(hi - lo, 1e-300)
        inside = (locs >= lo - slack) & (locs <= hi + slack)
        return locs[inside], [s for s, k in zip(labels, inside) if k], np.zeros(0), offset

    def _layout(self):
        """Everything positioned: frame, views, the transforms and the ticks of both axes."""
        fr = self.frame()
        xv, yv = self._views(fr)
        fx, fy, fw, fh = fr
        sx, sy = self._scale["x"], self._scale["y"]
        ax0, ax1 = sx.forward(np.array(xv, float))
        ay0, ay1 = sy.forward(np.array(yv, float))

        def tx(v):
            return fx + (sx.forward(v) - ax0) / (ax1 - ax0) * fw

        def ty(v):
            return fy + (sy.forward(v) - ay0) / (ay1 - ay0) * fh

        xt = self._axis_ticks("x", xv, fw)
        yt = self._axis_ticks("y", yv, fh)
        return fr, tx, ty, xt, yt

    # ----------------------------------------------------------- extent (for the layout)
    def margins_in(self) -> tuple[float, float, float, float]:
        """(left, bottom, right, top) inches that the tick labels, axis labels, offset texts and
        a key beside the axes take outside the frame."""
        _, _, xt, yt = self._layout()[1:]
        _, xlabels, _, xoff = xt
        _, ylabels, _, yoff = yt
        yw = max((measure(s, TICK_SIZE)[0] for s in ylabels), default=0.0)
        yh = max((measure(s, TICK_SIZE)[1] for s in ylabels), default=0.0)
        xh = max((measure(s, TICK_SIZE)[1] for s in xlabels), default=0.0)
        xw = max((measure(s, TICK_SIZE)[0] for s in xlabels), default=0.0)
        gap = (TICK_LEN + TICK_PAD) / PT
        left = yw + gap + (measure(self._ylabel, LABEL_SIZE)[1] + LABEL_PAD / PT if self._ylabel else 0.0)
        bottom = xh + gap + (measure(self._xlabel, LABEL_SIZE)[1] + LABEL_PAD / PT if self._xlabel else 0.0)
        if xoff:
            bottom += measure(xoff, TICK_SIZE)[1] + 0.03
        top = 0.5 * yh + (measure(yoff, TICK_SIZE)[1] + 0.05 if yoff else 0.0)
        right = 0.5 * xw
        lg = self._legend
        if lg is not None and lg.anchor is not None:
            fr = self.frame()
            x, y, w, h = lg.box(fr, (np.zeros(0), np.zeros(0)))
            top = max(top, (y + h - fr[1] - fr[3]) / PT)
        return left, bottom, right, top

    def tight_box(self) -> tuple[float, float, float, float]:
        """(left, top, right, bottom) inches from the page's top left of the axes with its labels."""
        x0, top, w, h = self.box
        left, bottom, right, up = self.margins_in()
        return x0 - left, top - up, x0 + w + right, top + h + bottom

    def fit(self, cell, pad: float = 0.04, rounds: int = 2) -> None:
        """Place the frame in ``cell`` = (x, y_top, w, h) inches leaving room for its labels
        (their sizes depend on the ticks, which depend on the frame's size: ``rounds``)."""
        x0, y0, w, h = cell
        for _ in range(rounds):
            left, bottom, right, top = self.margins_in()
            box = (x0 + pad + left, y0 + pad + top, w - 2 * pad - left - right, h - 2 * pad - top - bottom)
            if box[2] < 0.3 or box[3] < 0.3:
                return
            self.box = box

    # ----------------------------------------------------------- drawing
    def render(self, c: Content) -> None:
        fr, tx, ty, xt, yt = self._layout()
        fx, fy, fw, fh = fr
        xlocs, xlabels, xminor, xoff = xt
        ylocs, ylabels, yminor, yoff = yt
        if self._grid is not None:
            alpha = self._grid["alpha"]
            if self._grid["axis"] in ("both", "x"):
                for v in tx(xlocs).tolist():
                    c.polyline([v, v], [fy, fy + fh], 0.8, GRID, alpha=alpha)
            if self._grid["axis"] in ("both", "y"):
                for v in ty(ylocs).tolist():
                    c.polyline([fx, fx + fw], [v, v], 0.8, GRID, alpha=alpha)
        c.clip(fx, fy, fw, fh)
        points_x: list[np.ndarray] = []
        points_y: list[np.ndarray] = []
        for a in sorted(self.artists, key=lambda a: a.zorder):
            self._draw_artist(c, a, tx, ty, fr, points_x, points_y)
        c.unclip()
        c.rect(fx, fy, fw, fh, stroke="black", width=SPINE)
        self._draw_ticks(c, fr, tx(xlocs), xlabels, tx(xminor), ty(ylocs), ylabels, ty(yminor))
        if xoff:
            p = parse(xoff, TICK_SIZE)
            c.text(p, fx + fw - p.width, fy - (self.margins_in()[1] * PT) + p.depth + 2)
        if yoff:
            p = parse(yoff, TICK_SIZE)
            c.text(p, fx, fy + fh + 0.25 * TICK_SIZE)
        left, bottom, _, _ = self.margins_in()
        if self._xlabel:
            p = parse(self._xlabel, LABEL_SIZE)
            c.text(p, fx + (fw - p.width) / 2, fy - bottom * PT + p.depth)
        if self._ylabel:
            p = parse(self._ylabel, LABEL_SIZE)
            c.text(p, fx - left * PT + (p.height - p.depth), fy + (fh - p.width) / 2, rotation=90)
        for text, x, y, coords, ha, va, size, color in self.notes:
            p = parse(text, size)
            if coords == "axes fraction":
                px, py = fx + x * fw, fy + y * fh
            else:
                px, py = float(tx(x)), float(ty(y))
            px -= {"left": 0.0, "center": p.width / 2, "right": p.width}[ha]
            py += {"baseline": 0.0, "bottom": p.depth, "center": p.depth - p.height / 2, "top": p.depth - p.height}[va]
            if np.isfinite(px) and np.isfinite(py):
                c.text(p, px, py, color)
        if self._legend is not None:
            pts = [np.concatenate(v) if v else np.zeros(0) for v in (points_x, points_y)]
            self._legend.draw(c, fr, tuple(pts))

    def _draw_artist(self, c, a: Artist, tx, ty, fr, points_x, points_y) -> None:
        fx, fy, fw, fh = fr
        if a.kind == "hline":
            v = float(ty(a.y)[0])
            c.polyline([fx, fx + fw], [v, v], a.width, a.color, dash(a.style, a.width), a.alpha)
            return
        if a.kind == "vline":
            v = float(tx(a.x)[0])
            c.polyline([v, v], [fy, fy + fh], a.width, a.color, dash(a.style, a.width), a.alpha)
            return
        if a.kind == "bars":
            centre = a.y if a.horizontal else a.x
            for k in range(centre.size):
                lo, hi = centre[k] - a.thick / 2, centre[k] + a.thick / 2
                if a.horizontal:
                    x0, x1 = float(tx(a.base[k])), float(tx(a.x[k]))  # type: ignore[index]
                    y0, y1 = float(ty(lo)), float(ty(hi))
                else:
                    x0, x1 = float(tx(lo)), float(tx(hi))
                    y0, y1 = float(ty(a.base[k])), float(ty(a.y[k]))  # type: ignore[index]
                if np.all(np.isfinite([x0, x1, y0, y1])):
                    c.rect(min(x0, x1), min(y0, y1), abs(x1 - x0), abs(y1 - y0), fill=a.colors[k], alpha=a.alpha)
            return
        px, py = tx(a.x), ty(a.y)
        drawn = a.style not in ("none", "None", "", " ")
        dx, dy = _along(px, py) if drawn else (px[np.isfinite(px)], py[np.isfinite(py)])
        points_x.append(dx)
        points_y.append(dy)
        if drawn:
            c.polyline(px, py, a.width, a.color, dash(a.style, a.width), a.alpha)
        if a.marker:
            markers(c, px, py, a)

    def _draw_ticks(self, c, fr, xs, xlabels, xminor, ys, ylabels, yminor) -> None:
        fx, fy, fw, fh = fr
        out = c.parts
        out.append(f"q {SPINE:.2f} w 0 0 0 RG [] 0 d")
        for v in xs.tolist():
            out.append(f"{v:.2f} {fy:.2f} m {v:.2f} {fy - TICK_LEN:.2f} l")
        for v in ys.tolist():
            out.append(f"{fx:.2f} {v:.2f} m {fx - TICK_LEN:.2f} {v:.2f} l")
        out.append("S 0.6 w")
        for v in xminor.tolist():
            out.append(f"{v:.2f} {fy:.2f} m {v:.2f} {fy - 2.0:.2f} l")
        for v in yminor.tolist():
            out.append(f"{fx:.2f} {v:.2f} m {fx - 2.0:.2f} {v:.2f} l")
        out.append("S Q")
        for v, s in zip(xs.tolist(), xlabels):
            if s:
                p = parse(s, TICK_SIZE)
                c.text(p, v - p.width / 2, fy - TICK_LEN - TICK_PAD - (p.height - p.depth))
        for v, s in zip(ys.tolist(), ylabels):
            if s:
                p = parse(s, TICK_SIZE)
                c.text(p, fx - TICK_LEN - TICK_PAD - p.width, v - (p.height - 2 * p.depth) / 2)


def _along(px: np.ndarray, py: np.ndarray, spacing: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``spacing`` points along a polyline (its vertices and points on its long
    segments), so that a key placed "best" avoids the lines, not only their samples."""
    ok = np.isfinite(px) & np.isfinite(py)
    both = ok[:-1] & ok[1:]
    x0, y0, x1, y1 = px[:-1][both], py[:-1][both], px[1:][both], py[1:][both]
    steps = np.minimum(np.ceil(np.hypot(x1 - x0, y1 - y0) / spacing), 1000).astype(int)
    long = steps > 1
    if not long.any():
        return px[ok], py[ok]
    seg = np.repeat(np.flatnonzero(long), steps[long] - 1)
    frac = np.concatenate([np.arange(1, n) / n for n in steps[long]])
    extra_x = x0[seg] + frac * (x1[seg] - x0[seg])
    extra_y = y0[seg] + frac * (y1[seg] - y0[seg])
    return np.concatenate([px[ok], extra_x]), np.concatenate([py[ok], extra_y])
