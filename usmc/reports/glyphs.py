"""Glyph outlines of matplotlib's TrueType fonts, kept in the user cache folder.

A report's text is a few hundred distinct glyphs of a handful of fonts (matplotlib's DejaVu and
Computer Modern files), drawn as Type 3 font glyphs by :mod:`usmc.reports.pdfwriter`.  Reading
a glyph's outline needs matplotlib's FreeType wrapper, and importing matplotlib costs about a
second; an outline is a pure function of the font file and the glyph index, so
:class:`GlyphOutlines` keeps them in one JSON-lines file per matplotlib installation in the
``glyphs`` folder of the user cache (:mod:`usmc.cache`), and a run whose glyphs are all stored
never imports matplotlib.

Units: an outline is in the 1000-unit em space of PDF Type 3 fonts with
``/FontMatrix [0.001 0 0 0.001 0 0]``, i.e. font units times ``1000 / units_per_EM``.  TrueType
quadratic segments (on-curve ``p0``, control ``q``, on-curve ``p2``) become the cubic with
controls ``c1 = p0 + 2/3 (q - p0)`` and ``c2 = p2 + 2/3 (q - p2)``, which is the same curve.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, cast

if TYPE_CHECKING:
    from matplotlib.ft2font import GlyphIndexType

#: Changes when what is stored for a key changes.
KEY_VERSION = 1

#: Decimals of outline coordinates (1000-unit em space: 0.01 unit is 1e-5 em).
DECIMALS = 2

#: Entries above which the store starts afresh.
MAX_ENTRIES = 100_000

# matplotlib.path.Path codes, as returned by FT2Font.get_path().
_MOVETO, _LINETO, _CURVE3, _CURVE4, _CLOSEPOLY = 1, 2, 3, 4, 79


@dataclass(frozen=True)
class Outline:
    """One glyph in the 1000-unit em space.

    Attributes
    ----------
    advance : int
        Horizontal advance, rounded to an integer as matplotlib's PDF backend does.
    bbox : tuple of int
        ``(llx, lly, urx, ury)``, rounded outwards so that it bounds the glyph.
    ops : str
        The glyph's path as PDF path operators (``m``, ``l``, ``c``, ``h``), without the
        ``d1`` glyph metrics and without a painting operator.
    """

    advance: int
    bbox: tuple[int, int, int, int]
    ops: str


def _installation() -> str:
    """The matplotlib installation the outlines are read from (found without importing it)."""
    from usmc.reports.mathstore import installation

    return f"{installation()}|{KEY_VERSION}"


def store_path() -> Path:
    """The outline store of this matplotlib installation."""
    from usmc.cache import cache_folder

    tag = hashlib.sha256(_installation().encode()).hexdigest()[:16]
    return cache_folder("glyphs") / f"{tag}.jsonl"


def _num(v: float) -> str:
    """A coordinate with at most :data:`DECIMALS` decimals, trailing zeros stripped."""
    s = f"{v:.{DECIMALS}f}"
    if "." in s:
        s = s.rstrip("0").rstrip(".")
    return "0" if s == "-0" else s


def path_ops(vertices, codes, scale: float) -> str:
    """PDF path operators of a matplotlib path (quadratic segments as exact cubics).

    Parameters
    ----------
    vertices : sequence of (float, float)
        Points in the path's own units.
    codes : sequence of int
        matplotlib path codes (MOVETO, LINETO, CURVE3 in pairs, CURVE4 in triples, CLOSEPOLY).
    scale : float
        Factor from the path's units to the output units.
    """
    out: list[str] = []
    cur = (0.0, 0.0)
    start = (0.0, 0.0)
    i, n = 0, len(codes)
    while i < n:
        code = int(codes[i])
        x, y = float(vertices[i][0]) * scale, float(vertices[i][1]) * scale
        if code == _MOVETO:
            out.append(f"{_num(x)} {_num(y)} m")
            cur = start = (x, y)
            i += 1
        elif code == _LINETO:
            out.append(f"{_num(x)} {_num(y)} l")
            cur = (x, y)
            i += 1
        elif code == _CURVE3:
            qx, qy = x, y
            ex, ey = float(vertices[i + 1][0]) * scale, float(vertices[i + 1][1]) * scale
            c1 = (cur[0] + 2.0 / 3.0 * (qx - cur[0]), cur[1] + 2.0 / 3.0 * (qy - cur[1]))
            c2 = (ex + 2.0 / 3.0 * (qx - ex), ey + 2.0 / 3.0 * (qy - ey))
            out.append(f"{_num(c1[0])} {_num(c1[1])} {_num(c2[0])} {_num(c2[1])} {_num(ex)} {_num(ey)} c")
            cur = (ex, ey)
            i += 2
        elif code == _CURVE4:
            pts = [(float(vertices[i + k][0]) * scale, float(vertices[i + k][1]) * scale) for k in range(3)]
            out.append(" ".join(f"{_num(px)} {_num(py)}" for px, py in pts) + " c")
            cur = pts[2]
            i += 3
        elif code == _CLOSEPOLY:
            out.append("h")
            cur = start
            i += 1
        else:
            raise ValueError(f"path code {code} at vertex {i}: unknown (expected 1, 2, 3, 4 or 79)")
    return "\n".join(out)


def read_outline(font_file: str, glyph_index: int) -> Outline:
    """A glyph's outline read from its font file with matplotlib's FreeType wrapper."""
    from matplotlib.font_manager import get_font
    from matplotlib.ft2font import LoadFlags

    font = get_font(font_file)
    conv = 1000.0 / font.units_per_EM
    g = font.load_glyph(cast("GlyphIndexType", glyph_index), LoadFlags.NO_SCALE)
    advance = round(g.horiAdvance * conv)
    llx, lly, urx, ury = g.bbox
    bbox = (math.floor(llx * conv), math.floor(lly * conv), math.ceil(urx * conv), math.ceil(ury * conv))
    vertices, codes = font.get_path()
    # get_path() gives 26.6 fixed point divided by 64; with NO_SCALE the integer part is font units.
    return Outline(advance, bbox, path_ops(vertices, codes, 64.0 * conv))


class GlyphOutlines:
    """Glyph outlines by (font file, glyph index), read from and appended to :func:`store_path`.

    The store is a JSON-lines file: a header line naming the matplotlib installation, then one
    ``[[font_file, glyph_index], [advance, bbox, ops]]`` per line, appended with one write per
    :meth:`save` (concurrent processes append whole lines; a damaged line is skipped on
    reading; a store of another installation is ignored and replaced on the next save).
    """

    def __init__(self, path: Path | None = None):
        self.path = path if path is not None else store_path()
        self.entries: dict[tuple[str, int], Outline] = {}
        self.new: dict[tuple[str, int], Outline] = {}
        self._valid = False
        try:
            with open(self.path, encoding="utf-8") as fh:
                header = json.loads(fh.readline() or "null")
                if header != {"installation": _installation()}:
                    return
                self._valid = True
                for line in fh:
                    try:
                        (font_file, index), (advance, bbox, ops) = json.loads(line)
                        if not isinstance(font_file, str) or not isinstance(ops, str):
                            continue
                        outline = Outline(int(advance), (int(bbox[0]), int(bbox[1]), int(bbox[2]), int(bbox[3])), ops)
                    except (ValueError, TypeError, IndexError):
                        continue
                    self.entries[(font_file, int(index))] = outline
        except (OSError, ValueError):
            self.entries = {}
            self._valid = False

    def get(self, font_file: str, glyph_index: int) -> Outline:
        """The outline of a glyph; read from the font (importing matplotlib) only on a miss."""
        key = (str(font_file), int(glyph_index))
        outline = self.entries.get(key)
        if outline is None:
            outline = self.entries[key] = self.new[key] = read_outline(*key)
        return outline

    def save(self) -> None:
        """Append the outlines read since the last save (a read-only cache folder is skipped)."""
        if not self.new:
            return
        lines = [
            json.dumps([[k[0], k[1]], [o.advance, list(o.bbox), o.ops]], separators=(",", ":"))
            for k, o in self.new.items()
        ]
        self.new = {}
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if not self._valid or not self.path.exists() or len(self.entries) > MAX_ENTRIES:
                lines = [
                    json.dumps([[k[0], k[1]], [o.advance, list(o.bbox), o.ops]], separators=(",", ":"))
                    for k, o in self.entries.items()
                ]
                fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
                with os.fdopen(fd, "w", encoding="utf-8") as fh:
                    fh.write(json.dumps({"installation": _installation()}) + "\n" + "\n".join(lines) + "\n")
                os.replace(tmp, self.path)
                self._valid = True
                return
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
            try:
                os.write(fd, ("\n".join(lines) + "\n").encode())
            finally:
                os.close(fd)
        except OSError:
            return
