"""Linear controllability: staircase rank and PBH modes.

Linear part.  The rank of the controllability matrix [B, AB, ..., A^(2n-1) B] (python-control's
``ctrb``) is numerically unreliable: its columns span many orders of magnitude (a 6-link
pendulum on a cart gives rank 10 of 14).  Here the controllable subspace is found by the
orthogonal staircase (controllability Hessenberg) reduction, which only takes SVDs of blocks of
orthogonally transformed (A, B), and the uncontrollable modes by the PBH test:
lambda is uncontrollable iff rank [A - lambda I, B] < n, with left null vector w^T.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Relative tolerance on singular values, scaled by the norm of [A, B] after balancing.
RANK_RTOL = 1e-9


@dataclass(frozen=True)
class UncontrollableMode:
    """One uncontrollable mode: eigenvalue and PBH left eigenvector (w^T A = lambda w^T, w^T B = 0)."""

    eigenvalue: complex
    left_eigenvector: np.ndarray
    multiplicity: int = 1

    def describe(self, names) -> dict:
        """Plain data: eigenvalue (re, im) and the eigenvector's significant entries by state name."""
        w = self.left_eigenvector
        big = np.abs(w) > 1e-6 * np.max(np.abs(w))
        entries = {n: _num(v) for n, v, b in zip(names, w, big) if b}
        return {"eigenvalue": _num(self.eigenvalue), "multiplicity": self.multiplicity, "left_eigenvector": entries}


def _num(v):
    v = complex(v)
    re, im = round(v.real, 12) + 0.0, round(v.imag, 12) + 0.0  # + 0.0 turns -0.0 into 0.0
    return re if abs(v.imag) < 1e-12 else [re, im]


def _balance(A: np.ndarray, B: np.ndarray):
    """Diagonal state scaling T (powers of 2) so that rows/columns of A have similar norms."""
    n = A.shape[0]
    d = np.ones(n)
    Ab = A.copy()
    for _ in range(20):
        changed = False
        for i in range(n):
            c = np.linalg.norm(np.delete(Ab[:, i], i))
            r = np.linalg.norm(np.delete(Ab[i, :], i))
            if c == 0 or r == 0:
                continue
            f = 2.0 ** np.round(np.log2(np.sqrt(r / c)))
            if f != 1.0:
                Ab[:, i] *= f
                Ab[i, :] /= f
                d[i] *= f
                changed = True
        if not changed:
            break
    Bb = B / d[:, None]
    return Ab, Bb, d


def controllable_subspace(A, B, rtol: float = RANK_RTOL):
    """Dimension of the controllable subspace and an orthonormal basis of the uncontrollable one.

    Parameters
    ----------
    A : (n, n) array
    B : (n, m) array
    rtol : float
        Singular values below ``rtol * max(||A||, ||B||, 1e-300)`` (after balancing) count as 0.

    Returns
    -------
    rank : int
    Q : (n, n) orthogonal array, first ``rank`` columns span the controllable subspace
        (in balanced coordinates).
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n = A.shape[0]
    if B.size == 0:
        return 0, np.eye(n)
    Ab, Bb, _ = _balance(A, B)
    norms = np.linalg.norm(Bb, axis=0)
    Bb = Bb[:, norms > 0] / norms[norms > 0] if np.any(norms > 0) else Bb[:, :0]
    scale = max(float(np.linalg.norm(Ab, 2)), float(np.linalg.norm(Bb, 2)), 1e-300)
    tol = rtol * scale
    Q = np.eye(n)
    Aw, Bw = Ab.copy(), Bb.copy()
    rank = 0
    while Aw.shape[0] and Bw.shape[1]:
        U, s, _ = np.linalg.svd(Bw)
        r = int(np.sum(s > tol))
        if r == 0:
            break
        k = Aw.shape[0]
        T = np.eye(n)
        T[rank:, rank:] = U
        Q = Q @ T
        At = U.T @ Aw @ U
        rank += r
        if r == k:
            break
        Bw = At[r:, :r]
        Aw = At[r:, r:]
    return rank, Q


def controllability_rank(A, B, rtol: float = RANK_RTOL) -> int:
    """Rank of the controllable subspace of (A, B) by the staircase reduction."""
    return controllable_subspace(A, B, rtol)[0]


def uncontrollable_modes(A, B, rtol: float = RANK_RTOL) -> list[UncontrollableMode]:
    """Uncontrollable eigenvalues of (A, B) with their PBH left eigenvectors.

    The eigenvalues are those of the uncontrollable block of the staircase form; for each
    distinct one, w is the left singular vector of [A - lambda I, B] for its smallest
    singular value (returned in the original, unbalanced state coordinates).
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n = A.shape[0]
    rank, Q = controllable_subspace(A, B, rtol)
    if rank == n:
        return []
    Ab, Bb, d = _balance(A, B)
    Au = (Q.T @ Ab @ Q)[rank:, rank:]
    eigs = np.linalg.eigvals(Au)
    modes: list[UncontrollableMode] = []
    seen: list[complex] = []
    scale = max(float(np.linalg.norm(A, 2)), 1.0)
    for lam in eigs:
        if any(abs(lam - s) <= 1e-7 * scale for s in seen):
            continue
        seen.append(lam)
        mult = int(np.sum(np.abs(eigs - lam) <= 1e-7 * scale))
        lam_r = complex(np.round(lam.real, 12), np.round(lam.imag, 12))
        Mx = np.hstack([A - lam_r * np.eye(n), B]).astype(complex)
        U, _, _ = np.linalg.svd(Mx)
        w = U[:, -1].conj()
        w = w / w[np.argmax(np.abs(w))]
        if np.allclose(w.imag, 0, atol=1e-12):
            w = w.real
        modes.append(UncontrollableMode(lam_r if lam_r.imag else lam_r.real, w, mult))
    return modes


def pbh_modes(A, B, rtol: float = RANK_RTOL) -> list[dict]:
    """The PBH test of every mode: each distinct eigenvalue of A, its multiplicity, whether it is
    controllable, and sigma_min([A - lambda I, B]) / ||[A, B]|| (0 for an uncontrollable mode).

    The verdict is that of :func:`uncontrollable_modes` (the staircase's uncontrollable block);
    the relative singular value says how close a controllable mode is to losing control.
    Sorted by real part, then imaginary part.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n = A.shape[0]
    eigs = np.linalg.eigvals(A) if n else np.zeros(0)
    scale = max(float(np.linalg.norm(A, 2)), 1.0)
    norm = max(float(np.linalg.norm(np.hstack([A, B]), 2)), 1e-300)
    lost = [m.eigenvalue for m in uncontrollable_modes(A, B, rtol)]
    out: list[dict] = []
    seen: list[complex] = []
    for lam in sorted(eigs, key=lambda v: (round(v.real, 9), round(v.imag, 9))):
        if any(abs(lam - s) <= 1e-7 * scale for s in seen):
            continue
        seen.append(lam)
        mult = int(np.sum(np.abs(eigs - lam) <= 1e-7 * scale))
        sigma = np.linalg.svd(np.hstack([A - lam * np.eye(n), B]).astype(complex), compute_uv=False)[-1]
        controllable = not any(abs(lam - w) <= 1e-7 * scale for w in lost)
        out.append(
            {
                "eigenvalue": _num(lam),
                "multiplicity": mult,
                "controllable": bool(controllable),
                "sigma_min_relative": float(sigma / norm) if controllable else 0.0,
            }
        )
    return out
