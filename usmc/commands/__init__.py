"""The CLI commands, one module per group; :mod:`usmc.cli` assembles them."""
