"""Interrupts (Ctrl-C, SIGTERM): abort at once, write nothing, exit 130 or 143.

CasADi polls Python's signal handlers inside its solvers and turns an exception raised there
into a solver failure: CVODES reports ``CV_RHSFUNC_FAIL`` (a ``RuntimeError``) and IPOPT
returns normally with ``return_status`` ``NonIpopt_Exception_Thrown`` (or
``User_Requested_Stop``).  Left alone, usmc would read either as a property of the system (a
diverged simulation, a different gain match).  So the handlers installed by the command line
record the signal before raising :class:`~usmc.errors.Interrupted`, and :func:`check`, called
after every solver call (and before any output is committed), raises it again from the flag
whatever the solver did with the first one.

Library users who install no handler are unaffected: the flag is never set and Python's own
``KeyboardInterrupt`` behaviour applies.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator

from usmc.errors import Interrupted

__all__ = ["Interrupted", "check", "deferred", "handling", "received"]

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_state: dict = {"signum": None, "defer": 0}


def received() -> int | None:
    """The number of the first signal received since :func:`handling` began, or None."""
    return _state["signum"]


def check() -> None:
    """Raise :class:`Interrupted` if SIGINT or SIGTERM arrived (call after each solver call)."""
    if _state["signum"] is not None:
        raise Interrupted(_state["signum"])


def _handler(signum, frame) -> None:
    first = _state["signum"] is None
    if first:
        _state["signum"] = signum
    # Raise only once and never inside a commit (a rename sequence must not be cut in half).
    if first and not _state["defer"]:
        raise Interrupted(signum)


@contextlib.contextmanager
def handling() -> Iterator[None]:
    """Install the SIGINT/SIGTERM handlers for the duration of a command (main thread only).

    The previous handlers are restored on exit, and the flag is cleared, so that a command run
    in-process (tests, notebooks) leaves the interpreter as it found it.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.getsignal(s) for s in _SIGNALS}
    _state["signum"] = None
    for s in _SIGNALS:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        _state["signum"] = None


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Hold a signal while the block runs (an output commit); :func:`check` sees it afterwards."""
    _state["defer"] += 1
    try:
        yield
    finally:
        _state["defer"] -= 1
