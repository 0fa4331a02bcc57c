"""A small flowing page layout: headings, paragraphs, tables, math, symbolic matrices and
plots, stacked top to bottom on A4 portrait pages (:class:`usmc.reports.canvas.Page`).

Every block is measured before it is placed (every string is a mathtext parse,
:mod:`usmc.reports.typeset`), so nothing runs off a page: a block that does not fit starts a
new page, a table too wide for the page is set in a smaller font, a matrix entry too wide for
its cell is named in the cell and written out below the matrix, broken across lines at its
terms, and plot axes are shrunk until their labels lie inside the block
(:meth:`Document.figure`).  :func:`usmc.reports.canvas.overflow` lists anything that still
crosses a page edge (used by the tests).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from usmc.reports.canvas import Page
from usmc.reports.latex import display_fractions
from usmc.reports.plot import Axes
from usmc.reports.typeset import is_math as _is_math
from usmc.reports.typeset import measure, wrap

A4 = (8.27, 11.69)
MARGIN_X = 0.75
MARGIN_TOP = 0.7
MARGIN_BOTTOM = 0.75
BODY = 9.0
SMALL = 7.5
MIN_FONT = 5.5
#: Fraction of the width that lines of estimated width may fill.
SAFETY = 0.94


@dataclass
class Column:
    """Table column: alignment ``"l"``, ``"r"``, ``"c"``; ``wrap`` = max width in inches."""

    header: str
    align: str = "l"
    wrap: float | None = None


class Document:
    """Pages of a report, filled top to bottom.

    Parameters
    ----------
    footer : str
        Left part of every page's footer; the page number is added on the right.
    """

    def __init__(self, footer: str = ""):
        self.footer = footer
        self.pages: list[Page] = []
        self.sections: dict[str, int] = {}  # section heading -> page number (from 1)
        self._contents: list = []  # (heading, placed text of its page number), filled in finish()
        self.y = 0.0
        self.width = A4[0] - 2 * MARGIN_X
        self._new_page()

    # ------------------------------------------------------------------ pages
    def _new_page(self):
        self.pages.append(Page(*A4))
        self.y = MARGIN_TOP

    @property
    def page(self) -> Page:
        return self.pages[-1]

    @property
    def bottom(self) -> float:
        return A4[1] - MARGIN_BOTTOM

    def room(self) -> float:
        """Inches left on the current page."""
        return self.bottom - self.y

    def need(self, height: float):
        """Start a new page unless ``height`` inches fit on this one."""
        if self.y + height > self.bottom and self.y > MARGIN_TOP + 1e-9:
            self._new_page()

    def new_page(self):
        if self.y > MARGIN_TOP + 1e-9:
            self._new_page()

    def space(self, inches: float):
        self.y = min(self.y + inches, self.bottom)

    def text_at(self, x: float, y: float, s: str, size: float = BODY, **kw):
        """Place text with its baseline at (x, y) inches from the page's top left."""
        return self.page.add_text(x, y, s, size, **kw)

    # ------------------------------------------------------------------ text blocks
    def heading(self, text: str, level: int = 1, keep: float = 0.0):
        """A heading, kept on one page with ``keep`` inches of what follows (at least 2.2 in
        for a section, 1.3 in for a subsection) when that fits on a page."""
        size = {0: 18.0, 1: 13.5, 2: 10.5}[level]
        _, h, d = measure(text, size, "bold")
        follow = max(keep, {0: 0.9, 1: 2.2, 2: 1.3}[level])
        if follow > 0.8 * (self.bottom - MARGIN_TOP):
            follow = {0: 0.9, 1: 2.2, 2: 1.3}[level]
        self.need(h + d + 0.3 + follow)
        self.space({0: 0.0, 1: 0.12, 2: 0.08}[level])
        self.y += h - d
        if level == 1:
            self.sections.setdefault(text, len(self.pages))
        self.text_at(MARGIN_X, self.y, text, size, weight="bold", color="#1a237e" if level < 2 else "black")
        self.y += d + {0: 0.18, 1: 0.1, 2: 0.06}[level]

    def paragraph(
        self,
        text: str,
        size: float = BODY,
        indent: float = 0.0,
        weight: str = "normal",
        color: str = "black",
        gap: float = 0.06,
    ):
        """Wrapped text; ``$...$`` parts are mathtext."""
        for line in wrap(text, self.width - indent, size, weight):
            _, h, d = measure(line or "x", size, weight)
            line_h = max(h, size * 1.25 / 72.0)
            self.need(line_h)
            self.y += line_h - d
            self.text_at(MARGIN_X + indent, self.y, line, size, weight=weight, color=color)
            self.y += d
        self.y += gap

    def bullets(self, items, size: float = BODY):
        for item in items:
            first = True
            for line in wrap(item, self.width - 0.25, size):
                _, h, d = measure(line or "x", size)
                line_h = max(h, size * 1.25 / 72.0)
                self.need(line_h)
                self.y += line_h - d
                if first:
                    self.text_at(MARGIN_X + 0.08, self.y, "\u2022", size)
                    first = False
                self.text_at(MARGIN_X + 0.25, self.y, line, size)
                self.y += d
        self.y += 0.06

    def math(self, lines, size: float = 10.0, indent: float = 0.25, gap: float = 0.08):
        """Mathtext lines (strings without the dollars), shrunk to fit the width if needed."""
        for line in lines:
            s = f"${display_fractions(line)}$"
            fs = size
            w, h, d = measure(s, fs)
            if w > self.width - indent:
                fs = max(MIN_FONT, size * (self.width - indent) / w)
                w, h, d = measure(s, fs)
            self.need(h + 0.05)
            self.y += h - d + 0.03
            self.text_at(MARGIN_X + indent, self.y, s, fs)
            self.y += d + 0.03
        self.y += gap

    def contents(self, headings, size: float = BODY):
        """A contents list: one line per section heading with its page number (set in :meth:`finish`)."""
        line_h = size * 1.45 / 72.0
        for title in headings:
            self.need(line_h)
            self.y += line_h
            self.text_at(MARGIN_X + 0.25, self.y, title, size)
            number = self.text_at(MARGIN_X + 4.2, self.y, "", size, ha="right")
            self._contents.append((title, number))
        self.y += 0.1

    # ------------------------------------------------------------------ tables
    def table(
        self,
        columns,
        rows,
        size: float = BODY,
        caption: str = "",
        row_gap: float = 0.045,
        highlight=None,
        pad: float = 0.16,
    ):
        """A booktabs-style table; shrinks its font (down to MIN_FONT) to fit the width.

        A table that fits on a fresh page is kept together; a longer one continues on the next
        page with its header repeated.

        Parameters
        ----------
        columns : sequence of Column or str
        rows : sequence of sequences of str (``$...$`` for mathtext)
        highlight : callable (row index, column index, text) -> colour or None
        pad : float
            Space between columns in inches.
        """
        cols, fs, widths, cells, metrics, heights, cap_h = self._table_plan(columns, rows, size, caption, pad)
        line_h = fs * 1.3 / 72.0
        whole = cap_h + sum(heights) + row_gap * len(heights) + 0.2
        if whole <= 0.6 * (self.bottom - MARGIN_TOP):
            self.need(whole)
        else:
            self.need(cap_h + sum(heights[:3]) + 0.2)
        if caption:
            self.paragraph(caption, SMALL, color="0.25", gap=0.02)
        x0 = MARGIN_X
        xs = [x0]
        for w in widths[:-1]:
            xs.append(xs[-1] + w + pad)
        table_w = xs[-1] + widths[-1] - x0

        def header():
            self._rule(x0, x0 + table_w, self.y, 0.9)
            self._table_row(cols, cells[0], metrics[0], xs, widths, fs, line_h, "bold", None, -1)
            self.y += row_gap * 0.5
            self._rule(x0, x0 + table_w, self.y, 0.5)

        header()
        for k, row in enumerate(cells[1:]):
            if self.y + heights[k + 1] > self.bottom:
                self._rule(x0, x0 + table_w, self.y, 0.9)
                self._new_page()
                header()
            self._table_row(cols, row, metrics[k + 1], xs, widths, fs, line_h, "normal", highlight, k)
            self.y += row_gap
        self._rule(x0, x0 + table_w, self.y, 0.9)
        self.y += 0.14

    def table_height(
        self, columns, rows, size: float = BODY, caption: str = "", row_gap: float = 0.045, pad: float = 0.16
    ) -> float:
        """Height in inches that :meth:`table` will take (to keep a heading with its table)."""
        *_, heights, cap_h = self._table_plan(columns, rows, size, caption, pad)
        return cap_h + sum(heights) + row_gap * len(heights) + 0.2

    def _table_plan(self, columns, rows, size, caption, pad):
        cols = [c if isinstance(c, Column) else Column(c) for c in columns]
        fs = size
        while True:
            widths, cells, metrics = self._table_cells(cols, rows, fs)
            total = sum(widths) + pad * (len(cols) - 1)
            if total <= self.width or fs <= MIN_FONT:
                break
            fs = max(MIN_FONT, fs * min(0.92, self.width / total))
        line_h = fs * 1.3 / 72.0
        if len(metrics) > 1:  # body rows share one height: even spacing
            body = (max(a for a, _ in metrics[1:]), max(d for _, d in metrics[1:]))
            metrics = [metrics[0]] + [body] * (len(metrics) - 1)
        heights = []
        for row, (asc, desc) in zip(cells, metrics):
            first = max(line_h, asc + desc + 0.06)
            heights.append(first + (max(len(c) for c in row) - 1) * line_h)
        cap_h = 0.0
        if caption:
            cap_h = len(wrap(caption, self.width, SMALL)) * SMALL * 1.25 / 72.0 + 0.08
        return cols, fs, widths, cells, metrics, heights, cap_h

    def _table_cells(self, cols, rows, fs):
        """Wrapped cell lines, column widths and per-row (ascent, descent) of the first lines."""
        all_rows = [[c.header for c in cols]] + [list(r) for r in rows]
        cells, metrics = [], []
        widths = [0.0] * len(cols)
        for r_i, row in enumerate(all_rows):
            out = []
            asc = desc = 0.0
            weight = "bold" if r_i == 0 else "normal"
            for j, text in enumerate(row):
                text = "" if text is None else str(text)
                if cols[j].wrap and not _is_math(text) and measure(text, fs, weight)[0] > cols[j].wrap:
                    lines = wrap(text, cols[j].wrap, fs, weight)
                else:
                    lines = [text]
                out.append(lines)
                sizes = [measure(t, fs, weight) for t in lines]
                widths[j] = max(widths[j], *(w for w, _, _ in sizes))
                _, h, d = sizes[0]
                asc, desc = max(asc, h - d), max(desc, d)
            cells.append(out)
            metrics.append((asc, desc))
        return widths, cells, metrics

    def _table_row(self, cols, cells, metric, xs, widths, fs, line_h, weight, highlight, row_index):
        top = self.y
        asc, desc = metric
        first = max(line_h, asc + desc + 0.06)
        base = top + first - max(desc, 0.22 * line_h) - 0.03
        for j, lines in enumerate(cells):
            for k, text in enumerate(lines):
                y = base + k * line_h
                align = cols[j].align
                x = xs[j] + {"l": 0.0, "r": widths[j], "c": widths[j] / 2}[align]
                ha = {"l": "left", "r": "right", "c": "center"}[align]
                color = highlight(row_index, j, text) if highlight and row_index >= 0 else None
                self.text_at(x, y, text, fs, ha=ha, weight=weight, color=color or "black")
        self.y = top + first + (max(len(c) for c in cells) - 1) * line_h

    def _rule(self, x0, x1, y, width):
        self.page.add_line([x0, x1], [y, y], width)

    # ------------------------------------------------------------------ plots
    def figure(
        self,
        height: float,
        draw,
        ncols: int = 1,
        nrows: int = 1,
        caption: str | Callable[[], str] = "",
        hspace: float = 0.12,
        wspace: float = 0.2,
    ):
        """A block of ``nrows x ncols`` axes (:class:`usmc.reports.plot.Axes`), ``draw(axes_list)``
        fills them.

        Each axes is then shrunk so that its tick labels, axis labels and a key beside it lie
        inside its cell (:meth:`usmc.reports.plot.Axes.fit`): nothing is clipped by the page or
        by a neighbour.  A callable ``caption`` is called after ``draw`` (a caption that says
        what was drawn).
        """
        total = height + (0.3 if caption else 0.0)
        self.need(total)
        top = self.y
        cell_w = (self.width - wspace * (ncols - 1)) / ncols
        cell_h = (height - hspace * (nrows - 1)) / nrows
        cells, axes = [], []
        for r in range(nrows):
            for c in range(ncols):
                x0 = MARGIN_X + c * (cell_w + wspace)
                y0 = top + r * (cell_h + hspace)
                cells.append((x0, y0, cell_w, cell_h))
                axes.append(Axes(self.page, (x0 + 0.6, y0 + 0.1, cell_w - 0.7, cell_h - 0.5)))
        draw(axes)
        for ax, cell in zip(axes, cells):
            if ax.get_visible():
                ax.fit(cell)
        self.y = top + height
        if callable(caption):  # a caption that depends on what was drawn
            caption = caption()
        if caption:
            self.paragraph(caption, SMALL, color="0.25", gap=0.02)
        self.y += 0.1
        return axes

    # ------------------------------------------------------------------ finishing
    def finish(self) -> list[Page]:
        """Add footers (``footer    page k / N``) and return the pages."""
        n = len(self.pages)
        for title, artist in self._contents:
            artist.text = f"page {self.sections[title]}" if title in self.sections else ""
        y = A4[1] - 0.45
        for k, page in enumerate(self.pages, 1):
            page.add_text(MARGIN_X, y, self.footer, SMALL, color="0.4")
            page.add_text(A4[0] - MARGIN_X, y, f"page {k} / {n}", SMALL, color="0.4", ha="right")
        return self.pages
