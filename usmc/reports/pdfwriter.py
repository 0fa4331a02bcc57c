"""A minimal deterministic PDF 1.4 writer whose text is drawn with Type 3 fonts.

The report draws its pages as PDF content streams (path operators for rules and plots, text
operators for glyphs); :class:`PdfWriter` turns those into a file.  Text uses one Type 3 font per
subset of at most 256 glyphs of one TrueType file: each glyph is a small content stream (its
outline, from :class:`usmc.reports.glyphs.GlyphOutlines`), painted in the current fill colour
(``d1`` glyphs), and a ``/ToUnicode`` CMap maps each one-byte code back to its character, so
that the text can be searched and extracted.

The output is a pure function of the input: objects are numbered in a fixed order, there are
no dates, and the file identifier is a hash of the file's body.  Every stream is
Flate-compressed.
"""

from __future__ import annotations

import hashlib
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from usmc.reports.glyphs import GlyphOutlines, Outline

#: Glyphs per Type 3 font (codes are one byte).
SUBSET_SIZE = 256

#: zlib compression level of every stream.
COMPRESSION = 6


def pdf_string(s: str) -> bytes:
    """A PDF text string: literal with ``( ) \\`` escaped if Latin-1, else UTF-16BE hex with BOM."""
    try:
        raw = s.encode("latin-1")
    except UnicodeEncodeError:
        return b"<feff" + s.encode("utf-16-be").hex().encode() + b">"
    return b"(" + raw.replace(b"\\", b"\\\\").replace(b"(", b"\\(").replace(b")", b"\\)").replace(b"\r", b"\\r") + b")"


def pdf_name(s: str) -> str:
    """A PDF name (without the slash): characters outside ``!``..``~`` and delimiters as ``#xx``."""
    out = []
    for b in s.encode("utf-8"):
        if b < 0x21 or b > 0x7E or chr(b) in "#()<>[]{}/%":
            out.append(f"#{b:02x}")
        else:
            out.append(chr(b))
    return "".join(out)


def _utf16_hex(ccode: int) -> str:
    """A code point as UTF-16BE hex (a surrogate pair above U+FFFF)."""
    if ccode > 0xFFFF:
        v = ccode - 0x10000
        return f"{0xD800 + (v >> 10):04X}{0xDC00 + (v & 0x3FF):04X}"
    return f"{ccode:04X}"


def to_unicode_cmap(ccodes: list[int]) -> bytes:
    """The ToUnicode CMap of a one-byte font whose code ``i`` is the character ``ccodes[i]``."""
    lines = [
        "/CIDInit /ProcSet findresource begin",
        "12 dict begin",
        "begincmap",
        "/CIDSystemInfo << /Registry (Adobe) /Ordering (UCS) /Supplement 0 >> def",
        "/CMapName /Adobe-Identity-UCS def",
        "/CMapType 2 def",
        "1 begincodespacerange",
        "<00> <FF>",
        "endcodespacerange",
    ]
    entries = [(code, c) for code, c in enumerate(ccodes) if 0 <= c <= 0x10FFFF and not 0xD800 <= c <= 0xDFFF]
    for start in range(0, len(entries), 100):  # at most 100 entries per block
        block = entries[start : start + 100]
        lines.append(f"{len(block)} beginbfchar")
        lines.extend(f"<{code:02X}> <{_utf16_hex(c)}>" for code, c in block)
        lines.append("endbfchar")
    lines += ["endcmap", "CMapName currentdict /CMap defineresource pop", "end", "end"]
    return "\n".join(lines).encode("ascii")


@dataclass
class _Subset:
    """One Type 3 font: up to 256 glyphs of one font file, in code order."""

    name: str
    font_file: str
    glyph_names: list[str] = field(default_factory=list)
    outlines: list[Outline] = field(default_factory=list)
    ccodes: list[int] = field(default_factory=list)


def _stream(body: bytes, extra: str = "") -> bytes:
    """A Flate-compressed stream object body (dictionary and stream)."""
    data = zlib.compress(body, COMPRESSION)
    return b"<< /Length %d /Filter /FlateDecode%s >>\nstream\n%s\nendstream" % (len(data), extra.encode(), data)


class PdfWriter:
    """Pages of PDF content streams, and the Type 3 fonts their text uses, as one PDF file.

    Parameters
    ----------
    metadata : dict of str to str, optional
        Document information entries (``Title``, ``Author``, ``Subject``, ``Creator`` ...).
    glyphs : GlyphOutlines, optional
        Where outlines come from; by default the store of the user cache folder.
    """

    def __init__(self, metadata: dict[str, str] | None = None, glyphs: GlyphOutlines | None = None):
        self.metadata = dict(metadata or {})
        self.glyphs = glyphs if glyphs is not None else GlyphOutlines()
        self._pages: list[tuple[float, float, bytes]] = []
        self._subsets: list[_Subset] = []
        self._open: dict[str, _Subset] = {}  # font file -> its subset with room left
        self._codes: dict[tuple[str, int, int], tuple[str, int]] = {}

    def glyph(self, font_file: str, glyph_index: int, ccode: int) -> tuple[str, int]:
        """The font resource name (``"F1"`` ...) and one-byte code that draw a glyph.

        A glyph is registered on first use, in the subset of its font file that has room; a
        glyph drawn for two characters (``ccode``) gets two codes, so that each maps back to its
        own character.
        """
        key = (font_file, glyph_index, ccode)
        found = self._codes.get(key)
        if found is not None:
            return found
        outline = self.glyphs.get(font_file, glyph_index)
        subset = self._open.get(font_file)
        if subset is None or len(subset.ccodes) >= SUBSET_SIZE:
            subset = _Subset(f"F{len(self._subsets) + 1}", font_file)
            self._subsets.append(subset)
            self._open[font_file] = subset
        code = len(subset.ccodes)
        name = f"g{glyph_index}"
        if name in subset.glyph_names:
            name = f"g{glyph_index}.{code}"
        subset.glyph_names.append(name)
        subset.outlines.append(outline)
        subset.ccodes.append(ccode)
        self._codes[key] = found = (subset.name, code)
        return found

    def add_page(self, width: float, height: float, content: bytes) -> None:
        """Add a page of ``width`` x ``height`` points (origin bottom left).

        ``content`` is the page's content stream, uncompressed PDF operators; every page shares
        one resource dictionary holding all fonts.
        """
        self._pages.append((float(width), float(height), zlib.compress(bytes(content), COMPRESSION)))

    def _objects(self) -> list[bytes]:
        """Every object's body, object ``i + 1`` at index ``i``."""
        n_pages = len(self._pages)
        first_font = 5 + 2 * n_pages
        font_ids: list[int] = []
        next_id = first_font
        for subset in self._subsets:
            font_ids.append(next_id)
            next_id += 2 + len(subset.ccodes)  # font, ToUnicode, one CharProc per glyph
        page_ids = [5 + 2 * i for i in range(n_pages)]
        objs: list[bytes] = [
            b"<< /Type /Catalog /Pages 2 0 R >>",
            b"<< /Type /Pages /Kids [%s] /Count %d >>" % (" ".join(f"{i} 0 R" for i in page_ids).encode(), n_pages),
            b"<< "
            + b" ".join(b"/" + pdf_name(k).encode() + b" " + pdf_string(v) for k, v in self.metadata.items())
            + b" >>",
            b"<< /ProcSet [/PDF /Text] /Font << "
            + " ".join(f"/{s.name} {i} 0 R" for s, i in zip(self._subsets, font_ids, strict=True)).encode()
            + b" >> >>",
        ]
        for k, (width, height, data) in enumerate(self._pages):
            objs.append(
                b"<< /Type /Page /Parent 2 0 R /MediaBox [0 0 %s %s] /Resources 4 0 R /Contents %d 0 R >>"
                % (_fmt(width).encode(), _fmt(height).encode(), page_ids[k] + 1)
            )
            objs.append(b"<< /Length %d /Filter /FlateDecode >>\nstream\n%s\nendstream" % (len(data), data))
        for subset, fid in zip(self._subsets, font_ids, strict=True):
            objs.extend(self._font_objects(subset, fid))
        return objs

    @staticmethod
    def _font_objects(subset: _Subset, fid: int) -> list[bytes]:
        """A subset's font dictionary, ToUnicode CMap and CharProcs (objects ``fid``, ``fid + 1`` ...)."""
        outlines = subset.outlines
        bbox = (
            min(o.bbox[0] for o in outlines),
            min(o.bbox[1] for o in outlines),
            max(o.bbox[2] for o in outlines),
            max(o.bbox[3] for o in outlines),
        )
        names = subset.glyph_names
        charprocs = " ".join(f"/{g} {fid + 2 + i} 0 R" for i, g in enumerate(names))
        font = (
            f"<< /Type /Font /Subtype /Type3 /Name /{subset.name} /FontMatrix [0.001 0 0 0.001 0 0]"
            f" /FontBBox [{bbox[0]} {bbox[1]} {bbox[2]} {bbox[3]}] /Resources << >>"
            f" /Encoding << /Type /Encoding /Differences [0 {' '.join('/' + g for g in names)}] >>"
            f" /CharProcs << {charprocs} >> /FirstChar 0 /LastChar {len(names) - 1}"
            f" /Widths [{' '.join(str(o.advance) for o in outlines)}] /ToUnicode {fid + 1} 0 R >>"
        )
        objs = [font.encode("ascii"), _stream(to_unicode_cmap(subset.ccodes))]
        for o in outlines:
            b = o.bbox
            objs.append(_stream(f"{o.advance} 0 {b[0]} {b[1]} {b[2]} {b[3]} d1\n{o.ops}\nf".encode("ascii")))
        return objs

    def tobytes(self) -> bytes:
        """The PDF file."""
        objs = self._objects()
        parts = [b"%PDF-1.4\n%\xe2\xe3\xcf\xd3\n"]
        offsets = []
        pos = len(parts[0])
        for i, body in enumerate(objs, start=1):
            chunk = b"%d 0 obj\n%s\nendobj\n" % (i, body)
            offsets.append(pos)
            parts.append(chunk)
            pos += len(chunk)
        digest = hashlib.md5(b"".join(parts), usedforsecurity=False).hexdigest()
        xref = [b"xref\n0 %d\n0000000000 65535 f \n" % (len(objs) + 1)]
        xref.extend(b"%010d 00000 n \n" % off for off in offsets)
        trailer = b"trailer\n<< /Size %d /Root 1 0 R /Info 3 0 R /ID [<%s> <%s>] >>\nstartxref\n%d\n%%%%EOF\n" % (
            len(objs) + 1,
            digest.encode(),
            digest.encode(),
            pos,
        )
        return b"".join(parts) + b"".join(xref) + trailer

    def write(self, path: str | Path) -> None:
        """Write :meth:`tobytes` to ``path`` (renaming into place atomically is the caller's job)."""
        Path(path).write_bytes(self.tobytes())


def _fmt(v: float) -> str:
    """A number with at most 3 decimals, trailing zeros stripped."""
    s = f"{v:.3f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s
