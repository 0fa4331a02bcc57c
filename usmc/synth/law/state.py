"""The controller state z: a typed layout of what each entry holds.

A controller carries state beside the plant's: integrated desired positions and rates of free
coordinates (``free_reference = "integrated"``, thesis eq 86's theta_d), adaptive parameter
estimates (eq 38-43), the path heading of the navigational loop (eq 65), and open-loop
integrated references of tracked coordinates (thesis Figure 14).  :class:`StateLayout` names
each entry with a :class:`StateKind` and the coordinate or parameter it belongs to, so stages
ask the layout instead of parsing names.

Each entry also has a display name (``qd:theta``, ``a:Mm``, ``nav:phi_d``, ``ref:psi_r``): the
names written into gains.json, CSV columns and the exported code's documentation.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class StateKind(StrEnum):
    """What a controller-state entry holds."""

    FREE_POSITION = "qd"  #: integrated desired position of a free coordinate
    FREE_RATE = "qd_dot"  #: integrated desired rate of a free coordinate
    ESTIMATE = "a"  #: adaptive estimate of a model parameter
    PATH_HEADING = "nav"  #: desired heading phi_d of the navigational loop
    OPEN_LOOP_REFERENCE = "ref"  #: open-loop integrated reference of a tracked coordinate


@dataclass(frozen=True)
class StateEntry:
    """One entry of z: its kind and the coordinate or parameter it belongs to."""

    kind: StateKind
    target: str

    @property
    def name(self) -> str:
        """Display name, ``<kind>:<target>`` (``nav:phi_d`` for the path heading)."""
        return f"{self.kind.value}:{self.target}"


@dataclass(frozen=True)
class StateLayout:
    """The ordered entries of a controller state z."""

    entries: tuple[StateEntry, ...] = ()

    def __len__(self) -> int:
        return len(self.entries)

    def __iter__(self):
        return iter(self.entries)

    @property
    def names(self) -> list[str]:
        return [e.name for e in self.entries]

    def __add__(self, other: StateLayout) -> StateLayout:
        return StateLayout(self.entries + other.entries)

    def indices(self, kind: StateKind) -> list[int]:
        """Positions in z of the entries of one kind, in order."""
        return [i for i, e in enumerate(self.entries) if e.kind is kind]

    def targets(self, kind: StateKind) -> list[str]:
        """Coordinates or parameters of the entries of one kind, in order."""
        return [e.target for e in self.entries if e.kind is kind]


def entry(kind: StateKind, target: str) -> StateEntry:
    """Shorthand for :class:`StateEntry`."""
    return StateEntry(kind, target)


#: The path heading's target name (its display name is ``nav:phi_d``).
PATH_HEADING = StateEntry(StateKind.PATH_HEADING, "phi_d")
