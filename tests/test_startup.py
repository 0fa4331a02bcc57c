"""Start-up of the command line: what importing it loads, the plain parameter conversion, its error wrapper.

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
        (["simulate", "cart-pole-x", "--t-end", "abc"], "'abc' is not a valid number"),
        (["sweep", "segbot", "--samples", "3.5", "--out"], "'3.5' is not a valid integer"),
        (["synthesize", "segbot", "--dt", "0", "--out"], "0 is out of range (expected >= 1e-06)"),
    ],
)
def test_plain_parameters_refuse_bad_values(args, message, tmp_path):
    out = tmp_path / "out"
    result = _invoke(*args, *([str(out)] if args[-1] == "--out" else []))
    assert result.exit_code == 2
    assert message in result.output
    assert not out.exists()


def test_plain_conversion_values():
    from usmc.commands.typer_compat import _leaf

    assert _leaf(float, "1e-3") == 1e-3 and isinstance(_leaf(float, "2"), float)
    assert _leaf(int, "7") == 7 and _leaf(int, "4.0") == 4
    assert _leaf(bool, "yes") is True and _leaf(bool, "Off") is False
    assert _leaf(str, b"theta=1") == "theta=1"
    with pytest.raises(ValueError):
        _leaf(int, "4.5")
    with pytest.raises(ValueError):
        _leaf(bool, "maybe")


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
