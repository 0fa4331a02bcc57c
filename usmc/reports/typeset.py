"""Text on report pages: measuring, line breaking, and one artist per page that draws every text.

A report page holds a few hundred strings (headings, table cells, mathtext matrix entries).
As matplotlib ``Text`` artists each would be laid out again at every draw (its bounding box,
its alignment, a second measurement); here each string is measured once, when the layout
places it (:func:`measure`), and drawn by a single :class:`TextLayer` straight through the
renderer (``draw_text``, the backend interface every matplotlib renderer implements).  The
layer knows every string's box from those measurements, so :func:`overflow` can check the
page edges without drawing.
"""

from __future__ import annotations

import contextlib
import functools
import re
from dataclasses import dataclass, field

import numpy as np
from matplotlib.artist import Artist
from matplotlib.font_manager import FontProperties

_TOKEN = re.compile(r"(?:\$[^$]*\$|[^\s$])+")

#: Parsed mathtext strings kept by matplotlib while a report is laid out and written: every
#: string is measured once for the layout and drawn once, so no parse is repeated.
MATHTEXT_CACHE = 4096

_SHARED = {"depth": 0}


@contextlib.contextmanager
def mathtext_cache(size: int = MATHTEXT_CACHE):
    """Share one large cache of parsed mathtext among matplotlib's parsers for the block.

    matplotlib memoises 50 parses per parser instance, and every PDF page makes a new parser,
    so each of a report's few hundred math strings would be parsed three times (measured for
    the layout, measured again and drawn by the PDF backend).  Inside this block parses are
    cached by output type, so a string measured by :func:`measure` (a vector parse at 72 dpi,
    what the PDF backend does) is parsed once, and vector parses are kept across processes in
    the user cache folder (:class:`usmc.reports.mathstore.ParseStore`).  Reentrant; restores
    matplotlib on exit.
    """
    from matplotlib.mathtext import MathTextParser

    original = MathTextParser.__dict__.get("_parse_cached")
    inner = getattr(original, "__wrapped__", None)
    if inner is None or _SHARED["depth"]:  # nested, or a matplotlib without the memoised method
        _SHARED["depth"] += 1
        try:
            yield
        finally:
            _SHARED["depth"] -= 1
        return
    from usmc.reports.mathstore import ParseStore, parse_key

    parsers: dict = {}
    store = ParseStore()

    @functools.lru_cache(size)
    def shared(output_type, s, dpi, prop, antialiased, load_glyph_flags):
        if output_type != "vector":
            return inner(parsers[output_type], s, dpi, prop, antialiased, load_glyph_flags)
        key = parse_key(s, dpi, prop, antialiased, load_glyph_flags)
        parse = store.get(key)
        if parse is None:
            with _exact_baseline():
                parse = inner(parsers[output_type], s, dpi, prop, antialiased, load_glyph_flags)
            store.put(key, parse)
        return parse

    def cached(self, s, dpi, prop, antialiased, load_glyph_flags):
        parsers.setdefault(self._output_type, self)
        return shared(self._output_type, s, dpi, prop, antialiased, load_glyph_flags)

    MathTextParser._parse_cached = cached  # type: ignore[attr-defined]
    _SHARED["depth"] += 1
    try:
        yield
    finally:
        _SHARED["depth"] -= 1
        MathTextParser._parse_cached = original  # type: ignore[attr-defined]
        store.save()


@contextlib.contextmanager
def _exact_baseline():
    """Vector parses with the baseline at y = 0 and the box's exact size.

    matplotlib rounds a parsed box up to whole points and measures glyph heights from the
    rounded top, which leaves each string's baseline up to a point above where it is drawn
    (words in one table row would not share a baseline).  The glyphs and rules are moved down
    by that rounding and the size is the box's own.
    """
    try:
        from matplotlib import _mathtext

        original = _mathtext.Output.to_vector
    except (ImportError, AttributeError):  # another matplotlib: its own rounding
        yield
        return

    def to_vector(self):
        parse = original(self)
        box = self.box
        shift = float(np.ceil(box.height)) - box.height
        glyphs = [(*g[:-1], g[-1] - shift) for g in parse.glyphs]
        rects = [(x, y - shift, w, h) for x, y, w, h in parse.rects]
        return type(parse)(box.width, box.height + box.depth, box.depth, glyphs, rects)

    _mathtext.Output.to_vector = to_vector  # type: ignore[method-assign]
    try:
        yield
    finally:
        _mathtext.Output.to_vector = original  # type: ignore[method-assign]


def is_math(s: str) -> bool:
    """Whether ``s`` holds ``$...$`` pairs (set as mathtext)."""
    return s.count("$") >= 2 and s.count("$") % 2 == 0


@functools.lru_cache(maxsize=256)
def font(size: float, weight: str = "normal", family: str | None = None) -> FontProperties:
    """The FontProperties of a size and weight (the current rc family and math font set)."""
    return FontProperties(size=size, weight=weight, family=family)


@functools.lru_cache(maxsize=8192)
def measure(s: str, size: float, weight: str = "normal", family: str | None = None) -> tuple[float, float, float]:
    """(width, height, descent) of a string in inches, mathtext if it has ``$...$`` pairs (memoised)."""
    if not s:
        return 0.0, 0.0, 0.0
    from matplotlib.textpath import text_to_path

    # The PDF backend's own measurement (a vector parse at 72 dpi), parsed once and kept.
    parse = text_to_path.mathtext_parser.parse(as_mathtext(s), 72, font(size, weight, family))
    return parse.width / 72.0, parse.height / 72.0, parse.depth / 72.0


def as_mathtext(s: str) -> str:
    """``s`` as mathtext: itself when it holds ``$...$`` pairs, else with its dollars escaped.

    Every string of a report is set by matplotlib's mathtext engine (text outside dollars in
    the font of its properties), so that every layout is a parse that :func:`mathtext_cache`
    keeps across processes, and the measured width is the drawn one.
    """
    return s if is_math(s) else s.replace("$", r"\$")


def wrap(text: str, width: float, size: float, weight: str = "normal") -> list[str]:
    """Greedy line breaking at spaces (never inside ``$...$``) to a width in inches.

    A line's width is the sum of its words' widths and the spaces between them (each word
    measured once), so that wrapping costs one measurement per distinct word.
    """
    lines, current, used = [], "", 0.0
    space = measure("a a", size, weight)[0] - 2 * measure("a", size, weight)[0]
    for word in _TOKEN.findall(text):
        w = measure(word, size, weight)[0]
        if current and used + space + w > width:
            lines.append(current)
            current, used = word, w
        else:
            current, used = (f"{current} {word}", used + space + w) if current else (word, w)
    if current:
        lines.append(current)
    return lines or [""]


@dataclass
class PlacedText:
    """A string placed on a page: anchor ``x`` and baseline ``y`` in inches from the top left."""

    x: float
    y: float
    text: str
    size: float
    weight: str = "normal"
    color: str = "black"
    ha: str = "left"
    prop: FontProperties = field(default_factory=FontProperties, repr=False)

    def box(self) -> tuple[float, float, float, float]:
        """(left, top, right, bottom) in inches from the page's top left."""
        w, h, d = measure(self.text, self.size, self.weight)
        left = self.x - {"left": 0.0, "center": w / 2, "right": w}[self.ha]
        return left, self.y - (h - d), left + w, self.y + d


class TextLayer(Artist):
    """Every text of one page, drawn in one pass through the renderer.

    Parameters
    ----------
    height : float
        Page height in inches (baselines are given from the top).
    """

    def __init__(self, height: float):
        super().__init__()
        self.height = height
        self.items: list[PlacedText] = []
        self.set_zorder(5)

    def add(self, x, y, text, size, weight="normal", color="black", ha="left") -> PlacedText:
        item = PlacedText(x, y, text, size, weight, color, ha, font(size, weight))
        self.items.append(item)
        return item

    def texts(self) -> list[str]:
        return [t.text for t in self.items]

    def draw(self, renderer):
        if not self.get_visible():
            return
        to_pixels = self.figure.dpi_scale_trans  # type: ignore[union-attr]
        gc = renderer.new_gc()
        for t in self.items:
            if not t.text:
                continue
            left = t.box()[0]
            px, py = to_pixels.transform((left, self.height - t.y))
            gc.set_foreground(t.color)
            renderer.draw_text(gc, px, py, as_mathtext(t.text), t.prop, 0.0, ismath=True)
        gc.restore()
        self.stale = False


def layer(fig) -> TextLayer:
    """The page's text layer (made on first use)."""
    for a in fig.artists:
        if isinstance(a, TextLayer):
            return a
    text_layer = TextLayer(fig.get_size_inches()[1])
    fig.add_artist(text_layer)
    return text_layer


def overflow(fig, tolerance: float = 1.0) -> list[str]:
    """Descriptions of the texts and axes of a page that cross its edges (pixels of slack)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = fig.canvas.get_renderer() if hasattr(fig.canvas, "get_renderer") else FigureCanvasAgg(fig).get_renderer()
    page = fig.bbox
    width, height = fig.get_size_inches()
    slack = tolerance / fig.dpi
    out = []
    for t in (t for a in fig.artists if isinstance(a, TextLayer) for t in a.items):
        left, top, right, bottom = t.box()
        if left < -slack or top < -slack or right > width + slack or bottom > height + slack:
            out.append(f"{t.text[:60]!r} at {(left, top, right, bottom)} in")
    for a in list(fig.texts) + list(fig.axes):
        bb = a.get_tightbbox(renderer) if hasattr(a, "get_tightbbox") else a.get_window_extent(renderer)
        if bb is None:
            continue
        if (
            bb.x0 < page.x0 - tolerance
            or bb.y0 < page.y0 - tolerance
            or bb.x1 > page.x1 + tolerance
            or bb.y1 > page.y1 + tolerance
        ):
            label = a.get_text() if hasattr(a, "get_text") else f"axes {a.get_label() or ''}"
            out.append(f"{label[:60]!r} at {bb.bounds}")
    return out
