"""Linearisation against the thesis's printed state-space matrices and closed forms."""

import numpy as np
import pytest

from usmc.errors import InputError
from usmc.models import get_model
from usmc.models.chain import cart_pendulum_chain
from usmc.models.linearise import linearize


def test_segbot_at_rest_reproduces_eq96():
    """Appendix B parameters (I1 = 0.0049 in the sheet; I1 does not enter at rest)."""
    lin = linearize(get_model("segbot"), parameters={"I1": 0.0049})
    assert lin.state == ["psi_r", "psi_l", "theta", "psi_r_dot", "psi_l_dot", "theta_dot"]
    A, B = lin.A, lin.B
    assert np.allclose(A[:3], np.hstack([np.zeros((3, 3)), np.eye(3)]))
    assert A[3, 2] == pytest.approx(-70.77, abs=0.01)
    assert A[4, 2] == pytest.approx(-70.77, abs=0.01)
    assert A[5, 2] == pytest.approx(83.88, abs=0.01)
    assert np.allclose(np.delete(A[3:], 2, axis=1), 0, atol=1e-12)
    assert np.allclose(B[3:], [[170.52, 30.96], [30.96, 170.52], [-53.79, -53.79]], atol=0.01)
    assert lin.controllability_rank == 6
    assert np.allclose(lin.equilibrium_residual, 0)
    # Closed form of Appendix B: A64 = (3 m_w + m_p) h_c m_p g / (3 m_w I2 + 3 m_w m_p h_c^2 + m_p I2).
    v = get_model("segbot").defaults
    den = 3 * v["m_w"] * v["I2"] + 3 * v["m_w"] * v["m_p"] * v["h_c"] ** 2 + v["m_p"] * v["I2"]
    assert A[5, 2] == pytest.approx((3 * v["m_w"] + v["m_p"]) * v["h_c"] * v["m_p"] * v["g"] / den, rel=1e-12)


def test_segbot_hw_reproduces_chapter5_linearisation():
    """Printed after eq 119: A entries -141.748, 196.426; B 696.232, 148.883, -372.719.

    Reproduced with W = 0.16375 (the default); Table 11's rounded 0.1639 shifts B11, B12 by 0.047.
    """
    lin = linearize(get_model("segbot-hw"))
    assert lin.A[3, 2] == pytest.approx(-141.748, abs=1e-3)
    assert lin.A[5, 2] == pytest.approx(196.426, abs=1e-3)
    assert np.allclose(lin.B[3:], [[696.232, 148.883], [148.883, 696.232], [-372.719, -372.719]], atol=1e-3)
    rounded = linearize(get_model("segbot-hw"), parameters={"W": 0.1639})
    assert rounded.B[3, 0] - 696.232 == pytest.approx(0.047, abs=0.001)


def test_rolling_wheel_ranks_eq78_eq79():
    m = get_model("rolling-wheel")
    rest = linearize(m)
    assert rest.controllability_rank == 4  # thesis after eq 78
    assert rest.uncontrollable_modes[0]["eigenvalue"] == 0
    assert rest.uncontrollable_modes[0]["multiplicity"] == 2
    steady = linearize(m, {"psi_dot": 2.0})
    assert steady.controllability_rank == 5  # thesis after eq 79
    # Steady rolling is a motion, not an equilibrium: f(x*) = (q_dot*, 0).
    assert np.allclose(steady.equilibrium_residual, [2, 0, 0, 0, 0, 0])
    assert steady.acceleration_residual == pytest.approx(0, abs=1e-12)
    # Eq 84 structure: theta_ddot gains 6/5 psi_dot phi_dot + 4/5 g theta / R, phi_ddot gets -2 theta_dot psi_dot.
    g, R = m.defaults["g"], m.defaults["R"]
    assert steady.A[4, 1] == pytest.approx(0.8 * g / R, rel=1e-12)
    assert steady.A[4, 5] == pytest.approx(1.2 * 2.0, rel=1e-12)
    assert steady.A[5, 4] == pytest.approx(-2 * 2.0, rel=1e-12)


def test_segbot_holonomic_closed_form():
    m = get_model("segbot-holonomic")
    v = m.defaults
    lin = linearize(m)
    M = np.array(
        [
            [3 * v["m_w"] * v["R"] ** 2 + v["m_p"] * v["R"] ** 2, v["m_p"] * v["h_c"] * v["R"]],
            [v["m_p"] * v["h_c"] * v["R"], v["m_p"] * v["h_c"] ** 2 + v["I_theta"]],
        ]
    )
    K = np.array([[0, 0], [0, -v["h_c"] * v["m_p"] * v["g"]]])
    Minv = np.linalg.inv(M)
    assert np.allclose(lin.A[2:, :2], -Minv @ K, rtol=1e-12)
    assert np.allclose(lin.B[2:, 0], Minv @ [1, -1 / v["N"]], rtol=1e-12)


@pytest.mark.parametrize("n", [6, 10])
def test_chain_rank_is_full_where_ctrb_fails(n):
    import control

    lin = linearize(cart_pendulum_chain(n))
    assert lin.controllability_rank == 2 * (n + 1)
    assert np.linalg.matrix_rank(control.ctrb(lin.A, lin.B)) < 2 * (n + 1)


def test_unknown_operating_point_name_is_a_user_error():
    with pytest.raises(InputError, match="no state or input 'thta'"):
        linearize(get_model("cart-pole"), {"thta": 1.0})


def test_inputs_enter_the_operating_point():
    lin = linearize(get_model("cart-pole"), {"F": 2.0})
    assert lin.equilibrium_residual[2] != 0  # pushing the cart accelerates it
