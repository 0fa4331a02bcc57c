"""Start-up of the command line: what importing it loads, its help, its error wrapper.

Which modules a fresh interpreter holds after ``import usmc.cli`` is checked in a subprocess
(``sys.modules``); no time is measured here (bench/simulate.py measures the whole process).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

HEAVY = ("sympy", "matplotlib", "scipy", "dask", "pandas", "pydantic", "typer.rich_utils", "importlib.metadata")


def _modules_after(code: str) -> set[str]:
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def test_cli_import_loads_no_heavy_library():
    loaded = _modules_after("import usmc.cli")
    assert "usmc.commands.simulate" in loaded  # the commands are registered
    assert [name for name in HEAVY if name in loaded] == []


def test_help_loads_no_numerical_library():
    code = (
        "import contextlib, io, usmc.cli\n"
        "with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n"
        "    usmc.cli.app(['--help'], standalone_mode=False)"
    )
    loaded = _modules_after(code)
    assert "typer.rich_utils" in loaded  # the help was formatted
    numerical = ("sympy", "matplotlib", "scipy", "dask", "pandas", "pydantic", "casadi", "numpy")
    assert [name for name in numerical if name in loaded] == []


def test_version_is_the_project_version():
    import usmc

    project = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]
    assert usmc.__version__ == project["version"]


def _invoke(*args: str):
    from typer.testing import CliRunner

    import usmc.cli

    return CliRunner().invoke(usmc.cli.app, list(args))


@pytest.mark.parametrize(
    "args,message",
    [
        (["simulate", "cart-pole-x", "--t-end", "abc"], "Invalid value for '--t-end'"),
        (["sweep", "segbot", "--samples", "3.5", "--out"], "Invalid value for '--samples'"),
        (["synthesize", "segbot", "--dt", "0", "--out"], "0 is out of range (expected >= 1e-06)"),
    ],
)
def test_plain_parameters_refuse_bad_values(args, message, tmp_path):
    out = tmp_path / "out"
    result = _invoke(*args, *([str(out)] if args[-1] == "--out" else []))
    assert result.exit_code == 2
    assert message in result.output
    assert not out.exists()


@pytest.mark.parametrize("name", ["sweep", "synthesize", "simulate", "report"])
def test_help_shows_option_text_literally_and_flags_without_a_type(name):
    """typer's markdown help is given every option's help as written (no emoji codes such as
    ``:b:`` turned into pictures), and a boolean flag has no ``<bool>`` type column."""
    import usmc.cli

    command = next(c for c in usmc.cli.app.registered_commands if (c.name or c.callback.__name__) == name)
    import inspect

    helps = [p.default.help for p in inspect.signature(command.callback).parameters.values() if p.default.help]
    from typer.testing import CliRunner

    out = CliRunner().invoke(usmc.cli.app, [name, "--help"], terminal_width=400, env={"COLUMNS": "400"})
    assert out.exit_code == 0
    text = " ".join(out.output.split())
    for h in helps:
        assert " ".join(h.replace("`", "").split()) in text, h
    assert "<bool>" not in out.output and all(ord(ch) < 0x2500 or 0x2500 <= ord(ch) < 0x2600 for ch in out.output)


def test_a_list_option_reaches_the_command(tmp_path):
    result = _invoke("sweep", "segbot", "--grid", "foo", "--grid", "bar", "--out", str(tmp_path / "out"))
    assert result.exit_code == 2
    assert "--grid 'foo'" in result.output  # the list reached the command, first item first


def test_an_error_after_a_signal_is_the_interrupt():
    """A CasADi call that drops the handler's exception returns None; the caller's error reads as the signal."""
    import signal

    import typer

    from usmc import interrupt
    from usmc.commands.common import _user_errors

    @_user_errors
    def command():
        with interrupt.deferred():  # the handler records the signal without raising, as inside C code
            interrupt._handler(signal.SIGINT, None)
        return None.T  # type: ignore[attr-defined]  # what the caller does with the dropped result

    with pytest.raises(typer.Exit) as exit_info:
        command()
    assert exit_info.value.exit_code == 130

    @_user_errors
    def plain_bug():
        return None.T  # type: ignore[attr-defined]

    with pytest.raises(AttributeError):  # without a signal an internal error stays one (exit 1)
        plain_bug()
