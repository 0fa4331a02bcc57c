"""Adjustments of typer for usmc's command line, applied once when :mod:`usmc.commands.common` loads.

* Boolean flags show as flags in the help (``--json``, not ``--json <bool>``).
* typer's markdown help replaces ``:b:`` by an emoji; help text such as ``NAME=a:b:n`` stays
  literal.  The patch is applied when help is formatted, so that a command that shows no help
  never imports typer's rich help module (markdown-it, pygments: about 0.15 s).
* Plain parameters (``str``, ``int``, ``float``, ``bool`` and lists of them, without a custom
  parser) are converted here instead of by a pydantic ``TypeAdapter`` per parameter: importing
  pydantic costs about 0.2 s of every command's start-up.  Every other annotation, and any typer
  version without this hook, keeps typer's own conversion.

Each adjustment checks that the typer internals it touches exist and is skipped otherwise, so
another typer version works unchanged (only slower to start or with the emoji rule).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, get_args, get_origin

from typer import core as _core

_TRUE = frozenset({"1", "on", "t", "true", "y", "yes"})
_FALSE = frozenset({"0", "off", "f", "false", "n", "no"})


def _flag_type(display):
    """No type column for a boolean flag."""

    @functools.wraps(display)
    def wrapper(self, ctx):
        return None if getattr(self, "is_flag", False) else display(self, ctx)

    return wrapper


def _literal_emoji() -> None:
    """Emoji codes in help text stay text (typer's rich help module imported here, on demand)."""
    try:
        from typer import rich_utils

        class _LiteralEmoji:
            @staticmethod
            def replace(text: str) -> str:
                return text

        rich_utils.Emoji = _LiteralEmoji  # type: ignore[assignment, misc]
    except (ImportError, AttributeError):  # pragma: no cover - other typer versions
        pass


def _with_literal_emoji(format_help):
    @functools.wraps(format_help)
    def wrapper(self, ctx, formatter):
        _literal_emoji()
        return format_help(self, ctx, formatter)

    return wrapper


def _leaf(annotation: Any, text: Any) -> Any:
    """One command-line value as ``annotation`` (str, int, float or bool).

    Raises
    ------
    ValueError
        The value is not of the type (typer reports it as an invalid value of the option).
    """
    if annotation is str:
        return text.decode() if isinstance(text, bytes) else str(text)
    if annotation is bool:
        if isinstance(text, bool):
            return text
        word = str(text).strip().lower()
        if word in _TRUE or word in _FALSE:
            return word in _TRUE
        raise ValueError(f"{text!r} is not a valid boolean (expected true or false)")
    if isinstance(text, bool):
        raise ValueError(f"{text!r} is not a valid {'integer' if annotation is int else 'number'}")
    if annotation is int:
        if isinstance(text, int):
            return text
        try:
            return int(str(text).strip())
        except ValueError:
            pass
        try:
            number = float(str(text).strip())
        except ValueError:
            number = float("nan")
        if number.is_integer():
            return int(number)
        raise ValueError(f"{text!r} is not a valid integer")
    try:
        return float(text if isinstance(text, (int, float)) else str(text).strip())
    except ValueError:
        raise ValueError(f"{text!r} is not a valid number") from None


_LEAVES = (str, int, float, bool)


def _plain(descriptor) -> tuple[Any, bool] | None:
    """(leaf type, is a list) of a parameter usmc converts itself, or None (typer converts it)."""
    info = descriptor.parameter_info
    if descriptor.file_annotation is not None or getattr(info, "parser", None) is not None:
        return None
    if getattr(info, "clamp", False):
        return None
    annotation = descriptor.annotation
    if get_origin(annotation) is list:
        args = get_args(annotation)
        return (args[0], True) if len(args) == 1 and args[0] in _LEAVES else None
    return (annotation, False) if annotation in _LEAVES else None


def _install_plain_conversion() -> None:
    """Replace typer's per-parameter pydantic adapters for plain types (module docstring)."""
    build = getattr(_core, "build_runtime_param", None)
    try:
        from typer._click.exceptions import BadParameter
        from typer._coercion import RuntimeParam
    except ImportError:  # pragma: no cover - other typer versions
        return
    if build is None or not dataclasses.is_dataclass(RuntimeParam):
        return

    @dataclasses.dataclass(frozen=True)
    class PlainRuntimeParam(RuntimeParam):  # type: ignore[misc, valid-type]
        """Conversion of a str/int/float/bool parameter (or a list of them), with typer's min/max."""

        leaf: Any = None
        many: bool = False

        def _coerce_value(self, value: Any, param: Any, ctx: Any) -> Any:
            try:
                if self.many:
                    items = value if isinstance(value, (list, tuple)) else [value]
                    return [self._check(_leaf(self.leaf, v)) for v in items]
                return self._check(_leaf(self.leaf, value))
            except ValueError as err:
                raise BadParameter(str(err), ctx=ctx, param=param) from None

        def _check(self, v: Any) -> Any:
            low, high = self.parameter_info.min, self.parameter_info.max
            if low is not None and v < low:
                raise ValueError(f"{v!r} is out of range (expected >= {low})")
            if high is not None and v > high:
                raise ValueError(f"{v!r} is out of range (expected <= {high})")
            return v

    @functools.wraps(build)
    def build_runtime_param(descriptor):
        plain = _plain(descriptor)
        if plain is None:
            return build(descriptor)
        return PlainRuntimeParam(
            annotation=descriptor.annotation, parameter_info=descriptor.parameter_info, leaf=plain[0], many=plain[1]
        )

    _core.build_runtime_param = build_runtime_param  # type: ignore[attr-defined]


_INSTALLED = {"done": False}


def install() -> None:
    """Apply the adjustments (once per process)."""
    if _INSTALLED["done"]:
        return
    _INSTALLED["done"] = True
    option = getattr(_core, "TyperOption", None)
    if option is not None and hasattr(option, "display_type_rich"):
        option.display_type_rich = _flag_type(option.display_type_rich)  # type: ignore[method-assign]
    for cls in (getattr(_core, "TyperGroup", None), getattr(_core, "TyperCommand", None)):
        if cls is not None and hasattr(cls, "format_help"):
            cls.format_help = _with_literal_emoji(cls.format_help)  # type: ignore[method-assign]
    _install_plain_conversion()
