"""Every example command of README.md, docs/*.md and every command's --help exits 0 as written.

The examples are extracted from the text (code-block lines and inline code that start with
``usmc`` and name a subcommand and an argument, and the ``Example:`` paragraphs of each
command's help), skipping synopses with placeholders (``DESIGN``, ``[--rate HZ]``).  Each runs
in a fresh folder holding a copy of examples/, so relative paths (examples/..., build/...)
resolve as they do in a checkout and outputs stay under the test's tmp folder.  An example
``usmc A ... && usmc B ...`` runs its commands in turn (B uses what A wrote).
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: A token in capitals (DESIGN, MODEL, DIR, F.csv, NAME,...) or brackets marks a synopsis, not an example.
PLACEHOLDER = re.compile(r"(^|[\s=,/])([A-Z]{2,}[A-Z_]*)(\.[a-z]+)?($|[\s,.])|[\[\]|<>]|\.\.\.")


def _subcommands() -> dict[str, bool]:
    """Each subcommand and whether it needs an argument (a MODEL or DESIGN)."""
    from typer.main import get_command

    from usmc.cli import app

    return {
        name: any(p.param_type_name == "argument" and p.required for p in command.params)
        for name, command in get_command(app).commands.items()  # type: ignore[attr-defined]
    }


def _example(text: str, commands: dict[str, bool]) -> str | None:
    """``text`` as a runnable example (comment stripped), or None (prose naming a command or option)."""
    text = text.split("  #")[0].split(" # ")[0].strip()
    words = text.split()
    if len(words) < 2 or words[0] != "usmc" or words[1] not in commands:
        return None
    if commands[words[1]] and (len(words) < 3 or words[2].startswith("-")):
        return None
    if PLACEHOLDER.search(" ".join(words[2:])):
        return None
    return " ".join(words)


def _from_markdown(path: Path, commands: dict[str, bool]) -> list[str]:
    out, fenced = [], False
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        if fenced:
            found = _example(line, commands)
            if found:
                out.append(found)
            continue
        for code in re.findall(r"`(usmc [^`]+)`", line):
            found = _example(code, commands)
            if found:
                out.append(found)
    return out


def _from_help(commands: dict[str, bool]) -> list[str]:
    """The ``Example:`` paragraphs of each command's help (a paragraph may wrap onto more lines)."""
    from typer.main import get_command

    from usmc.cli import app

    out = []
    for name, command in sorted(get_command(app).commands.items()):  # type: ignore[attr-defined]
        for paragraph in (command.help or "").split("\n\n"):
            paragraph = " ".join(paragraph.split())
            if paragraph.startswith("Example: "):
                found = _example(paragraph[len("Example: ") :], commands)
                assert found, f"usmc {name} --help: example {paragraph!r} is not a command"
                out.append(found)
    return out


def documented_commands() -> dict[str, list[str]]:
    """Each example command and where it is written (README.md, docs/x.md, usmc NAME --help)."""
    commands = _subcommands()
    found: dict[str, list[str]] = {}
    for path in DOCS:
        for cmd in _from_markdown(path, commands):
            found.setdefault(cmd, []).append(str(path.relative_to(ROOT)))
    for cmd in _from_help(commands):
        found.setdefault(cmd, []).append(f"usmc {cmd.split()[1]} --help")
    return found


COMMANDS = documented_commands()


def test_every_command_has_an_example_and_the_extraction_finds_them():
    names = {part.split()[1] for cmd in COMMANDS for part in cmd.split(" && ")}
    assert names == set(_subcommands())
    assert "usmc synthesize examples/designs/cart-pole-lqr.toml --out build/cart-pole" in COMMANDS
    assert all(not PLACEHOLDER.search(cmd[5:]) for cmd in COMMANDS)


@pytest.mark.slow
@pytest.mark.parametrize("command", sorted(COMMANDS), ids=lambda c: c[5:70])
def test_documented_command_exits_0(command, tmp_path):
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "USMC_PROGRESS": "0"}
    where = ", ".join(COMMANDS[command])
    for part in command.split(" && "):
        words = shlex.split(part)
        assert words[0] == "usmc", f"{command} ({where}): {part!r} is not a usmc command"
        args = [sys.executable, "-m", "usmc", *words[1:]]
        proc = subprocess.run(args, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=1800)
        assert proc.returncode == 0, f"{part} ({where}) exited {proc.returncode}:\n{proc.stderr[-2000:]}"
