"""Report pages drawn straight into PDF content streams: text from parses, rules, paths.

A :class:`Page` holds what the layout placed on it (texts, rules, plot axes) in inches from its
top left corner; :meth:`Page.render` turns it into the PDF operators of one page, in points from
the bottom left, with every glyph taken from its :class:`~usmc.reports.typeset.Parse` and its
Type 3 font from the :class:`~usmc.reports.pdfwriter.PdfWriter`.  No plotting library is
involved, so a report whose strings and glyphs are cached imports none.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np

from usmc.reports.typeset import PlacedText, measure, parse

PT = 72.0

_NAMED = {"black": (0.0, 0.0, 0.0), "white": (1.0, 1.0, 1.0), "red": (1.0, 0.0, 0.0), "blue": (0.0, 0.0, 1.0)}


@functools.lru_cache(maxsize=256)
def rgb(color: str, alpha: float = 1.0) -> tuple[float, float, float]:
    """RGB in [0, 1] of ``"#rrggbb"``, a grey level ``"0.25"`` or a basic name, blended with
    white by ``alpha`` (the report draws on white paper, so that is the transparent colour)."""
    c = color.strip().lower()
    if c.startswith("#") and len(c) == 7:
        base = tuple(int(c[i : i + 2], 16) / 255.0 for i in (1, 3, 5))
    elif c in _NAMED:
        base = _NAMED[c]
    else:
        try:
            g = float(c)
        except ValueError:
            raise ValueError(f"colour {color!r}: expected #rrggbb, a grey level 0..1 or black/white") from None
        base = (g, g, g)
    return tuple(alpha * v + (1.0 - alpha) for v in base)  # type: ignore[return-value]


def _num(v: float) -> str:
    s = f"{v:.3f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


class Content:
    """The operators of one content stream, and the writer that holds its fonts."""

    def __init__(self, writer):
        self.writer = writer
        self.parts: list[str] = []

    def add(self, op: str) -> None:
        self.parts.append(op)

    def fill_color(self, color: str, alpha: float = 1.0) -> None:
        r, g, b = rgb(color, alpha)
        self.parts.append(f"{_num(r)} {_num(g)} {_num(b)} rg")

    def stroke_color(self, color: str, alpha: float = 1.0) -> None:
        r, g, b = rgb(color, alpha)
        self.parts.append(f"{_num(r)} {_num(g)} {_num(b)} RG")

    def text(self, p, x: float, y: float, color: str = "black", rotation: int = 0) -> None:
        """Parse ``p`` with its baseline's left end at (x, y) points, turned ``rotation`` degrees
        (0 or 90) counter-clockwise about that point."""
        if not p.glyphs and not p.rects:
            return
        out = self.parts
        out.append("q")
        if rotation == 90:
            out.append(f"0 1 -1 0 {_num(x)} {_num(y)} cm")
        else:
            out.append(f"1 0 0 1 {_num(x)} {_num(y)} cm")
        self.fill_color(color)
        if p.glyphs:
            out.append("BT")
            glyph = self.writer.glyph
            font = None
            lx = ly = 0.0
            for path, fs, code, index, gx, gy in p.glyphs:
                name, byte = glyph(path, index, code)
                if (name, fs) != font:
                    out.append(f"/{name} {_num(fs)} Tf")
                    font = (name, fs)
                out.append(f"{_num(gx - lx)} {_num(gy - ly)} Td <{byte:02x}> Tj")
                lx, ly = gx, gy
            out.append("ET")
        for rx, ry, rw, rh in p.rects:
            out.append(f"{_num(rx)} {_num(ry)} {_num(rw)} {_num(rh)} re f")
        out.append("Q")

    def polyline(
        self,
        xs,
        ys,
        width: float,
        color: str,
        dash: Sequence[float] | None = None,
        alpha: float = 1.0,
        closed: bool = False,
        fill: str | None = None,
    ) -> None:
        """A polyline in points; non-finite points break it into pieces."""
        xs = np.asarray(xs, float)
        ys = np.asarray(ys, float)
        ok = np.isfinite(xs) & np.isfinite(ys)
        if ok.sum() < (1 if fill else 2):
            return
        out = self.parts
        out.append("q")
        if fill is None:
            out.append(f"{_num(width)} w 1 J 1 j")
            self.stroke_color(color, alpha)
            out.append(f"[{' '.join(_num(d) for d in dash)}] 0 d" if dash else "[] 0 d")
        else:
            self.fill_color(fill, alpha)
        for piece in _pieces(ok):
            px = _simplify(xs[piece], ys[piece])
            first = True
            for x, y in px:
                out.append(f"{x:.2f} {y:.2f} {'m' if first else 'l'}")
                first = False
            if closed:
                out.append("h")
        out.append("f" if fill is not None else "S")
        out.append("Q")

    def rect(self, x, y, w, h, fill: str | None = None, stroke: str | None = None, width: float = 0.8, alpha=1.0):
        out = self.parts
        out.append("q")
        if fill is not None:
            self.fill_color(fill, alpha)
        if stroke is not None:
            self.stroke_color(stroke)
            out.append(f"{_num(width)} w")
        op = "B" if fill is not None and stroke is not None else ("f" if fill is not None else "S")
        out.append(f"{_num(x)} {_num(y)} {_num(w)} {_num(h)} re {op}")
        out.append("Q")

    def clip(self, x, y, w, h) -> None:
        """Clip what follows to a rectangle, until :meth:`unclip`."""
        self.parts.append(f"q {_num(x)} {_num(y)} {_num(w)} {_num(h)} re W n")

    def unclip(self) -> None:
        self.parts.append("Q")

    def tobytes(self) -> bytes:
        return ("\n".join(self.parts) + "\n").encode("latin-1")


def _pieces(ok: np.ndarray) -> list[slice]:
    """Runs of True in ``ok`` as slices."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
    return [slice(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def _simplify(x: np.ndarray, y: np.ndarray, tol: float = 0.1) -> list[tuple[float, float]]:
    """Points of a polyline in points without those that are invisible at print size: repeats
    after rounding to 0.01 pt, and interior points within ``tol`` points of the chord between
    their neighbours (passes that each drop every other such point, until none is left, so the
    drawn line stays within ``tol`` of every sample; matplotlib's path simplification uses
    1/9 pixel, 0.11 pt at 72 dpi)."""
    xr, yr = np.round(x, 2), np.round(y, 2)
    if xr.size > 2:
        keep = np.ones(xr.size, bool)
        keep[1:] = (np.diff(xr) != 0) | (np.diff(yr) != 0)
        xr, yr = xr[keep], yr[keep]
    # the samples a dropped point stood for lie between its neighbours, so each pass tests the
    # farthest of them from the new chord: keep the error bound by testing the kept ones only
    for _ in range(12):
        if xr.size <= 2:
            break
        ax, ay, bx, by = xr[:-2], yr[:-2], xr[2:], yr[2:]
        cx, cy = xr[1:-1], yr[1:-1]
        dx, dy = bx - ax, by - ay
        length = np.hypot(dx, dy)
        dist = np.abs(dx * (cy - ay) - dy * (cx - ax)) / np.where(length > 0, length, 1.0)
        between = ((dx * (cx - ax) + dy * (cy - ay)) >= 0) & ((dx * (bx - cx) + dy * (by - cy)) >= 0)
        drop = (dist < tol / 2 ** (_ + 1)) & between & (length > 0)
        drop[1::2] = False  # never two neighbours in one pass
        if not drop.any():
            break
        keep = np.ones(xr.size, bool)
        keep[1:-1] = ~drop
        xr, yr = xr[keep], yr[keep]
    return list(zip(xr.tolist(), yr.tolist()))


class Page:
    """One page: texts, rules and plot axes, in inches from the top left corner."""

    def __init__(self, width: float, height: float):
        self.width = width
        self.height = height
        self.items: list[PlacedText] = []
        self.rules: list[tuple[list[float], list[float], float, str]] = []
        self.axes: list = []  # usmc.reports.plot.Axes, which add themselves

    def add_text(self, x, y, text, size, weight="normal", color="black", ha="left", rotation=0) -> PlacedText:
        item = PlacedText(x, y, text, size, weight, color, ha, rotation)
        self.items.append(item)
        return item

    def add_line(self, xs, ys, width: float = 0.8, color: str = "black") -> None:
        """A polyline in inches from the top left (table rules, matrix brackets)."""
        self.rules.append((list(xs), list(ys), width, color))

    def texts(self) -> list[str]:
        return [t.text for t in self.items]

    def draw_text(self, content: Content, t: PlacedText) -> None:
        """A placed text (inches from the top left) onto ``content``."""
        if not t.text:
            return
        w = measure(t.text, t.size, t.weight)[0]
        shift = {"left": 0.0, "center": w / 2, "right": w}[t.ha] * PT
        x, y = t.x * PT, (self.height - t.y) * PT
        p = parse(t.text, t.size, t.weight)
        if t.rotation == 90:
            content.text(p, x, y - shift, t.color, 90)
        else:
            content.text(p, x - shift, y, t.color)

    def render(self, writer) -> bytes:
        """The page's content stream: axes first, then rules, then texts."""
        c = Content(writer)
        for ax in self.axes:
            if ax.get_visible():
                ax.render(c)
        H = self.height
        for xs, ys, width, color in self.rules:
            c.polyline([v * PT for v in xs], [(H - v) * PT for v in ys], width, color)
        for t in self.items:
            self.draw_text(c, t)
        return c.tobytes()


def overflow(page: Page, tolerance: float = 1.0) -> list[str]:
    """Descriptions of the texts and axes of a page that cross its edges (points of slack)."""
    slack = tolerance / PT
    out = []
    boxes = [(t.text[:60], t.box()) for t in page.items if t.text]
    shown = [ax for ax in page.axes if ax.get_visible()]
    boxes += [(f"axes {ax.get_ylabel() or ax.get_xlabel()}"[:60], ax.tight_box()) for ax in shown]
    for label, (left, top, right, bottom) in boxes:
        if left < -slack or top < -slack or right > page.width + slack or bottom > page.height + slack:
            out.append(f"{label!r} at {(left, top, right, bottom)} in")
    return out
