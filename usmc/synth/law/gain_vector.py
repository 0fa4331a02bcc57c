"""The USMC gains Lambda (diagonal, thesis eq 8) and Kd (eq 37) and their flat packing.

Every CasADi Function of the law takes the gains as one vector k = (diag Lambda, Kd row-major),
n + n^2 entries; :class:`Gains` is the only place that packs and unpacks it.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class Gains:
    """Lambda's diagonal (n,) and Kd (n, n) of the law tau = M q_r_ddot + C q_r_dot + G - Kd s."""

    Lambda: np.ndarray
    Kd: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "Lambda", np.asarray(self.Lambda, float).ravel())
        object.__setattr__(self, "Kd", np.asarray(self.Kd, float).reshape(len(self.Lambda), len(self.Lambda)))

    @property
    def n(self) -> int:
        return len(self.Lambda)

    def pack(self) -> np.ndarray:
        """k = (diag Lambda, Kd row-major)."""
        return np.r_[self.Lambda, self.Kd.ravel()]

    @classmethod
    def unpack(cls, k, n: int) -> Gains:
        """Inverse of :meth:`pack`."""
        k = np.asarray(k, float).ravel()
        return cls(k[:n], k[n:].reshape(n, n))

    @property
    def sym_Kd_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the symmetric part of Kd (V_dot = -s^T Kd s < 0 needs them positive)."""
        return np.linalg.eigvalsh(0.5 * (self.Kd + self.Kd.T))


def pack_gains(Lambda, Kd) -> np.ndarray:
    """k = (diag Lambda, Kd row-major); see :class:`Gains`."""
    return Gains(Lambda, Kd).pack()


def unpack_gains(k, n: int):
    """(Lambda, Kd) from k, for numpy arrays and CasADi symbols alike."""
    if isinstance(k, (ca.SX, ca.MX)):
        return k[:n], ca.reshape(k[n:], n, n).T
    g = Gains.unpack(k, n)
    return g.Lambda, g.Kd
