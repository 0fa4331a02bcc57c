"""A model file whose energies a symbolic tool wrote (10^5 characters) loads and derives correctly."""

from pathlib import Path

import numpy as np
import pytest

from usmc.models.toml_model import load_model_toml

FILE = Path(__file__).parent / "data" / "five-link-arm-expanded.toml"
N = 5
LENGTH = 1 + np.arange(N) / 10  # as tests/data/make_five_link_arm.py
MASS = 1 + np.arange(N) / 5
GRAVITY = 9.81


def _centre_jacobians(q):
    """Jv (2 x N) of each link's centre and the heights of the centres, for relative angles q."""
    ang = np.cumsum(q)
    out, heights = [], []
    for i in range(N):
        J = np.zeros((2, N))
        for j in range(i + 1):
            # d/dq_j of the centre: every joint k >= j up to link i moves it (angles are cumulative).
            for k in range(j, i + 1):
                arm = LENGTH[k] / 2 if k == i else LENGTH[k]
                J[0, j] += arm * np.cos(ang[k])
                J[1, j] += arm * np.sin(ang[k])
        out.append(J)
        heights.append(-sum(LENGTH[k] * np.cos(ang[k]) for k in range(i)) - LENGTH[i] / 2 * np.cos(ang[i]))
    return out, np.array(heights)


def _mass_matrix(q):
    """M = sum_i m_i Jv_i^T Jv_i + I_i Jw_i^T Jw_i (uniform rods, I_i = m_i l_i^2 / 12)."""
    M = np.zeros((N, N))
    for i, Jv in enumerate(_centre_jacobians(q)[0]):
        Jw = np.r_[np.ones(i + 1), np.zeros(N - i - 1)]
        M += MASS[i] * Jv.T @ Jv + MASS[i] * LENGTH[i] ** 2 / 12 * np.outer(Jw, Jw)
    return M


def _gravity(q):
    """G = dV/dq with V = sum_i m_i g y_i, by the centres' Jacobians (dy_i/dq = Jv_i[1])."""
    return sum(MASS[i] * GRAVITY * Jv[1] for i, Jv in enumerate(_centre_jacobians(q)[0]))


@pytest.mark.slow
def test_a_100k_character_machine_written_model_loads_with_the_right_dynamics():
    text = FILE.read_text(encoding="utf-8")
    assert len(text) > 100_000
    model = load_model_toml(FILE)
    fns, p = model.dynamics.functions, model.p_vector()
    rng = np.random.default_rng(5)
    for _ in range(3):
        q = rng.uniform(-1.5, 1.5, N)
        M = np.array(fns["M"](q, p), float)
        G = np.array(fns["G"](q, p), float).ravel()
        np.testing.assert_allclose(M, _mass_matrix(q), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(G, _gravity(q), rtol=1e-12, atol=1e-11)
