"""Model declaration (Python API and TOML files) and the built-in model library."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

from usmc.errors import InputError
from usmc.models.model import Model, Symbols

if TYPE_CHECKING:
    from usmc.models.signature import ModelSignature

__all__ = ["Model", "Symbols", "get_model", "load_model", "builtin_names", "is_builtin", "register"]


def builtin_names() -> list[str]:
    """Names of the built-in models, in registry order."""
    from usmc.models.library import BUILTIN

    return list(BUILTIN)


#: How ``usmc models`` lists the chain family (one row, not 20 derivations).
CHAIN_FAMILY = "chain-N"


#: Models declared in Python and registered by name (:func:`register`).
_REGISTERED: dict[str, Model] = {}


def register(model: Model) -> Model:
    """Make a model declared in Python resolvable by its name (in designs, :func:`get_model`).

    A registered name shadows a built-in model of the same name; returns the model.
    """
    _REGISTERED[model.name] = model
    return model


def registered(name: str) -> Model | None:
    """The model registered under ``name``, or None."""
    return _REGISTERED.get(str(name))


def is_builtin(name: str) -> bool:
    """A built-in model name: one of :func:`builtin_names`, or ``chain-N`` with N in 1..20."""
    from usmc.models.chain import chain_links

    return name in builtin_names() or chain_links(name) is not None


@lru_cache(maxsize=None)
def _builtin(name: str) -> Model:
    from usmc import progress
    from usmc.models.chain import cart_pendulum_chain, chain_links
    from usmc.models.library import BUILTIN

    progress.stage(f"deriving the equations of motion of {name}")
    n = chain_links(name)
    if n is not None:
        return cart_pendulum_chain(n, name=name)
    return BUILTIN[name]()


def get_model(name_or_path: str, parameters: dict | None = None) -> Model:
    """A built-in model by name, or a model TOML file by path, with optional parameter overrides.

    ``chain-N`` (N = 1..20) is the N-link pendulum on a cart (:mod:`usmc.models.chain`), derived
    on first use.

    Raises
    ------
    InputError
        When the name is neither a built-in model nor an existing ``.toml`` file.
    """
    if str(name_or_path) in _REGISTERED:
        model = _REGISTERED[str(name_or_path)]
    elif is_builtin(str(name_or_path)):
        model = _builtin(str(name_or_path))
    elif str(name_or_path).lower().endswith((".toml", ".urdf", ".xacro")) or Path(name_or_path).is_file():
        model = load_model(name_or_path)
    else:
        raise InputError(
            f"unknown model {name_or_path!r}: not a built-in ({', '.join(builtin_names())}, {CHAIN_FAMILY} for "
            "N = 1..20) nor a .toml or .urdf file"
        )
    return model.with_parameters(parameters) if parameters else model


def load_model(path, overlay=None) -> Model:
    """A model file: a model TOML file, or a URDF (``.urdf``) with its overlay (docs/urdf.md).

    ``overlay`` (URDF only) is the overlay file; by default ``robot.usmc.toml`` beside
    ``robot.urdf`` when it exists.

    Raises
    ------
    ModelError
        One line naming the file, the key or element and what is wrong.
    """
    from usmc.models.urdf_model import is_urdf

    if is_urdf(path):
        from usmc import progress
        from usmc.models.urdf_model import load_model_urdf

        progress.stage(f"deriving the equations of motion of {Path(path).name}")
        return load_model_urdf(path, overlay)
    if overlay is not None:
        raise InputError(f"{path}: an overlay is read only with a URDF model (expected a .urdf file)")
    from usmc.models.toml_model import load_model_toml

    return load_model_toml(path)


def model_signature(name_or_path: str) -> "ModelSignature":
    """The signature of a built-in model or a model TOML file, without any derivation.

    Raises
    ------
    InputError
        When the name is neither a built-in model nor an existing ``.toml`` file.
    ModelError
        When the model file is malformed (see :func:`usmc.models.toml_model.toml_signature`).
    """
    from pathlib import Path

    from usmc.models.chain import POSITIVE, chain_links, chain_symbols
    from usmc.models.library import BUILTIN, builtin_signature
    from usmc.models.signature import ModelSignature

    declared = registered(name_or_path)
    if declared is not None:
        return ModelSignature.of(declared.name, declared.symbols, declared.positive)
    if name_or_path in BUILTIN:
        return builtin_signature(name_or_path)
    links = chain_links(name_or_path)
    if links is not None:
        return ModelSignature.of(name_or_path, chain_symbols(links), POSITIVE)
    from usmc.models.urdf_model import is_urdf

    if is_urdf(name_or_path):
        from usmc.models.urdf_model import urdf_signature

        return urdf_signature(name_or_path)
    if str(name_or_path).endswith(".toml") or Path(name_or_path).is_file():
        from usmc.models.toml_model import toml_signature

        return toml_signature(name_or_path)
    raise InputError(f"unknown model {name_or_path!r}: not a built-in ({', '.join(BUILTIN)}) nor a .toml or .urdf file")
