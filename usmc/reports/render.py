"""The report's figures as SVG files, each drawn once and kept in the user cache.

:meth:`Figures.add` takes a plotting function of :mod:`usmc.reports.figures` and its plain
arguments.  The figure's name is a content hash (:func:`usmc.cache.key`) of the function's
name, its arguments (arrays by dtype, shape and bytes), the figure size, the source of
:mod:`usmc.reports.figures` and matplotlib's version; an SVG of that name in the ``figures``
entries of the cache is used as it is, so a second report of the same Run draws nothing and
imports no plotting library.  A missing one is drawn on a real matplotlib Axes and saved as
SVG with fixed metadata (no date), text as paths and ``svg.hashsalt`` set to the name, so
that its bytes depend on its content alone.
"""

from __future__ import annotations

import dataclasses
import functools
import io
import struct
from importlib.metadata import version
from pathlib import Path
from typing import Callable

import numpy as np

from usmc import cache

#: Bumped when the drawing changes in a way the source of figures.py does not show.
FIGURE_VERSION = 1
#: Width of a full-width figure and of a panel (two per row) [inch].
FULL, HALF = 6.3, 3.2

_RC: dict = {
    "svg.fonttype": "path",
    "font.size": 7.5,
    "axes.titlesize": 8.0,
    "axes.labelsize": 7.5,
    "xtick.labelsize": 7.0,
    "ytick.labelsize": 7.0,
    "axes.linewidth": 0.6,
    "path.simplify": True,
}


def _digest(value, h) -> None:
    """Feed a plain value (numbers, text, arrays, sequences, mappings, dataclasses) to a hash."""
    if value is None or isinstance(value, (bool, int, str)):
        h.append(f"{type(value).__name__}:{value!r}")
    elif isinstance(value, float):
        h.append("f:" + struct.pack("<d", value).hex())
    elif isinstance(value, complex):
        h.append("c:" + struct.pack("<dd", value.real, value.imag).hex())
    elif isinstance(value, (np.ndarray, np.generic)):
        a = np.ascontiguousarray(value)
        h.append(f"a:{a.dtype.str}:{a.shape}")
        h.append(a.tobytes())
    elif isinstance(value, dict):
        h.append(f"d:{len(value)}")
        for k, v in value.items():
            _digest(k, h)
            _digest(v, h)
    elif isinstance(value, (list, tuple)):
        h.append(f"l:{len(value)}")
        for v in value:
            _digest(v, h)
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        h.append(f"dc:{type(value).__name__}")
        for f in dataclasses.fields(value):
            _digest(getattr(value, f.name), h)
    else:
        raise TypeError(f"figure argument of type {type(value).__name__} cannot be hashed")


@functools.lru_cache(maxsize=1)
def _code_key() -> str:
    from usmc.reports import figures

    source = Path(figures.__file__).read_bytes()
    return cache.key(f"usmc-figure-{FIGURE_VERSION}", version("matplotlib"), source)


def svg(draw: Callable, args: tuple, kwargs: dict, size: tuple[float, float], salt: str) -> bytes:
    """Draw ``draw(*args, ax=ax, **kwargs)`` on a new matplotlib figure and return its SVG."""
    import matplotlib
    from matplotlib.figure import Figure

    with matplotlib.rc_context({**_RC, "svg.hashsalt": salt}):
        fig = Figure(figsize=size, layout="constrained")
        ax = fig.add_subplot()
        draw(*args, ax=ax, **kwargs)
        buf = io.BytesIO()
        fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": "usmc"})
    return buf.getvalue()


class Figures:
    """The figures of one report, by file name (see the module docstring).

    Parameters
    ----------
    folder : str
        The folder name the report's markup refers to (``figures``).
    use_cache : bool
        Read and write the ``figures`` entries of the user cache.
    """

    def __init__(self, folder: str = "figures", use_cache: bool = True):
        self.folder = folder
        self.use_cache = use_cache
        self.files: dict[str, bytes] = {}
        self.drawn = 0

    def add(self, draw: Callable, *args, size: tuple[float, float] = (HALF, 2.3), **kwargs) -> str:
        """The path (relative to the report) of the SVG of ``draw(*args, **kwargs)``."""
        parts: list = []
        _digest((draw.__name__, args, kwargs, size), parts)
        name = cache.key(_code_key(), *parts)[:24] + ".svg"
        if name not in self.files:
            body = cache.load("figures", name) if self.use_cache else None
            if body is None:
                body = svg(draw, args, kwargs, size, name)
                self.drawn += 1
                if self.use_cache:
                    cache.store("figures", name, body)
            self.files[name] = body
        return f"{self.folder}/{name}"
