"""Symbolic matrices on report pages: a grid of mathtext cells, long entries written out below.

Entries too wide for a cell show their name (``M_{12}``) and are written out below the grid,
broken at their terms; an entry equal to one already named (symmetric matrices) shows that
name; entries too long to print are listed with their sizes and left to the machine-readable
appendix, which holds every entry in full.
"""

from __future__ import annotations

from dataclasses import dataclass

from usmc.reports.latex import display_fractions
from usmc.reports.layout import MARGIN_X, MIN_FONT, SAFETY, SMALL, Column
from usmc.reports.typeset import measure


def typeset_matrix(
    doc,
    name_tex: str,
    entries,
    size: float = 10.0,
    symmetric: bool = False,
    max_written: int = 400,
    appendix: str = "the appendix file",
):
    """Typeset a matrix of :class:`usmc.reports.latex.Expression` as a grid of mathtext cells.

    Entries too wide for a cell show their name (``M_{12}``) and are written out below,
    broken at their terms; an entry equal to one already named (symmetric matrices) shows
    that name.  Entries with omitted terms end in ``+ ...`` and get a note.  Entries of more
    than ``max_written`` operations are not written out: a table lists their sizes and
    points to ``appendix``, which holds every entry in full.
    """
    rows, cols = len(entries), len(entries[0])
    label = f"${name_tex} = $"
    label_w = measure(label, size)[0] + 0.08
    avail = doc.width - 0.25 - label_w - 0.3
    fs = size
    names = {}
    display: list[list[str | None]] = [[None] * cols for _ in range(rows)]
    width = [[0.0] * cols for _ in range(rows)]
    for i in range(rows):
        for j in range(cols):
            if cols == 1:
                ref = f"({name_tex})_{{{i + 1}}}"
            elif max(rows, cols) < 10:
                ref = f"{name_tex}_{{{i + 1}{j + 1}}}"
            else:
                ref = f"{name_tex}_{{{i + 1},{j + 1}}}"
            names[(i, j)] = ref
            e = entries[i][j]
            shown = display_fractions(e.latex) if e.complete else ""
            w = measure(f"${shown}$", fs)[0] if shown else float("inf")
            display[i][j], width[i][j] = (shown, w) if w <= 0.75 * avail else (None, 0.0)
    # Name the widest entries until the columns fit side by side.
    while True:
        col_w = [max(max(width[i][j] for i in range(rows)), 0.45) for j in range(cols)]
        if sum(col_w) + 0.22 * (cols - 1) <= avail:
            break
        i, j = max(((i, j) for i in range(rows) for j in range(cols)), key=lambda ij: width[ij[0]][ij[1]])
        display[i][j], width[i][j] = None, 0.0
    long_entries = []
    named: dict[str, str] = {}  # text of an entry written out below -> its name
    for i in range(rows):
        for j in range(cols):
            e = entries[i][j]
            if display[i][j] is None:
                if e.text in named:
                    display[i][j] = named[e.text]
                else:
                    display[i][j] = named[e.text] = names[(i, j)]
                    long_entries.append((names[(i, j)], e))
    col_w = [max(measure(f"${display[i][j]}$", fs)[0] for i in range(rows)) for j in range(cols)]
    row_hd = []
    for i in range(rows):
        hs = [measure(f"${display[i][j]}$", fs) for j in range(cols)]
        asc = max(h - d for _, h, d in hs)
        desc = max(d for _, _, d in hs)
        row_hd.append((asc, desc))
    gap_x, gap_y = 0.22, 0.09
    total_h = sum(a + d for a, d in row_hd) + gap_y * (rows + 1)
    doc.need(total_h + 0.1)
    x_label = MARGIN_X + 0.25
    x_grid = x_label + label_w + 0.08
    top = doc.y + 0.04
    y = top + gap_y
    baselines = []
    for a, d in row_hd:
        y += a
        baselines.append(y)
        y += d + gap_y
    bottom = y
    mid = 0.5 * (top + bottom)
    _, lh, ld = measure(label, size)
    doc.text_at(x_label, mid + (lh - ld) / 2 - ld, label, size)
    xs = [x_grid + 0.1]
    for w in col_w[:-1]:
        xs.append(xs[-1] + w + gap_x)
    right = xs[-1] + col_w[-1] + 0.1
    for i in range(rows):
        for j in range(cols):
            doc.text_at(xs[j] + col_w[j] / 2, baselines[i], f"${display[i][j]}$", fs, ha="center")
    _bracket(doc, x_grid, top, bottom, +1)
    _bracket(doc, right, top, bottom, -1)
    doc.y = bottom + 0.1
    if symmetric:
        doc.paragraph(f"${name_tex}$ is symmetric.", SMALL, indent=0.25, color="0.3", gap=0.02)
    notes, unwritten = [], []
    for ref, e in long_entries:
        if e.size > max_written or not (e.terms or e.latex):
            unwritten.append([f"${ref}$", str(e.size), str(len(e.terms) + e.omitted), e.status])
            continue
        _long_entry(doc, ref, e, fs)
        if e.omitted:
            notes.append(f"${ref}$: {e.omitted} more terms not shown")
        if e.status == "too large":
            notes.append(f"${ref}$: shown unsimplified (too large to simplify)")
    if notes:
        doc.paragraph("Note: " + "; ".join(dict.fromkeys(notes)) + ".", SMALL, indent=0.25, color="0.3")
    if unwritten:
        doc.table(
            [Column("entry"), Column("operations", "r"), Column("terms", "r"), Column("simplification")],
            unwritten,
            size=8.0,
            caption=f"Entries of ${name_tex}$ too long to print here; {appendix} holds every entry in full.",
        )
    doc.y += 0.06


def _bracket(doc, x, top, bottom, direction):
    serif = 0.06 * direction
    xs = [x + serif, x, x, x + serif]
    ys = [top, top, bottom, bottom]
    doc.page.add_line(xs, ys, 0.9)


def _long_entry(doc, ref, e, fs):
    """``ref = prefix t1 t2 ... suffix`` broken into lines that fit the width."""
    indent = 0.25
    lead = f"{ref} = "
    cont = 0.55
    width = doc.width - indent
    pieces = [display_fractions(t) for t in e.terms] or [display_fractions(e.latex) or r"\mathrm{(empty)}"]
    if e.omitted:
        pieces.append(r"+ \ldots")
    prefix = display_fractions(e.prefix)
    whole = display_fractions(e.latex) if e.complete else ""
    body = whole or f"{prefix} {' '.join(pieces)}{e.suffix}"
    # The body is the string the matrix grid measured: no second parse.  The width of each
    # piece is its share of the body's width by length (parsing every piece and every
    # trial line of a long entry cost more than the rest of the report); a safety margin
    # keeps the estimated lines inside the page.
    lead_w = measure(f"${lead}$", fs)[0]
    body_w = measure(f"${body}$", fs)[0]
    if whole and lead_w + body_w <= width:
        pieces, prefix = [whole], ""
        e = _Plain(whole)
    per_char = body_w / max(1, len(body))
    lines, widths = [], []
    current, used = lead + prefix, lead_w + per_char * len(prefix)
    for k, p in enumerate(pieces):
        last = k == len(pieces) - 1
        piece = p + (e.suffix if last else "")
        w = per_char * (len(piece) + 1)
        avail = (width if not lines else width - cont) * SAFETY
        if current.strip() not in (lead.strip(), (lead + prefix).strip()) and used + w > avail:
            lines.append(current)
            widths.append(used)
            current, used = piece, w
        else:
            current, used = f"{current} {piece}", used + w
    lines.append(current)
    widths.append(used)
    for k, (line, w) in enumerate(zip(lines, widths)):
        avail = (width if k == 0 else width - cont) * SAFETY
        size = fs if w <= avail else max(MIN_FONT, fs * avail / w)
        tall = r"\dfrac" in line
        h, d = size / 72.0 * (2.3 if tall else 1.15), size / 72.0 * (0.95 if tall else 0.3)
        doc.need(h + 0.06)
        doc.y += h - d + 0.04
        doc.text_at(MARGIN_X + indent + (0 if k == 0 else cont), doc.y, f"${line}$", size)
        doc.y += d + 0.03
    doc.y += 0.04


@dataclass
class _Plain:
    """An entry written whole on one line (no prefix, suffix or omitted terms)."""

    latex: str
    prefix: str = ""
    suffix: str = ""
    omitted: int = 0
