"""Typst markup from plain values: escaped text, inline math, tables, figures, labels.

Everything the report writes goes through these helpers, so that design text is typeset as
written (``$``, ``#``, ``*`` and the rest are escaped) and numbers keep their hyphen-minus
(an escaped ``-``: the PDF's text holds ``-32.91`` as the CLI prints it).
"""

from __future__ import annotations

import re
from typing import Callable, Sequence

from usmc.reports.formatting import number

_MARKUP_CHARS = re.compile(r"([\\#$*_`<>@\[\]~/=+\-'\"{}])")


def esc(text) -> str:
    """Plain text as Typst markup: every character Typst gives a meaning is escaped."""
    return _MARKUP_CHARS.sub(r"\\\1", str(text)).replace("\n", " ")


def string(text) -> str:
    """A Typst string literal of ``text``."""
    return '"' + str(text).replace("\\", "\\\\").replace('"', '\\"') + '"'


def m(math: str) -> str:
    """Inline math."""
    return f"${math}$"


def sym(data, name: str) -> str:
    """The inline math symbol of a model name (coordinate, rate, input, parameter)."""
    return m(data.symbols.get(name, f'"{name}"'))


def syms(data, names) -> str:
    return ", ".join(sym(data, n) for n in names)


def unit(data, name: str) -> str:
    """The unit of a coordinate, rate or input, as text (``kg m^2`` -> ``kg m²``)."""
    return pretty_unit(data.units.get(name, ""))


_SUPERSCRIPTS = str.maketrans("0123456789-", "\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079\u207b")


def pretty_unit(text: str) -> str:
    """``kg m^2`` -> ``kg m²``, ``m/s^2`` -> ``m/s²`` (Unicode superscripts, plain text)."""
    return re.sub(r"\^\{?(-?\d+)\}?", lambda g: g.group(1).translate(_SUPERSCRIPTS), text or "")


def link(target: str, body: str) -> str:
    """A hyperlink to the label ``target``."""
    return f"#link(<{target}>)[{body}]"


def heading(level: int, title: str, name: str = "") -> str:
    """A numbered heading (``=`` per level) with an optional label."""
    return f"{'=' * level} {esc(title)}" + (f" <{name}>" if name else "") + "\n\n"


def paragraph(body: str) -> str:
    return body.strip() + "\n\n"


def prose(text) -> str:
    """A paragraph of plain text (escaped)."""
    return paragraph(esc(text))


def equation(math: str) -> str:
    """A display equation."""
    return f"$ {math} $\n\n"


def entry(math: str) -> str:
    """A long formula in display style that Typst breaks between its terms (the template's ``entry``)."""
    return f"#entry[$display({math})$]\n\n"


def note(body: str) -> str:
    return f"#note[{body}]\n\n"


def bullets(items: Sequence[str]) -> str:
    return "".join(f"- {item}\n" for item in items) + "\n"


def cell(body: str, color: str | None = None) -> str:
    """A table cell, set by the template's ``good`` or ``bad`` when ``color`` names one."""
    return f"[#{color}[{body}]]" if color in ("good", "bad") else f"[{body}]"


def table(
    header: Sequence[str],
    rows: Sequence[Sequence[str]],
    align: str = "",
    caption: str = "",
    widths: Sequence[str] | None = None,
    highlight: Callable[[int, int, str], str | None] | None = None,
) -> str:
    """A table (markup cells) whose header repeats on every page it breaks onto.

    ``align`` has one letter per column (``l``, ``c``, ``r``; default: first left, others
    right); ``highlight(i, j, cell)`` returns ``"good"``, ``"bad"`` or None for body cell (i, j).
    """
    n = len(header)
    align = align or ("l" + "r" * (n - 1))
    names = {"l": "left", "c": "center", "r": "right"}
    cols = ", ".join(widths) if widths else ", ".join(["auto"] * n)
    lines = [
        f"#figure(kind: table, caption: {('[' + caption + ']') if caption else 'none'}, table(",
        f"  columns: ({cols},),",
        f"  align: ({', '.join(names[a] + ' + horizon' for a in align)},),",
        "  table.header(" + ", ".join(f"[{h}]" for h in header) + "),",
    ]
    for i, row in enumerate(rows):
        cells = [cell(c, highlight(i, j, c) if highlight else None) for j, c in enumerate(row)]
        lines.append("  " + ", ".join(cells) + ",")
    lines.append("))")
    return "\n".join(lines) + "\n\n"


def matrix_rows(matrix, row_labels) -> list[list[str]]:
    """Rows of a numeric matrix as escaped text cells, each led by its label."""
    import numpy as np

    return [[lab] + [esc(number(v)) for v in row] for lab, row in zip(row_labels, np.asarray(matrix, float))]


def image(path: str, width: str = "100%") -> str:
    return f"image({string(path)}, width: {width})"


def figure(path: str, caption: str, width: str = "100%") -> str:
    """One figure with its caption."""
    return f"#figure({image(path, width)}, caption: [{caption}])\n\n"


def panels(items: Sequence[tuple[str, str]], caption: str) -> str:
    """Figures two per row (each with a short sub-caption), under one caption."""
    cells = ", ".join(f"[#{image(p)} #align(center, text(8pt)[{c}])]" for p, c in items)
    return f"#figure(panels({cells}), caption: [{caption}])\n\n"
