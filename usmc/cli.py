"""Command line: parse, call one library function, print.  No math here.

The typer ``app`` lives in :mod:`usmc.commands.common`; each module of :mod:`usmc.commands`
registers its commands on it.  User errors print one line on stderr and exit with code 2.
"""

from __future__ import annotations

# Importing a command module registers its commands, in this order in --help.
import usmc.commands.models  # noqa: F401  (first: imports sort before from-imports)
from usmc.commands import (
    design,  # noqa: E402, F401, I001
    export,  # noqa: E402, F401, I001
    identify,  # noqa: E402, F401, I001
    plant,  # noqa: E402, F401, I001
    report,  # noqa: E402, F401, I001
    simulate,  # noqa: E402, F401, I001
    sweep,  # noqa: E402, F401, I001
)
from usmc.commands.common import app

__all__ = ["app", "main"]


def main() -> None:  # pragma: no cover - console entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
