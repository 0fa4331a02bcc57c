"""Writing a fit: fitted values into a TOML file's ``[parameters]``, a plot of measured against fitted."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from usmc.errors import InputError
from usmc.synth.identify.fit import FitResult


def _note(e) -> str:
    if e.stderr is None or e.ci95 is None:
        return f"no interval: {e.reason}"
    return f"stderr {e.stderr:.4g}, 95 % interval [{e.ci95[0]:.6g}, {e.ci95[1]:.6g}]"


def _header(result: FitResult) -> str:
    files = ", ".join(Path(d).name for d in result.data)
    return f"usmc identify: model {result.model}, data {files}, {result.rows} rows, SSR {result.residual:.6g}"


def toml_snippet(result: FitResult) -> str:
    """The fitted values as a ``[parameters]`` table to paste into a model or design file.

    Each line carries its standard error and 95 % interval as a comment; values are written
    with 12 significant digits so that reading them back changes the fit by far less than its
    uncertainty.
    """
    lines = [f"# {_header(result)}", "[parameters]"]
    for e in result.estimates:
        lines.append(f"{e.name} = {e.value:.12g}  # {_note(e)}")
    return "\n".join(lines) + "\n"


def _parse_target(text: str, where: str):
    """The tomlkit document of a model or design file, its ``parameters`` checked to be a table."""
    import tomlkit
    from tomlkit.exceptions import TOMLKitError

    try:
        doc = tomlkit.parse(text)
    except TOMLKitError as err:
        raise InputError(f"{where}: not a TOML file ({err}); expected a model or design file") from None
    table = doc.get("parameters")
    if table is not None and not isinstance(table, dict):
        raise InputError(f"{where}: 'parameters' is not a table (expected [parameters])")
    return doc


def check_toml_target(text: str, where: str) -> None:
    """Raise the error :func:`toml_update` would raise for ``text``, before any fitting."""
    _parse_target(text, where)


def toml_update(result: FitResult, text: str, where: str) -> str:
    """``text`` (a model or design file) with the fitted values set in its ``[parameters]`` table.

    Other keys, tables and comments are kept (tomlkit); a missing ``[parameters]`` table is
    added; each fitted key gets its interval as a comment.

    Raises
    ------
    InputError
        When ``text`` is not TOML, or its ``parameters`` is not a table.
    """
    import tomlkit

    doc = _parse_target(text, where)
    table = doc.get("parameters")
    if table is None:
        table = tomlkit.table()
        doc["parameters"] = table
    for e in result.estimates:
        item = tomlkit.item(float(f"{e.value:.12g}"))
        item.comment(_note(e))
        table[e.name] = item
    return tomlkit.dumps(doc)


def plot_fit(result: FitResult) -> bytes:
    """PNG per log: measured (markers) against fitted (lines) per output, residuals below."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(result.traces)
    fig, axes = plt.subplots(
        2, n, figsize=(7 * n, 5.5), sharex="col", gridspec_kw={"height_ratios": [3, 1]}, squeeze=False
    )
    for col, tr in enumerate(result.traces):
        top, bottom = axes[0, col], axes[1, col]
        x = tr.abscissa
        order = np.argsort(x)
        for j, name in enumerate(tr.outputs):
            (line,) = top.plot(x[order], tr.fitted[order, j], "-", label=f"{name} fitted")
            top.plot(x, tr.measured[:, j], "o", ms=3, mfc="none", color=line.get_color(), label=f"{name} measured")
            bottom.plot(x, tr.fitted[:, j] - tr.measured[:, j], ".", ms=3, color=line.get_color())
        how = f", {tr.hold} hold, {tr.segments} segment{'s' if tr.segments != 1 else ''}" if tr.hold else ""
        top.set_title(f"{Path(tr.data).name}{how}", fontsize=9)
        top.legend(fontsize=8)
        top.grid(alpha=0.3)
        bottom.axhline(0.0, color="k", lw=0.6)
        bottom.set_ylabel("fitted - measured")
        bottom.set_xlabel("t [s]" if result.kind == "dynamic" else "row")
        bottom.grid(alpha=0.3)
    fitted = ", ".join(f"{e.name} = {e.value:.5g}" for e in result.estimates)
    fig.suptitle(f"{result.model}: {fitted}; verdict: {result.verdict}", fontsize=9, wrap=True)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    return buffer.getvalue()
