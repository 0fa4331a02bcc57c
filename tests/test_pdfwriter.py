"""The Type 3 PDF writer (usmc.reports.pdfwriter) and its glyph outline store (usmc.reports.glyphs).

References: matplotlib's own Type 3 glyph procedures and PDF output, pypdf's text extraction
and parser, and poppler's rasteriser (pdftoppm).
"""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
pypdf = pytest.importorskip("pypdf")

from matplotlib.backends.backend_pdf import _get_pdf_charprocs  # noqa: E402
from matplotlib.font_manager import FontProperties, get_font  # noqa: E402
from matplotlib.mathtext import MathTextParser  # noqa: E402

from usmc.reports import glyphs as glyphs_mod  # noqa: E402
from usmc.reports.glyphs import GlyphOutlines, Outline, read_outline  # noqa: E402
from usmc.reports.pdfwriter import PdfWriter, pdf_string  # noqa: E402

TTF = Path(matplotlib.get_data_path()) / "fonts" / "ttf"
#: Minus U+2212, Greek, math symbols, and U+10300 (above U+FFFF: a UTF-16 surrogate pair).
SENTENCE = r"Gain $k_\theta = -3.5$ for $\alpha \leq \sum_i x_i$ and Old Italic " + "\U00010300 end."
#: What pypdf extracts: mathtext's sub/superscripts come out on their own lines.
EXPECTED_WORDS = "Gain kθ = \u22123.5 for α ≤ ∑ i xi and Old Italic \U00010300 end.".split()


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh user cache folder (the glyph store lives in its ``glyphs`` folder)."""
    monkeypatch.setenv("USMC_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _parse(s: str = SENTENCE, size: float = 9.0):
    return MathTextParser("path").parse(s, 72, FontProperties(size=size))


def _text_ops(writer: PdfWriter, glyphs, x0: float, y0: float) -> str:
    """The text operators the report's canvas emits for a list of mathtext glyphs at (x0, y0)."""
    out = ["0 0 0 rg", "BT"]
    px = py = 0.0
    font = None
    for font_file, size, ccode, index, ox, oy in glyphs:
        name, code = writer.glyph(font_file, index, ccode)
        if (name, size) != font:
            out.append(f"/{name} {size:g} Tf")
            font = (name, size)
        x, y = x0 + ox, y0 + oy
        out.append(f"{x - px:.3f} {y - py:.3f} Td <{code:02x}> Tj")
        px, py = x, y
    out.append("ET")
    return "\n".join(out)


def _plain_glyphs(parse) -> list[tuple[str, float, int, int, float, float]]:
    return [(str(f.fname), float(s), int(c), int(i), float(ox), float(oy)) for f, s, c, i, ox, oy in parse.glyphs]


def _tokens(proc: bytes) -> list[str]:
    return proc.decode("ascii").split()


def _charproc(o: Outline) -> bytes:
    b = o.bbox
    return f"{o.advance} 0 {b[0]} {b[1]} {b[2]} {b[3]} d1\n{o.ops}\nf".encode()


# ---------------------------------------------------------------------------------------- outlines


@pytest.mark.parametrize(
    ("font_name", "chars"),
    [
        ("DejaVuSans.ttf", "Aagjy0Q@&%\u2212\u2211\u222b\u03b8\u00e9"),
        ("DejaVuSans-Oblique.ttf", "xyzk\u03b1\u03b8\u03c9fS"),
        ("DejaVuSans-Bold.ttf", "BMW8g?"),
        ("cmex10.ttf", None),
    ],
)
def test_outlines_agree_with_matplotlib_type3_procs(font_name, chars):
    """Same advance and bbox as matplotlib's Type 3 CharProcs; path numbers within 1 unit.

    matplotlib rounds the outline points to integers before converting quadratics to cubics,
    so a cubic control point of its differs from the exact one by at most 1/2 (input rounding,
    weights 1/3 and 2/3) + 1/2 (output rounding) = 1 unit of the 1000-unit em.
    """
    path = str(TTF / font_name)
    font = get_font(path)
    if chars is None:
        indices = sorted(set(font.get_charmap().values()))[:40]
    else:
        indices = [font.get_char_index(ord(c)) for c in chars]
    assert all(indices)
    ref = _get_pdf_charprocs(path, indices)
    for index in indices:
        mine = _tokens(_charproc(read_outline(path, index)))
        theirs = _tokens(ref[font.get_glyph_name(index)])
        assert mine[:7] == theirs[:7], (font_name, index)  # advance 0 bbox d1
        assert [t for t in mine if t[0].isalpha()] == [t for t in theirs if t[0].isalpha()], (font_name, index)
        a = np.array([float(t) for t in mine if not t[0].isalpha()])
        b = np.array([float(t) for t in theirs if not t[0].isalpha()])
        assert a.shape == b.shape and np.max(np.abs(a - b), initial=0.0) <= 1.0 + 1e-9, (font_name, index)


def test_quadratic_becomes_the_exact_cubic():
    """A quadratic (0,0) q=(30,60) (90,0) becomes controls (20,40) and (50,40) (2/3 rule)."""
    ops = glyphs_mod.path_ops([(0, 0), (30, 60), (90, 0), (0, 0)], [1, 3, 3, 79], 1.0)
    assert ops == "0 0 m\n20 40 50 40 90 0 c\nh"
    assert glyphs_mod.path_ops([(1, 1), (2, 3)], [1, 2], 1 / 3) == "0.33 0.33 m\n0.67 1 l"


# ---------------------------------------------------------------------------------------- pages


def _sentence_pdf(cache_store: GlyphOutlines | None = None) -> bytes:
    w = PdfWriter({"Title": "A (test) \\ page", "Creator": "usmc"}, glyphs=cache_store)
    w.add_page(300, 100, _text_ops(w, _plain_glyphs(_parse()), 10, 50).encode())
    return w.tobytes()


def test_sentence_extracts_with_pypdf(cache):
    data = _sentence_pdf()
    reader = pypdf.PdfReader(io.BytesIO(data), strict=True)
    text = reader.pages[0].extract_text()
    assert text.split() == EXPECTED_WORDS
    assert reader.metadata["/Title"] == "A (test) \\ page"
    assert float(reader.pages[0].mediabox.width) == 300


def test_structure_and_determinism(cache):
    data = _sentence_pdf()
    assert data == _sentence_pdf()
    assert data.startswith(b"%PDF-1.4\n")
    # Every xref offset points at its object's header; startxref points at the table.
    start = int(data.rsplit(b"startxref\n", 1)[1].split(b"\n")[0])
    assert data[start:].startswith(b"xref\n")
    lines = data[start:].split(b"\n")
    count = int(lines[1].split()[1])
    for num in range(1, count):
        off = int(lines[2 + num][:10])
        assert data[off:].startswith(b"%d 0 obj\n" % num)
    assert b"/ID [<" in data and b"Date" not in data


def test_pdf_strings():
    assert pdf_string("a(b)\\c") == b"(a\\(b\\)\\\\c)"
    assert pdf_string("\u03b8") == b"<feff03b8>"


def test_more_than_256_glyphs_make_a_second_subset(cache):
    path = str(TTF / "DejaVuSans.ttf")
    font = get_font(path)
    chars = [chr(c) for c in [*range(0x41, 0x5B), *range(0x61, 0x7B), *range(0xC0, 0x100), *range(0x100, 0x180)]]
    chars += [chr(c) for c in range(0x410, 0x450)]
    assert len(chars) > 256
    w = PdfWriter()
    lines, ops = [chars[i : i + 40] for i in range(0, len(chars), 40)], []
    for row, line in enumerate(lines):
        glyphs = []
        x = 0.0
        for c in line:
            glyphs.append((path, 8.0, ord(c), font.get_char_index(ord(c)), x, -12.0 * row))
            x += 8.0
        ops.append(_text_ops(w, glyphs, 10, 780))
    w.add_page(612, 792, "\n".join(ops).encode())
    data = w.tobytes()
    assert b"/F2 " in data and b"/F3 " not in data
    assert w.glyph(path, font.get_char_index(ord(chars[256])), ord(chars[256])) == ("F2", 0)
    text = pypdf.PdfReader(io.BytesIO(data)).pages[0].extract_text()
    assert "".join(text.split()) == "".join(chars)


# ---------------------------------------------------------------------------------------- warm store

_WARM_SCRIPT = """
import json, sys
from usmc.reports.pdfwriter import PdfWriter
glyphs, content = json.loads(sys.stdin.read())
w = PdfWriter({"Title": "A (test) \\\\ page", "Creator": "usmc"})
codes = [w.glyph(f, i, c) for f, i, c in glyphs]
w.add_page(300, 100, content.encode())
open(sys.argv[1], "wb").write(w.tobytes())
print(json.dumps([codes, sorted(m for m in sys.modules if m.split(".")[0] == "matplotlib")]))
"""


def test_warm_store_same_bytes_without_matplotlib(cache, tmp_path):
    """A second process with every outline stored writes the same bytes and never imports matplotlib."""
    store = GlyphOutlines()
    w = PdfWriter({"Title": "A (test) \\ page", "Creator": "usmc"}, glyphs=store)
    glyphs = _plain_glyphs(_parse())
    content = _text_ops(w, glyphs, 10, 50)
    w.add_page(300, 100, content.encode())
    data = w.tobytes()
    assert data == _sentence_pdf()
    store.save()
    assert store.path.parent == cache / "glyphs" and store.path.exists()
    out = tmp_path / "warm.pdf"
    proc = subprocess.run(
        [sys.executable, "-c", _WARM_SCRIPT, str(out)],
        input=json.dumps([[(f, i, c) for f, _, c, i, _, _ in glyphs], content]),
        capture_output=True,
        text=True,
        env={**os.environ, "USMC_CACHE_DIR": str(cache)},
        check=True,
    )
    codes, modules = json.loads(proc.stdout)
    assert modules == []
    assert [tuple(c) for c in codes] == [w.glyph(f, i, c) for f, _, c, i, _, _ in glyphs]
    assert out.read_bytes() == data


# ---------------------------------------------------------------------------------------- store


def test_store_round_trip_damage_and_other_installation(cache, monkeypatch):
    path = str(TTF / "DejaVuSans-Oblique.ttf")
    font = get_font(path)
    indices = [font.get_char_index(ord(c)) for c in "x\u03b1\u2211"]
    store = GlyphOutlines()
    outlines = {i: store.get(path, i) for i in indices}
    store.save()
    # Damage: a truncated line and a line of the wrong shape, between good ones.
    lines = store.path.read_text(encoding="utf-8").splitlines()
    lines.insert(2, lines[2][: len(lines[2]) // 2])
    lines.insert(2, '[["x", 1], [1, [0, 0], "h"]]')
    store.path.write_text("\n".join(lines) + "\n", encoding="utf-8")

    def no_font(*args):
        raise AssertionError("font read on a warm store")

    monkeypatch.setattr(glyphs_mod, "read_outline", no_font)
    again = GlyphOutlines()
    assert {i: again.get(path, i) for i in indices} == outlines
    assert len(again.entries) == len(indices)
    # A store written by another matplotlib installation is ignored, and replaced on saving.
    lines[0] = json.dumps({"installation": "0.0|/elsewhere|1"})
    store.path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    other = GlyphOutlines()
    assert other.entries == {}
    monkeypatch.setattr(glyphs_mod, "read_outline", read_outline)
    other.get(path, indices[0])
    other.save()
    fresh = GlyphOutlines()
    assert fresh.entries == {(path, indices[0]): outlines[indices[0]]}


# ---------------------------------------------------------------------------------------- rendering


def _pgm(data: bytes) -> np.ndarray:
    """A binary PGM (P5) image as a float array in [0, 1]."""
    head = re.match(rb"P5\s+(\d+)\s+(\d+)\s+(\d+)\s", data)
    assert head is not None
    w, h, _ = (int(v) for v in head.groups())
    return np.frombuffer(data[head.end() :], dtype=np.uint8, count=w * h).reshape(h, w) / 255.0


def _render(pdf: Path, dpi: int = 100) -> tuple[np.ndarray, str]:
    proc = subprocess.run(
        ["pdftoppm", "-r", str(dpi), "-gray", "-singlefile", str(pdf)], capture_output=True, check=True
    )
    return _pgm(proc.stdout), proc.stderr.decode()


@pytest.mark.skipif(shutil.which("pdftoppm") is None, reason="pdftoppm (poppler) not installed")
def test_rendering_agrees_with_matplotlib_pdf(cache, tmp_path):
    """poppler renders our page and matplotlib's Type 3 PDF of the same text alike.

    Both draw the same outlines at the same place; they differ by matplotlib's rounding of
    outline points to integer em/1000 units, which moves edges by a small fraction of a pixel
    at 100 dpi.  Measured (poppler 100 dpi, 8-bit grey): mean absolute difference 1.1e-4 of full
    scale, largest pixel 0.30, total ink within 0.5 %; the same page shifted by one pixel gives a
    mean difference of 0.017.  Tolerances: mean 1e-3 (9x measured, 17x below a one-pixel
    shift), largest pixel 0.6, ink within 2 %.
    """
    from matplotlib.figure import Figure

    with matplotlib.rc_context({"pdf.fonttype": 3, "pdf.compression": 0}):
        fig = Figure(figsize=(4, 1))
        fig.patch.set_visible(False)
        fig.text(0.05, 0.4, SENTENCE, fontsize=9)
        ref_pdf = tmp_path / "matplotlib.pdf"
        fig.savefig(ref_pdf, format="pdf")
    m = re.search(rb"1 0 -?0 1 ([-\d.]+) ([-\d.]+) cm", ref_pdf.read_bytes())
    assert m is not None
    x0, y0 = float(m.group(1)), float(m.group(2))
    w = PdfWriter()
    w.add_page(288, 72, _text_ops(w, _plain_glyphs(_parse()), x0, y0).encode())
    ours_pdf = tmp_path / "ours.pdf"
    w.write(ours_pdf)
    ours, err = _render(ours_pdf)
    ref, _ = _render(ref_pdf)
    assert err == ""
    assert ours.shape == ref.shape == (100, 400)
    ink = float(np.mean(ref < 0.5))
    assert 0.01 < ink < 0.1  # the text is there (measured 0.017)
    diff = np.abs(ours - ref)
    assert float(diff.mean()) < 1e-3
    assert float(diff.max()) < 0.6
    assert abs(float((1 - ours).sum() / (1 - ref).sum()) - 1) < 0.02
