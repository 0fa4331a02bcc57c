"""Report typesetting: parsed mathtext kept in the user cache, exact baselines, the text layer.

The store must change nothing but the time: a page written with a cold store, with a warm one
and with the store's parses restored in a new process are the same bytes.
"""

import os
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")

import pytest  # noqa: E402
from matplotlib.font_manager import FontProperties  # noqa: E402
from matplotlib.textpath import text_to_path  # noqa: E402

from usmc.reports import typeset  # noqa: E402
from usmc.reports.layout import Column, Document  # noqa: E402
from usmc.reports.mathstore import ParseStore, parse_key  # noqa: E402
from usmc.reports.pdf import write_pages  # noqa: E402

STRINGS = ["name", "gyp", r"$\dot{\psi}^{2} \frac{m R^{2}}{2}$", r"$\sqrt{x_{1}}$", "m/s\u00b2", "100 $ and 5 %"]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("USMC_CACHE_DIR", str(tmp_path / "cache"))
    typeset.measure.cache_clear()
    yield tmp_path / "cache"
    typeset.measure.cache_clear()


def _parse(s, size=9.0):
    prop = FontProperties(size=size, math_fontfamily="dejavusans")
    return text_to_path.mathtext_parser.parse(typeset.as_mathtext(s), 72, prop)


def test_store_round_trip_is_exact(cache):
    with typeset.mathtext_cache():
        fresh = {s: _parse(s) for s in STRINGS}
    store = ParseStore()  # a new store reads what the block appended
    prop = FontProperties(size=9.0, math_fontfamily="dejavusans")
    from matplotlib._mathtext import LoadFlags

    for s, parse in fresh.items():
        key = parse_key(typeset.as_mathtext(s), 72, prop, True, LoadFlags.NO_HINTING)
        restored = store.get(key)
        assert restored is not None, s
        assert (restored.width, restored.height, restored.depth) == (parse.width, parse.height, parse.depth)
        assert [(g[0].fname, *g[1:]) for g in restored.glyphs] == [(g[0].fname, *g[1:]) for g in parse.glyphs]
        assert [tuple(r) for r in restored.rects] == [tuple(r) for r in parse.rects]


def test_baseline_at_zero_and_box_unrounded(cache):
    """Letters on the baseline are drawn at y = 0 (matplotlib alone puts them up to a point
    higher, by rounding the box up to whole points), and the box is the unrounded one."""
    with typeset.mathtext_cache():
        for s in ("name", "gyp", "Model"):
            parse = _parse(s)
            assert all(abs(g[-1]) < 1e-9 for g in parse.glyphs), s
            assert parse.height != int(parse.height) or parse.depth != int(parse.depth)
    raw = _parse("gyp")  # outside the block: matplotlib's own rounding
    assert float(raw.height) == int(raw.height)


def test_dollar_sign_in_plain_text_is_kept(cache):
    with typeset.mathtext_cache():
        parse = _parse("100 $ and 5 %")
    chars = "".join(chr(g[2]) for g in parse.glyphs)
    assert chars == "100 $ and 5 %"


def _page(path):
    doc = Document(footer="typeset test")
    doc.heading("Heading", 1)
    doc.paragraph("Plain words, then $\\theta_{1} + \\dot{\\psi}$ inline, and a dollar: 5 $.")
    doc.table([Column("name"), Column("value", "r")], [["gyp", "1.5"], ["$m_{p}$", "22"]])
    doc.math([r"M(q) \ddot{q} = \frac{a}{b}"])
    return write_pages(doc.finish(), path)


def test_pdf_identical_cold_warm_and_new_process(cache, tmp_path):
    cold = _page(tmp_path / "cold.pdf").read_bytes()
    assert list((cache / "mathtext").glob("*.jsonl")), "the store was written"
    typeset.measure.cache_clear()
    warm = _page(tmp_path / "warm.pdf").read_bytes()
    assert warm == cold
    code = (
        "import matplotlib; matplotlib.use('Agg'); import sys; sys.path.insert(0, %r);"
        "from test_report_typeset import _page; _page(%r)"
    ) % (os.path.dirname(__file__), str(tmp_path / "other.pdf"))
    subprocess.run([sys.executable, "-c", code], check=True, env=dict(os.environ, USMC_CACHE_DIR=str(cache)))
    assert (tmp_path / "other.pdf").read_bytes() == cold


def test_text_is_extractable(cache, tmp_path):
    pypdf = pytest.importorskip("pypdf")
    text = pypdf.PdfReader(_page(tmp_path / "t.pdf")).pages[0].extract_text()
    assert "Plain words" in text and "Heading" in text and "gyp" in text


def test_damaged_store_lines_are_skipped(cache, tmp_path):
    _page(tmp_path / "a.pdf")
    path = next((cache / "mathtext").glob("*.jsonl"))
    n = len(ParseStore(path).entries)
    with open(path, "a") as fh:
        fh.write('["half a line", [1, 2\n')
    assert len(ParseStore(path).entries) == n
    typeset.measure.cache_clear()
    assert _page(tmp_path / "b.pdf").read_bytes() == (tmp_path / "a.pdf").read_bytes()


def test_report_modules_do_not_import_sympy():
    """sympy (most of a second) is imported only to simplify expressions, not to write a report
    of a model whose readable dynamics are cached."""
    code = "import sys, usmc.reports.pdf, usmc.reports.data; print('sympy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    assert out.strip() == "False"
