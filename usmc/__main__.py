"""``python -m usmc`` runs the command line."""

from usmc.cli import app

app(prog_name="usmc")
