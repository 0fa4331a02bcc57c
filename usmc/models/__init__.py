"""Model declaration (Python API and TOML files) and the built-in model library."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from usmc.errors import InputError
from usmc.models.model import Model, Symbols

__all__ = ["Model", "Symbols", "get_model", "builtin_names"]


def builtin_names() -> list[str]:
    """Names of the built-in models, in registry order."""
    from usmc.models.library import BUILTIN

    return list(BUILTIN)


@lru_cache(maxsize=None)
def _builtin(name: str) -> Model:
    from usmc.models.library import BUILTIN

    return BUILTIN[name]()


def get_model(name_or_path: str, parameters: dict | None = None) -> Model:
    """A built-in model by name, or a model TOML file by path, with optional parameter overrides.

    Raises
    ------
    InputError
        When the name is neither a built-in model nor an existing ``.toml`` file.
    """
    if name_or_path in builtin_names():
        model = _builtin(name_or_path)
    elif str(name_or_path).endswith(".toml") or Path(name_or_path).is_file():
        from usmc.models.toml_model import load_model_toml

        model = load_model_toml(name_or_path)
    else:
        raise InputError(
            f"unknown model {name_or_path!r}: not a built-in ({', '.join(builtin_names())}) nor a .toml file"
        )
    return model.with_parameters(parameters) if parameters else model
