"""The matrix exponential in numpy: scaling and squaring with a diagonal Pade approximant.

Higham's algorithm (N. J. Higham, "The scaling and squaring method for the matrix exponential
revisited", SIAM J. Matrix Anal. Appl. 26(4), 2005, Algorithm 2.3): for ||A||_1 <= theta_m the
[m/m] Pade approximant r_m(A) = q_m(A)^-1 p_m(A), m in {3, 5, 7, 9}, has a backward error
below the unit roundoff; otherwise A is scaled by 2^-s so that ||2^-s A||_1 <= theta_13, and
e^A = r_13(2^-s A)^(2^s) by s squarings.  p_m(A) = U + V and q_m(A) = -U + V with U the odd and
V the even powers, so one linear solve gives r_m.

It replaces ``scipy.linalg.expm`` in the ZOH discretisation (:func:`usmc.synth.gains.stability.zoh`),
whose import alone costs about half a second; both agree to about 1e-15 relative.
"""

from __future__ import annotations

import math

import numpy as np

#: theta_m of Higham (2005), Table 2.3: the largest ||A||_1 for which r_m has backward error <= 2^-53.
THETA = {3: 1.495585217958292e-2, 5: 2.539398330063230e-1, 7: 9.504178996162932e-1, 9: 2.097847961257068e0}
THETA_13 = 5.371920351148152e0

#: Coefficients b_0 ... b_m of p_m(x) = sum_j b_j x^j (q_m(x) = p_m(-x)).
PADE = {
    3: (120.0, 60.0, 12.0, 1.0),
    5: (30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0),
    7: (17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0),
    9: (
        17643225600.0,
        8821612800.0,
        2075673600.0,
        302702400.0,
        30270240.0,
        2162160.0,
        110880.0,
        3960.0,
        90.0,
        1.0,
    ),
}
PADE_13 = (
    64764752532480000.0,
    32382376266240000.0,
    7771770303897600.0,
    1187353796428800.0,
    129060195264000.0,
    10559470521600.0,
    670442572800.0,
    33522128640.0,
    1323241920.0,
    40840800.0,
    960960.0,
    16380.0,
    182.0,
    1.0,
)


def _low_order(A: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """(U, V) of r_m for m in {3, 5, 7, 9}: U = A sum_j b_{2j+1} A^{2j}, V = sum_j b_{2j} A^{2j}."""
    b = PADE[m]
    ident = np.eye(A.shape[0])
    A2 = A @ A
    powers = [ident, A2]
    while len(powers) < (m + 1) // 2:
        powers.append(powers[-1] @ A2)
    U = A @ sum(b[2 * j + 1] * P for j, P in enumerate(powers))
    V = sum(b[2 * j] * P for j, P in enumerate(powers))
    return U, V


def _order_13(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(U, V) of r_13, evaluated with the powers A^2, A^4, A^6 only (Higham 2005, eq 2.12)."""
    b = PADE_13
    ident = np.eye(A.shape[0])
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A4 @ A2
    U = A @ (A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * ident)
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 + b[0] * ident
    return U, V


def expm(A) -> np.ndarray:
    """e^A of a real square matrix (module docstring).

    Parameters
    ----------
    A : (N, N) array_like

    Returns
    -------
    (N, N) ndarray

    Raises
    ------
    ValueError
        When A is not square or not finite.
    """
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"expm: expected a square matrix, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError("expm: the matrix has entries that are not finite")
    if A.size == 0:
        return np.zeros_like(A)
    norm = float(np.max(np.sum(np.abs(A), axis=0)))
    for m, theta in THETA.items():
        if norm <= theta:
            U, V = _low_order(A, m)
            return np.linalg.solve(V - U, V + U)
    s = max(0, math.ceil(math.log2(norm / THETA_13)))
    U, V = _order_13(A / 2.0**s)
    E = np.linalg.solve(V - U, V + U)
    for _ in range(s):
        E = E @ E
    return E
