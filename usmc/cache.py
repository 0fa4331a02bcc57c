"""The user cache folder and its entries: compiled simulation loops, simplified report
expressions, report figures, model results.

``$USMC_CACHE_DIR``, else ``$XDG_CACHE_HOME/usmc``, else ``~/.cache/usmc``; one sub-folder per
kind of entry.  An entry is a file named by a content hash (:func:`key`) of everything it
depends on, so two processes that compute the same entry write the same bytes.  Entries are
written by :func:`store` through :func:`usmc.writing.replace_file` (a temporary sibling, then
one rename, mode 0666 less the umask), so concurrent processes share the folder safely,
readers never see half an entry, and deleting the folder is always safe.  A cache that cannot
be read or written is ignored: :func:`load` returns None and :func:`store` does nothing.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def cache_folder(kind: str) -> Path:
    """The cache sub-folder for one kind of entry (``compiled``, ``expressions``, ``figures``, ``results``)."""
    root = os.environ.get("USMC_CACHE_DIR")
    if root:
        return Path(root) / kind
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "usmc" / kind


def key(*parts: str | bytes) -> str:
    """SHA-256 (hex) of ``parts``, each length-prefixed so that no two lists of parts collide."""
    h = hashlib.sha256()
    for part in parts:
        data = part.encode() if isinstance(part, str) else bytes(part)
        h.update(f"{len(data)}:".encode())
        h.update(data)
    return h.hexdigest()


def entry(kind: str, name: str) -> Path:
    """Where the entry ``name`` (a file name made of a :func:`key`) of ``kind`` lives."""
    return cache_folder(kind) / name


def load(kind: str, name: str) -> bytes | None:
    """The bytes of an entry, or None when it is missing or unreadable."""
    try:
        return entry(kind, name).read_bytes()
    except OSError:
        return None


def store(kind: str, name: str, content: str | bytes) -> Path | None:
    """Write an entry atomically; None (and nothing written) when the folder is not writable."""
    from usmc.writing import replace_file

    path = entry(kind, name)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        replace_file(path, content)
    except OSError:
        return None  # a read-only or full cache folder: the result was computed all the same
    return path
