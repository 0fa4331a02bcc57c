"""What plot axes draw: series (:class:`Artist`) with matplotlib's line styles and markers,
and the key (:class:`Legend`), in points on a page's content stream."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from usmc.reports.canvas import PT, Content
from usmc.reports.typeset import measure, parse

LEGEND_SIZE = 7.0

_DASHES = {
    "-": None,
    "solid": None,
    "--": (3.7, 1.6),
    "dashed": (3.7, 1.6),
    "-.": (6.4, 1.6, 1.0, 1.6),
    ":": (1.0, 1.65),
}


def dash(style, width: float):
    """Dash pattern in points for a matplotlib line style, scaled by the line width."""
    if style is None or style in ("-", "solid"):
        return None
    if isinstance(style, tuple):
        pattern = style[1]
    else:
        pattern = _DASHES.get(style)
    if pattern is None:
        return None
    return tuple(v * max(width, 1e-3) for v in pattern)


@dataclass
class Artist:
    """One drawn series: a line, markers, bars or a reference line, in data coordinates."""

    kind: str  # "line", "bars", "hline", "vline"
    x: np.ndarray
    y: np.ndarray
    color: str = "#1f77b4"
    width: float = 1.5
    style: object = "-"
    alpha: float = 1.0
    label: str | None = None
    marker: str | None = None
    msize: float = 6.0
    mew: float = 1.0
    face: str | None = None  # marker face ("none": open)
    zorder: float = 2.0
    colors: list = field(default_factory=list)  # one per bar
    base: np.ndarray | None = None  # bars: left (barh) or bottom (hist) of each bar
    thick: float = 0.8  # bar thickness in data units
    horizontal: bool = True

    def get_label(self) -> str:
        return self.label or ""


class _Text:
    def __init__(self, text: str):
        self._text = text

    def get_text(self) -> str:
        return self._text


class Legend:
    """A key: labelled artists of an axes, placed inside it (``loc``) or beside it (``anchor``)."""

    def __init__(self, ax, entries, loc, size, anchor, ncol, frameon, pad):
        self.ax = ax
        self.entries = entries
        self.loc = loc
        self.size = size
        self.anchor = anchor
        self.ncol = ncol
        self.frameon = frameon
        self.pad = pad
        self.placed: tuple | None = None  # (x, y, w, h) points where it was drawn

    def get_texts(self) -> list[_Text]:
        return [_Text(a.label or "") for a in self.entries]

    def remove(self) -> None:
        self.ax._legend = None

    # geometry in points
    def _cell(self) -> tuple[list[float], float]:
        widths = [measure(a.label or "", self.size)[0] * PT for a in self.entries]
        return widths, self.size * 1.25

    def size_pt(self) -> tuple[float, float]:
        widths, row = self._cell()
        handle = 2.0 * self.size
        cols = max(1, self.ncol)
        rows = -(-len(self.entries) // cols)
        col_w = [0.0] * cols
        for k, w in enumerate(widths):
            col_w[k % cols] = max(col_w[k % cols], handle + 0.8 * self.size + w)
        width = sum(col_w) + 2.0 * self.size * (cols - 1) + 0.8 * self.size
        return width, rows * row + 0.6 * self.size

    def box(self, frame, data_points) -> tuple[float, float, float, float]:
        """(x, y, w, h) points of the key inside or beside ``frame`` = (x, y, w, h)."""
        fx, fy, fw, fh = frame
        w, h = self.size_pt()
        pad = self.pad * self.size
        if self.anchor is not None:  # beside the axes: the anchor point in axes fractions
            ax_, ay_ = self.anchor
            x, y = fx + ax_ * fw, fy + ay_ * fh
            left = x + pad if "left" in self.loc else x - w - pad
            return left, (y + pad if "lower" in self.loc else y - h - pad), w, h
        spots = {
            "upper right": (fx + fw - w - pad, fy + fh - h - pad),
            "upper left": (fx + pad, fy + fh - h - pad),
            "lower left": (fx + pad, fy + pad),
            "lower right": (fx + fw - w - pad, fy + pad),
            "right": (fx + fw - w - pad, fy + (fh - h) / 2),
            "center left": (fx + pad, fy + (fh - h) / 2),
            "center right": (fx + fw - w - pad, fy + (fh - h) / 2),
            "lower center": (fx + (fw - w) / 2, fy + pad),
            "upper center": (fx + (fw - w) / 2, fy + fh - h - pad),
            "center": (fx + (fw - w) / 2, fy + (fh - h) / 2),
        }
        if self.loc in spots:
            x, y = spots[self.loc]
            return x, y, w, h
        best, least = None, None  # "best": the spot covering the fewest data points
        px, py = data_points
        for x, y in spots.values():
            n = int(np.count_nonzero((px >= x) & (px <= x + w) & (py >= y) & (py <= y + h)))
            if least is None or n < least:
                best, least = (x, y), n
        assert best is not None
        return best[0], best[1], w, h

    def draw(self, c: Content, frame, data_points) -> None:
        x, y, w, h = self.placed = self.box(frame, data_points)
        if self.frameon:
            c.rect(x, y, w, h, fill="white", stroke="#cccccc", width=0.8, alpha=0.8)
        widths, row = self._cell()
        handle = 2.0 * self.size
        cols = max(1, self.ncol)
        col_x = [x + 0.4 * self.size]
        per_col = [0.0] * cols
        for k, wd in enumerate(widths):
            per_col[k % cols] = max(per_col[k % cols], handle + 0.8 * self.size + wd)
        for k in range(1, cols):
            col_x.append(col_x[-1] + per_col[k - 1] + 2.0 * self.size)
        for k, a in enumerate(self.entries):
            r, col = divmod(k, cols)
            hx = col_x[col]
            base = y + h - 0.3 * self.size - (r + 1) * row + 0.3 * row
            mid = base + 0.3 * self.size
            if a.kind == "bars":
                c.rect(hx, mid - 0.35 * self.size, handle, 0.7 * self.size, fill=a.colors[0] if a.colors else a.color)
            elif a.style not in ("none", "None", "") or a.kind in ("hline", "vline"):
                c.polyline([hx, hx + handle], [mid, mid], a.width, a.color, dash(a.style, a.width), a.alpha)
            if a.marker:
                markers(c, np.array([hx + handle / 2]), np.array([mid]), a)
            c.text(parse(a.label or "", self.size), hx + handle + 0.8 * self.size, base)


def markers(c: Content, xs, ys, a: Artist) -> None:
    """Markers of ``a`` at points (xs, ys)."""
    r = a.msize / 2.0
    out = c.parts
    out.append("q")
    c.stroke_color(a.color, a.alpha)
    out.append(f"{a.mew:.2f} w [] 0 d 1 J")
    filled = a.face != "none" and a.marker not in ("x", "+", "|", "_")
    if filled:
        c.fill_color(a.face or a.color, a.alpha)
    paint = "B" if filled else "S"
    k = 0.5523 * r
    for x, y in zip(xs.tolist(), ys.tolist()):
        if not (np.isfinite(x) and np.isfinite(y)):
            continue
        m = a.marker
        if m == "o":
            out.append(
                f"{x + r:.2f} {y:.2f} m {x + r:.2f} {y + k:.2f} {x + k:.2f} {y + r:.2f} {x:.2f} {y + r:.2f} c "
                f"{x - k:.2f} {y + r:.2f} {x - r:.2f} {y + k:.2f} {x - r:.2f} {y:.2f} c "
                f"{x - r:.2f} {y - k:.2f} {x - k:.2f} {y - r:.2f} {x:.2f} {y - r:.2f} c "
                f"{x + k:.2f} {y - r:.2f} {x + r:.2f} {y - k:.2f} {x + r:.2f} {y:.2f} c h {paint}"
            )
        elif m == "x":
            q = r * 0.7071 * 1.2
            out.append(f"{x - q:.2f} {y - q:.2f} m {x + q:.2f} {y + q:.2f} l")
            out.append(f"{x - q:.2f} {y + q:.2f} m {x + q:.2f} {y - q:.2f} l S")
        elif m == "+":
            out.append(f"{x - r:.2f} {y:.2f} m {x + r:.2f} {y:.2f} l {x:.2f} {y - r:.2f} m {x:.2f} {y + r:.2f} l S")
        elif m == "|":
            out.append(f"{x:.2f} {y - r:.2f} m {x:.2f} {y + r:.2f} l S")
        elif m == "s":
            q = r * 0.8
            out.append(f"{x - q:.2f} {y - q:.2f} {2 * q:.2f} {2 * q:.2f} re {paint}")
        elif m in ("^", "v"):
            s = 1 if m == "^" else -1
            tip, foot = y + s * r, y - s * r
            out.append(f"{x:.2f} {tip:.2f} m {x - r:.2f} {foot:.2f} l {x + r:.2f} {foot:.2f} l h {paint}")
        elif m == "D":
            out.append(f"{x:.2f} {y + r:.2f} m {x + r:.2f} {y:.2f} l {x:.2f} {y - r:.2f} l")
            out.append(f"{x - r:.2f} {y:.2f} l h {paint}")
    out.append("Q")
