"""Text on report pages: parsing, measuring and line breaking, without matplotlib when warm.

Every string of a report is set by matplotlib's mathtext engine (text outside ``$...$`` in the
default sans-serif, math in DejaVu Sans), at 72 dpi, so a parse gives each glyph's font file,
size, character, glyph index and position in points: a :class:`Parse`, plain data.  Parses are
kept in the user cache folder (:class:`usmc.reports.mathstore.ParseStore`), so a report whose
strings were all seen before never imports matplotlib; the page writer
(:mod:`usmc.reports.canvas`) draws the glyphs from the parse.
"""

from __future__ import annotations

import contextlib
import functools
import re
from dataclasses import dataclass

_TOKEN = re.compile(r"(?:\$[^$]*\$|[^\s$])+")

#: Parses kept in memory per process (a report has a few thousand distinct strings).
PARSE_MEMORY = 16384


@dataclass(frozen=True)
class Parse:
    """A typeset string in points: box ``width``, ``height`` (above the baseline plus
    ``depth``), ``depth`` below the baseline; ``glyphs`` as (font file, size, code point, glyph
    index, x, y) with the baseline at y = 0; ``rects`` (fraction bars, roots) as (x, y, w, h)."""

    width: float
    height: float
    depth: float
    glyphs: tuple
    rects: tuple


_STATE: dict = {"store": None, "depth": 0}


def _store():
    if _STATE["store"] is None:
        from usmc.reports.mathstore import ParseStore

        _STATE["store"] = ParseStore()
    return _STATE["store"]


@contextlib.contextmanager
def typesetting():
    """Keep the parses made inside the block in the user cache folder (saved on leaving the
    outermost block).  Reentrant."""
    _STATE["depth"] += 1
    try:
        yield
    finally:
        _STATE["depth"] -= 1
        if _STATE["depth"] == 0 and _STATE["store"] is not None:
            _STATE["store"].save()


def reset() -> None:
    """Forget the parses of this process and the open store (the user cache folder changed)."""
    parse.cache_clear()
    measure.cache_clear()
    _STATE["store"] = None


@functools.lru_cache(maxsize=PARSE_MEMORY)
def parse(s: str, size: float, weight: str = "normal") -> Parse:
    """The parse of ``s`` (mathtext if it holds ``$...$`` pairs, else plain text) at ``size``
    points: from the store, else parsed by matplotlib and stored."""
    from usmc.reports.mathstore import parse_key

    text = as_mathtext(s)
    key = parse_key(text, size, weight)
    store = _store()
    found = store.get(key)
    if found is not None:
        return Parse(*found)
    made = _matplotlib_parse(text, size, weight)
    store.put(key, (made.width, made.height, made.depth, made.glyphs, made.rects))
    return made


def _matplotlib_parse(text: str, size: float, weight: str) -> Parse:
    from matplotlib.font_manager import FontProperties

    prop = FontProperties(size=size, weight=weight, math_fontfamily="dejavusans")
    with _exact_baseline():
        vp = _vector_parse(text, prop)
    glyphs = tuple(
        (str(font.fname), float(fs), int(code), int(index), float(x), float(y))
        for font, fs, code, index, x, y in vp.glyphs
    )
    rects = tuple(tuple(float(v) for v in r) for r in vp.rects)
    return Parse(float(vp.width), float(vp.height), float(vp.depth), glyphs, rects)


_FONTSETS: dict = {}


def _vector_parse(text: str, prop):
    """matplotlib's vector parse at 72 dpi (``MathTextParser("path").parse``), with one font set
    per size and weight instead of one per string: building the font set is half the time of
    parsing a short string, and a report parses about 1,500 of them on its first run."""
    from matplotlib.mathtext import MathTextParser

    try:
        from matplotlib import _mathtext
        from matplotlib.ft2font import LoadFlags

        key = (prop.get_size_in_points(), prop.get_weight(), prop.get_math_fontfamily())
        fontset = _FONTSETS.get(key)
        if fontset is None:
            kind = MathTextParser._font_type_mapping[prop.get_math_fontfamily()]  # type: ignore[attr-defined]
            fontset = _FONTSETS[key] = kind(prop, LoadFlags.NO_HINTING)
        if MathTextParser._parser is None:  # type: ignore[attr-defined]
            MathTextParser._parser = _mathtext.Parser()  # type: ignore[attr-defined]
        parser = MathTextParser._parser  # type: ignore[attr-defined]
    except (ImportError, AttributeError, KeyError):  # another matplotlib: its public parser
        return MathTextParser("path").parse(text, 72, prop)
    return _mathtext.ship(parser.parse(text, fontset, prop.get_size_in_points(), 72)).to_vector()


@contextlib.contextmanager
def _exact_baseline():
    """Vector parses with the baseline at y = 0 and the box's exact size.

    matplotlib rounds a parsed box up to whole points and measures glyph heights from the
    rounded top, which leaves each string's baseline up to a point above where it is drawn
    (words in one table row would not share a baseline).  The glyphs and rules are moved down
    by that rounding and the size is the box's own.
    """
    import math

    try:
        from matplotlib import _mathtext

        original = _mathtext.Output.to_vector
    except (ImportError, AttributeError):  # another matplotlib: its own rounding
        yield
        return

    def to_vector(self):
        vp = original(self)
        box = self.box
        shift = float(math.ceil(box.height)) - box.height
        glyphs = [(*g[:-1], g[-1] - shift) for g in vp.glyphs]
        rects = [(x, y - shift, w, h) for x, y, w, h in vp.rects]
        return type(vp)(box.width, box.height + box.depth, box.depth, glyphs, rects)

    _mathtext.Output.to_vector = to_vector  # type: ignore[method-assign]
    try:
        yield
    finally:
        _mathtext.Output.to_vector = original  # type: ignore[method-assign]


def is_math(s: str) -> bool:
    """Whether ``s`` holds ``$...$`` pairs (set as mathtext)."""
    return s.count("$") >= 2 and s.count("$") % 2 == 0


@functools.lru_cache(maxsize=PARSE_MEMORY)
def measure(s: str, size: float, weight: str = "normal") -> tuple[float, float, float]:
    """(width, height, descent) of a string in inches, mathtext if it has ``$...$`` pairs (memoised)."""
    if not s:
        return 0.0, 0.0, 0.0
    p = parse(s, size, weight)
    return p.width / 72.0, p.height / 72.0, p.depth / 72.0


def as_mathtext(s: str) -> str:
    """``s`` as mathtext: itself when it holds ``$...$`` pairs, else with its dollars escaped.

    Every string of a report is set by matplotlib's mathtext engine (text outside dollars in
    the default sans-serif), so that every layout is a parse that the store keeps across
    processes, and the measured width is the drawn one.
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
    """A string placed on a page: anchor ``x`` and baseline ``y`` in inches from the top left;
    ``rotation`` 90 turns it counter-clockwise about the anchor (a y-axis label)."""

    x: float
    y: float
    text: str
    size: float
    weight: str = "normal"
    color: str = "black"
    ha: str = "left"
    rotation: int = 0

    def box(self) -> tuple[float, float, float, float]:
        """(left, top, right, bottom) in inches from the page's top left."""
        w, h, d = measure(self.text, self.size, self.weight)
        shift = {"left": 0.0, "center": w / 2, "right": w}[self.ha]
        if self.rotation == 90:
            return self.x - (h - d), self.y - w + shift, self.x + d, self.y + shift
        left = self.x - shift
        return left, self.y - (h - d), left + w, self.y + d
