"""usmc: underactuated sliding-mode tracking control, derived, verified and exported.

The public API, loaded lazily so that ``import usmc`` (and the CLI's start-up) does not import
CasADi until a name that needs it is used::

    import usmc

    model = usmc.get_model("cart-pole")          # or usmc.load_model("examples/models/cart-pole.toml")
    report = usmc.verify(model)
    design = usmc.load_design("cart-pole-x")
    synthesis = usmc.synthesize(design)
    result = usmc.simulate(design, "usmc")

File formats: docs/model-file.md, docs/design-file.md; conventions: docs/conventions.md.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

#: The package version (the same string as ``[project] version`` in pyproject.toml; a test checks
#: them equal).  A literal, not ``importlib.metadata``: reading the installed metadata costs about
#: 0.1 s of every command's start-up.
__version__ = "0.1.0"

# Public name -> (module, attribute), imported on first use (tests/test_docs.py imports each).
_EXPORTS: dict[str, tuple[str, str]] = {
    # the plant
    "Model": ("usmc.models.model", "Model"),
    "Symbols": ("usmc.models.model", "Symbols"),
    "get_model": ("usmc.models", "get_model"),
    "load_model": ("usmc.models", "load_model"),
    "builtin_models": ("usmc.models", "builtin_names"),
    "verify": ("usmc.models.verify", "verify"),
    "linearize": ("usmc.models.linearise", "linearize"),
    "audit": ("usmc.models.accessibility", "audit"),
    "dynamics_at": ("usmc.models.evaluate", "dynamics_at"),
    # the controller
    "Design": ("usmc.synth.design", "Design"),
    "load_design": ("usmc.synth.design", "load_design"),
    "builtin_designs": ("usmc.synth.design", "builtin_designs"),
    "synthesize": ("usmc.synth.pipeline", "synthesize"),
    "Synthesis": ("usmc.synth.pipeline", "Synthesis"),
    "run": ("usmc.synth.run", "run"),
    "Run": ("usmc.synth.run", "Run"),
    "simulate": ("usmc.synth.run", "simulate"),
    "SimulationResult": ("usmc.synth.sim.result", "SimulationResult"),
    "render_all": ("usmc.synth.export", "render_all"),
    # errors
    "UsmcError": ("usmc.errors", "UsmcError"),
    "ExpressionError": ("usmc.errors", "ExpressionError"),
    "ModelError": ("usmc.errors", "ModelError"),
    "InputError": ("usmc.errors", "InputError"),
    "DesignError": ("usmc.errors", "DesignError"),
    "ExportError": ("usmc.errors", "ExportError"),
}

# Alternative spellings kept for code written against earlier versions.
_ALIASES: dict[str, tuple[str, str]] = {
    "SynthesisResult": ("usmc.synth.pipeline", "SynthesisResult"),
}


__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    target = _EXPORTS.get(name) or _ALIASES.get(name)
    if target is None:
        raise AttributeError(f"module 'usmc' has no attribute {name!r}")
    module, attribute = target
    try:
        value = getattr(import_module(module), attribute)
    except (ImportError, AttributeError) as err:
        raise AttributeError(f"module 'usmc' has no attribute {name!r} ({module}.{attribute}: {err})") from None
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
