"""Parsed mathtext kept in the user cache folder, so that a report's formulas are parsed once.

Parsing mathtext is most of the cost of typesetting a report (a symbolic matrix entry takes
10-50 ms in matplotlib's parser), and a model's formulas are the same in every report of it.
A parse is a pure function of the string, the font properties, the resolution and the
matplotlib installation; its vector form (box size, glyphs as font file, size, character and
position, and rules) is plain data.  :class:`ParseStore` keeps those in one JSON-lines file per
matplotlib installation in the ``mathtext`` folder of the user cache (:mod:`usmc.cache`); a
stored parse is returned exactly as matplotlib made it, so the PDF is the same byte for byte
with or without the store.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path

#: Changes when what is stored for a key changes (2: exact box, baseline at y = 0; font table).
KEY_VERSION = 2

#: Entries above which the store starts afresh (a few reports of every built-in model fit).
MAX_ENTRIES = 50_000


def _installation() -> str:
    import matplotlib

    return f"{matplotlib.__version__}|{matplotlib.get_data_path()}"


def store_path() -> Path:
    """The store of this matplotlib installation."""
    from usmc.cache import cache_folder

    tag = hashlib.sha256(_installation().encode()).hexdigest()[:16]
    return cache_folder("mathtext") / f"{tag}.jsonl"


def parse_key(s: str, dpi: float, prop, antialiased, load_glyph_flags) -> str:
    """Everything a vector parse depends on, as a string."""
    fields = (
        KEY_VERSION,
        s,
        float(dpi),
        tuple(prop.get_family()) if prop is not None else None,
        prop.get_style() if prop is not None else None,
        prop.get_variant() if prop is not None else None,
        prop.get_weight() if prop is not None else None,
        prop.get_stretch() if prop is not None else None,
        float(prop.get_size_in_points()) if prop is not None else None,
        prop.get_file() if prop is not None else None,
        prop.get_math_fontfamily() if prop is not None else None,
        bool(antialiased),
        str(load_glyph_flags),
    )
    return repr(fields)


class ParseStore:
    """Vector parses by :func:`parse_key`, read from and appended to :func:`store_path`.

    The store is a JSON-lines file, one ``[key, parse]`` per line, appended with one write per
    report (concurrent reports append whole lines; a damaged line is skipped on reading).
    """

    def __init__(self, path: Path | None = None):
        self.path = path if path is not None else store_path()
        self.entries: dict = {}
        self.new: dict = {}
        self._fonts: dict = {}
        try:
            with open(self.path, encoding="utf-8") as fh:
                header = json.loads(fh.readline() or "null")
                if header != {"installation": _installation()}:
                    return
                for line in fh:
                    try:
                        key, raw = json.loads(line)
                    except ValueError:
                        continue
                    self.entries[key] = raw
        except (OSError, ValueError):
            self.entries = {}

    def get(self, key: str):
        """The stored parse (a matplotlib ``VectorParse``), or None."""
        raw = self.entries.get(key)
        if raw is None:
            return None
        try:
            return self._restore(raw)
        except (OSError, RuntimeError, ValueError, TypeError, IndexError):
            return None

    def put(self, key: str, parse) -> None:
        raw = _plain(parse)
        if raw is not None:
            self.entries[key] = self.new[key] = raw

    def save(self) -> None:
        """Append the parses added since the last save (a read-only cache folder is skipped)."""
        if not self.new:
            return
        lines = [json.dumps([k, v], separators=(",", ":")) for k, v in self.new.items()]
        self.new = {}
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fresh = not self.path.exists() or len(self.entries) > MAX_ENTRIES
            if fresh:  # a new store, or one grown too large: start it afresh, atomically
                fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
                with os.fdopen(fd, "w", encoding="utf-8") as fh:
                    fh.write(json.dumps({"installation": _installation()}) + "\n" + "\n".join(lines) + "\n")
                os.replace(tmp, self.path)
                return
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
            try:
                os.write(fd, ("\n".join(lines) + "\n").encode())
            finally:
                os.close(fd)
        except OSError:
            return

    def _restore(self, raw):
        from matplotlib.font_manager import get_font
        from matplotlib.mathtext import VectorParse

        width, height, depth, paths, glyphs, rects = raw
        fonts = []
        for path in paths:
            if path not in self._fonts:
                self._fonts[path] = get_font(path)
            fonts.append(self._fonts[path])
        out = [(fonts[g[0]], *g[1:]) for g in glyphs]
        return VectorParse(width, height, depth, out, [tuple(r) for r in rects])


def _plain(parse):
    """A VectorParse as JSON-plain lists (the glyphs' fonts as indices into a list of font
    files); None when it holds something that is not plain data."""
    paths: list[str] = []
    glyphs = []
    for glyph in parse.glyphs:
        font, *rest = glyph
        if getattr(font, "face_index", 0) != 0 or not getattr(font, "fname", None):
            return None
        path = str(font.fname)
        if path not in paths:
            paths.append(path)
        glyphs.append([paths.index(path), *(v if isinstance(v, int) else float(v) for v in rest)])
    rects = [[float(v) for v in r] for r in parse.rects]
    return [float(parse.width), float(parse.height), float(parse.depth), paths, glyphs, rects]
