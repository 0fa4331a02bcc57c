"""Progress of long work, reported by stage: the library says what it does, a front end shows it.

The library calls :func:`stage` when a stage begins ("matching gains with IPOPT") and
:func:`advance` inside a stage that has a count ("simulating", 12.5 of 25.1 s).  Nothing is shown
unless a front end installs a reporter with :func:`reporting` (the CLI: a spinner on a terminal,
one line per stage otherwise).  Reporting never changes a result.
"""

from __future__ import annotations

import contextlib
from typing import Callable, Iterator, Protocol


class Reporter(Protocol):
    def __call__(self, text: str, done: float | None = None, total: float | None = None, unit: str = "") -> None: ...


_reporter: Reporter | None = None


@contextlib.contextmanager
def reporting(reporter: Reporter | Callable) -> Iterator[None]:
    """Send :func:`stage` and :func:`advance` to ``reporter`` within the block."""
    global _reporter
    previous, _reporter = _reporter, reporter
    try:
        yield
    finally:
        _reporter = previous


def stage(text: str) -> None:
    """A stage begins (a short phrase in the present participle: "deriving segbot")."""
    if _reporter is not None:
        _reporter(text)


def advance(text: str, done: float, total: float, unit: str = "") -> None:
    """Progress within a stage: ``done`` of ``total`` (in ``unit``)."""
    if _reporter is not None:
        _reporter(text, done, total, unit)
