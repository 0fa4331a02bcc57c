"""The names of a model, known before any derivation: what a design is validated against."""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

from usmc.models.model import Symbols


@dataclass(frozen=True)
class ModelSignature:
    """What a design is checked against before any derivation: the model's names.

    Attributes
    ----------
    name : str
    coordinates, inputs, eliminated : tuple of str
    parameters : dict str -> float
        Parameter names with their defaults, in declaration order.
    definitions : tuple of str
        Named expressions (with their rates ``<name>_dot`` when they depend on positions only).
    positive : tuple of str
        Parameters that must be positive.
    symbols : Symbols
        The symbol table (cheap to build: no derivation), to parse expressions against.
    """

    name: str
    coordinates: tuple[str, ...]
    inputs: tuple[str, ...]
    parameters: dict
    eliminated: tuple[str, ...]
    definitions: tuple[str, ...]
    positive: tuple[str, ...]
    symbols: Symbols = field(repr=False, compare=False)

    @classmethod
    def of(cls, name: str, s: Symbols, positive=()) -> "ModelSignature":
        """The signature of a symbol table under declaration."""
        return cls(
            name,
            s.coordinates,
            s.inputs,
            dict(s.parameters),
            s.eliminated,
            tuple(s.definitions),
            tuple(positive),
            s,
        )

    @property
    def n(self) -> int:
        return len(self.coordinates)

    @property
    def m(self) -> int:
        return len(self.inputs)

    @property
    def state(self) -> list[str]:
        """State names in the order of x = (q, q_dot)."""
        return list(self.coordinates) + [c + "_dot" for c in self.coordinates]

    def names(self) -> dict[str, ca.SX]:
        """Every name an expression of (q, q_dot, p, u) may use."""
        return self.symbols.names()
