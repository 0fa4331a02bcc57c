"""Report typesetting: parses as plain data kept in the user cache, exact baselines, and pages
written without matplotlib once every string and glyph is cached.

The store must change nothing but the time: a page written with a cold store, with a warm one
and with the store's parses restored in a new process are the same bytes.
"""

import os
import subprocess
import sys

import pytest
from matplotlib.font_manager import FontProperties
from matplotlib.mathtext import MathTextParser

from usmc.reports import typeset
from usmc.reports.mathstore import ParseStore, parse_key

STRINGS = ["name", "gyp", r"$\dot{\psi}^{2} \frac{m R^{2}}{2}$", r"$\sqrt{x_{1}}$", "m/s\u00b2", "100 $ and 5 %"]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("USMC_CACHE_DIR", str(tmp_path / "cache"))
    typeset.reset()
    yield tmp_path / "cache"
    typeset.reset()


def _matplotlib(s, size=9.0):
    """matplotlib's own vector parse (its rounding of the box, no store)."""
    prop = FontProperties(size=size, math_fontfamily="dejavusans")
    return MathTextParser("path").parse(typeset.as_mathtext(s), 72, prop)


def test_store_round_trip_is_exact(cache):
    with typeset.typesetting():
        fresh = {s: typeset.parse(s, 9.0) for s in STRINGS}
    store = ParseStore()  # a new store reads what the block appended
    for s, parse in fresh.items():
        restored = store.get(parse_key(typeset.as_mathtext(s), 9.0, "normal"))
        assert typeset.Parse(*restored) == parse, s


def test_parse_agrees_with_matplotlib(cache):
    """Same glyphs (font file, size, character, index) and x positions as matplotlib's parse,
    the width before matplotlib rounds it up to whole points; y moved down by matplotlib's
    rounding of the box height up to whole points (at most 1 pt), which puts letters on the
    baseline at y = 0."""
    for s in STRINGS:
        mine, theirs = typeset.parse(s, 9.0), _matplotlib(s)
        assert [g[:4] for g in mine.glyphs] == [(g[0].fname, *g[1:4]) for g in theirs.glyphs], s
        assert [g[4] for g in mine.glyphs] == pytest.approx([g[4] for g in theirs.glyphs], abs=1e-12)
        shifts = {round(g[5] - m[5], 9) for g, m in zip(theirs.glyphs, mine.glyphs)}
        assert len(shifts) <= 1 and all(0.0 <= d < 1.0 for d in shifts), s
        assert theirs.width - 1.0 < mine.width <= theirs.width  # matplotlib rounds the width up too


def test_baseline_at_zero_and_box_unrounded(cache):
    """Letters on the baseline are drawn at y = 0 (matplotlib alone puts them up to a point
    higher, by rounding the box up to whole points), and the box is the unrounded one."""
    for s in ("name", "gyp", "Model"):
        parse = typeset.parse(s, 9.0)
        assert all(abs(g[-1]) < 1e-9 for g in parse.glyphs), s
        assert parse.height != int(parse.height) or parse.depth != int(parse.depth)
    raw = _matplotlib("gyp")
    assert float(raw.height) == int(raw.height)


def test_dollar_sign_in_plain_text_is_kept(cache):
    chars = "".join(chr(g[2]) for g in typeset.parse("100 $ and 5 %", 9.0).glyphs)
    assert chars == "100 $ and 5 %"


#: A page of each kind of block (text, table, math, a plot, a log-scale plot), as source: run
#: here and in a process that must not import matplotlib.
PAGE = r"""
import numpy as np

from usmc.reports import figures
from usmc.reports.layout import Column, Document
from usmc.reports.pdf import write_pages


def page(path):
    doc = Document(footer="typeset test")
    doc.heading("Heading", 1)
    doc.paragraph(r"Plain words, then $\theta_{1} + \dot{\psi}$ inline, and a dollar: 5 $.")
    doc.table([Column("name"), Column("value", "r")], [["gyp", "1.5"], ["$m_{p}$", "22"]])
    doc.math([r"M(q) \ddot{q} = \frac{a}{b}"])
    t = np.linspace(0.0, 5.0, 501)
    runs = [("usmc", t, np.sin(t)), ("linear", t, np.exp(-t))]
    doc.figure(2.0, lambda axes: figures.plot_compare(runs, r"$\theta$ (rad)", axes[0], desired=(t, 0 * t)))
    doc.figure(2.0, lambda axes: figures.plot_lyapunov(t, np.exp(-3 * t), axes[0]))
    return write_pages(doc.finish(), path)
"""


def _page(path):
    scope: dict = {}
    exec(PAGE, scope)
    return scope["page"](path)


def test_pdf_identical_cold_warm_and_new_process(cache, tmp_path):
    """The same bytes from a cold store, a warm one, and a new process, which (every parse and
    glyph outline stored) imports no matplotlib module."""
    cold = _page(tmp_path / "cold.pdf").read_bytes()
    assert list((cache / "mathtext").glob("*.jsonl")), "the store was written"
    assert list((cache / "glyphs").glob("*.jsonl")), "the glyph outlines were kept"
    typeset.reset()
    warm = _page(tmp_path / "warm.pdf").read_bytes()
    assert warm == cold
    code = PAGE + (
        f"\npage({str(tmp_path / 'other.pdf')!r})\nimport sys\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib'))"
    )
    env = dict(os.environ, USMC_CACHE_DIR=str(cache))
    out = subprocess.run([sys.executable, "-c", code], check=True, env=env, capture_output=True, text=True)
    assert (tmp_path / "other.pdf").read_bytes() == cold
    assert out.stdout.strip() == "[]"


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
    typeset.reset()
    assert _page(tmp_path / "b.pdf").read_bytes() == (tmp_path / "a.pdf").read_bytes()


def test_report_modules_do_not_import_sympy():
    """sympy (most of a second) is imported only to simplify expressions, not to write a report
    of a model whose readable dynamics are cached."""
    code = "import sys, usmc.reports.pdf, usmc.reports.data; print('sympy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    assert out.strip() == "False"
