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

#: Changes when what is stored for a key changes (3: keyed by string, size and weight only).
KEY_VERSION = 3

_DECODER = json.JSONDecoder()

#: Entries above which the store starts afresh (a few reports of every built-in model fit).
MAX_ENTRIES = 50_000


def installation() -> str:
    """The matplotlib installation parses and glyph outlines come from: its version and package
    folder, read without importing matplotlib (the warm path of a report never imports it)."""
    import importlib.util

    spec = importlib.util.find_spec("matplotlib")
    folder = Path(spec.origin).parent if spec is not None and spec.origin else None
    if folder is None:
        return "matplotlib missing"
    version = "unknown"
    try:
        text = (folder / "_version.py").read_text(encoding="utf-8")
        version = text.split("version = ")[1].split("\n")[0].strip().strip("'\"")
    except (OSError, IndexError):
        from importlib.metadata import PackageNotFoundError
        from importlib.metadata import version as package_version

        try:
            version = package_version("matplotlib")
        except PackageNotFoundError:
            pass
    return f"{version}|{folder / 'mpl-data'}"


def store_path() -> Path:
    """The store of this matplotlib installation."""
    from usmc.cache import cache_folder

    tag = hashlib.sha256(installation().encode()).hexdigest()[:16]
    return cache_folder("mathtext") / f"{tag}.jsonl"


def parse_key(s: str, size: float, weight: str) -> str:
    """Everything a parse depends on besides the installation: the mathtext string, the font
    size in points and the weight (the family is matplotlib's default sans-serif, the math
    font set DejaVu Sans, the resolution 72 dpi)."""
    return repr((KEY_VERSION, s, float(size), weight))


class ParseStore:
    """Vector parses by :func:`parse_key`, read from and appended to :func:`store_path`.

    The store is a JSON-lines file, one ``[key, parse]`` per line, appended with one write per
    report (concurrent reports append whole lines; a damaged line is skipped on reading).
    """

    def __init__(self, path: Path | None = None):
        self.path = path if path is not None else store_path()
        self.entries: dict = {}  # key -> parse as plain lists, or its undecoded line
        self.new: dict = {}
        self._valid = False  # the file exists and is of this installation: append to it
        try:
            with open(self.path, encoding="utf-8") as fh:
                header = json.loads(fh.readline() or "null")
                if header != {"installation": installation()}:
                    return
                self._valid = True
                for line in fh:
                    # Only the key is decoded here (a report uses a few of the stored parses);
                    # a line cut short by an interrupted append is skipped.
                    if not line.rstrip().endswith("]]"):
                        continue
                    try:
                        key, _ = _DECODER.raw_decode(line, 1)
                    except ValueError:
                        continue
                    if isinstance(key, str):
                        self.entries[key] = line
        except (OSError, ValueError):
            self.entries = {}

    def get(self, key: str):
        """The stored parse as (width, height, depth, glyphs, rects) (the fields of
        :class:`usmc.reports.typeset.Parse`), or None."""
        raw = self.entries.get(key)
        if raw is None:
            return None
        try:
            if isinstance(raw, str):
                raw = self.entries[key] = json.loads(raw)[1]
            return self._restore(raw)
        except (ValueError, TypeError, IndexError, KeyError):
            return None

    def put(self, key: str, parse) -> None:
        """Keep a parse (width, height, depth, glyphs, rects) under ``key``."""
        self.entries[key] = self.new[key] = _plain(parse)

    def save(self) -> None:
        """Append the parses added since the last save (a read-only cache folder is skipped)."""
        if not self.new:
            return
        lines = [json.dumps([k, v], separators=(",", ":")) for k, v in self.new.items()]
        self.new = {}
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fresh = not self._valid or not self.path.exists() or len(self.entries) > MAX_ENTRIES
            if fresh:  # a new store, another installation's, or one grown too large: start afresh, atomically
                fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
                with os.fdopen(fd, "w", encoding="utf-8") as fh:
                    fh.write(json.dumps({"installation": installation()}) + "\n" + "\n".join(lines) + "\n")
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

    def _restore(self, raw):
        # JSON keeps Python's floats and ints exactly (what _plain wrote is what is read)
        width, height, depth, paths, glyphs, rects = raw
        out = tuple([(paths[f], fs, code, index, x, y) for f, fs, code, index, x, y in glyphs])
        return width, height, depth, out, tuple(map(tuple, rects))


def _plain(parse):
    """A parse (width, height, depth, glyphs, rects) as JSON-plain lists (the glyphs' fonts as
    indices into a list of font files)."""
    width, height, depth, glyph_list, rect_list = parse
    paths: list[str] = []
    glyphs = []
    for path, *rest in glyph_list:
        if path not in paths:
            paths.append(path)
        glyphs.append([paths.index(path), *rest])
    return [width, height, depth, paths, glyphs, [list(r) for r in rect_list]]
