"""The user cache folder: compiled simulation loops, simplified report expressions, model results.

``$USMC_CACHE_DIR``, else ``$XDG_CACHE_HOME/usmc``, else ``~/.cache/usmc``; one sub-folder per
kind of entry.  Entries are keyed by content hashes and written atomically (temporary name,
then rename), so concurrent processes share the folder safely and deleting it is always safe.
"""

from __future__ import annotations

import os
from pathlib import Path


def cache_folder(kind: str) -> Path:
    """The cache sub-folder for one kind of entry (``compiled``, ``expressions``, ``results``)."""
    root = os.environ.get("USMC_CACHE_DIR")
    if root:
        return Path(root) / kind
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "usmc" / kind
