"""Writing a fit: a TOML ``[parameters]`` snippet, a plot of measured against fitted, a text table."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from usmc.synth.identify.fit import FitResult


def toml_snippet(result: FitResult) -> str:
    """The fitted values as a ``[parameters]`` table to paste into a model file.

    Each line carries its standard error and 95 % interval as a comment; values are written
    with 12 significant digits so that reading them back changes the fit by far less than its
    uncertainty.
    """
    lines = [
        f"# usmc identify: model {result.model}, data {Path(result.data).name}, {result.rows} rows, "
        f"SSR {result.residual:.6g}",
        "[parameters]",
    ]
    for e in result.estimates:
        if e.stderr is None or e.ci95 is None:
            note = f"no interval: {e.reason}"
        else:
            note = f"stderr {e.stderr:.4g}, 95 % interval [{e.ci95[0]:.6g}, {e.ci95[1]:.6g}]"
        lines.append(f"{e.name} = {e.value:.12g}  # {note}")
    return "\n".join(lines) + "\n"


def plot_fit(result: FitResult) -> bytes:
    """PNG of measured (markers) against fitted (lines) per output over time or row, residuals below."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = result.abscissa
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    order = np.argsort(x)
    for j, name in enumerate(result.outputs):
        (line,) = top.plot(x[order], result.fitted[order, j], "-", label=f"{name} fitted")
        top.plot(x, result.measured[:, j], "o", ms=4, mfc="none", color=line.get_color(), label=f"{name} measured")
        bottom.plot(x, result.fitted[:, j] - result.measured[:, j], ".", color=line.get_color())
    fitted = ", ".join(f"{e.name} = {e.value:.5g}" for e in result.estimates)
    top.set_title(f"{result.model}: {fitted}")
    top.legend(fontsize=8)
    top.grid(alpha=0.3)
    bottom.axhline(0.0, color="k", lw=0.6)
    bottom.set_ylabel("fitted - measured")
    bottom.set_xlabel("t [s]" if result.kind == "dynamic" else "row")
    bottom.grid(alpha=0.3)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    return buffer.getvalue()
