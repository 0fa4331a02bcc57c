"""`usmc verify`: every built-in model passes; deliberately wrong dynamics fail."""

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from usmc.models import builtin_names, get_model
from usmc.models.chain import cart_pendulum_chain
from usmc.models.dynamics import SYMBOLIC_SOLVE_MAX_N, Dynamics, _power_neutral
from usmc.models.integrator import FREE_MOTION, REFERENCE, cvodes
from usmc.models.verify import _free_integrator, _free_rhs, check_constraint, check_energy_drift, verify


def tampered(model, C):
    d = model.dynamics
    dyn = Dynamics.from_expressions(d.q, d.q_dot, d.u, d.p, d.M, C, d.G, d.B, d.Cd, d.energy, d.qe_rates)
    return replace(model, dynamics=dyn)


@pytest.mark.parametrize("name", builtin_names())
def test_builtin_models_pass_every_check(name):
    report = verify(get_model(name))
    names = [c.name for c in report.checks]
    expected = ["mass_matrix_pd", "skew_symmetry", "euler_lagrange", "energy_drift"]
    if not get_model(name).holonomic:
        expected += ["constraint", "power_neutral"]
    assert names == expected
    for c in report.checks:
        assert c.passed, (name, c)
    assert report.passed


def test_verify_is_reproducible():
    a = verify(get_model("segbot")).to_dict()
    b = verify(get_model("segbot")).to_dict()
    assert a == b


@pytest.mark.parametrize("name", ["cart-pole", "rolling-wheel", "segbot"])
def test_transposed_c_fails_lagrange_but_not_skew(name):
    """M_dot - 2C is skew iff M_dot = C + C^T, which is symmetric in C and C^T.

    So the transpose of a valid C always passes ``skew_symmetry`` (the example of a
    wrong C cannot fail that check); it is caught by ``euler_lagrange`` instead.
    """
    m = get_model(name)
    report = verify(tampered(m, m.dynamics.C.T))
    assert report.check("skew_symmetry").passed
    assert not report.check("euler_lagrange").passed
    assert report.check("euler_lagrange").value > 1e-3
    assert not report.passed


def test_printed_eq76_c_fails_skew_symmetry():
    """Eq 76's printed C gives the right C q_dot (Lagrange and energy pass) but is not skew."""
    m = get_model("rolling-wheel")
    s = m.symbols
    k = s["m"] * s["R"] ** 2
    th, psid, phid = s["theta"], s["psi_dot"], s["phi_dot"]
    C76 = ca.SX(3, 3)
    C76[0, 1] = 2.5 * k * ca.cos(th) * phid
    C76[1, 2] = -1.5 * k * ca.cos(th) * psid - 1.25 * k * ca.cos(th) * ca.sin(th) * phid
    C76[2, 1] = 0.5 * k * ca.cos(th) * (psid + 5 * ca.sin(th) * phid)
    report = verify(tampered(m, C76))
    assert report.check("euler_lagrange").passed
    assert report.check("energy_drift").passed
    assert not report.check("skew_symmetry").passed
    assert report.check("skew_symmetry").value > 1e6 * report.check("skew_symmetry").tolerance


@pytest.mark.parametrize("name,entry", [("cart-pole", (0, 1)), ("acrobot", (0, 1)), ("segbot", (2, 0))])
def test_dropped_coriolis_term_fails_lagrange_and_energy(name, entry):
    m = get_model(name)
    C = ca.SX(m.dynamics.C)
    C[entry] = 0
    report = verify(tampered(m, C))
    assert not report.check("euler_lagrange").passed
    assert not report.check("energy_drift").passed
    assert report.check("energy_drift").value > 1e-4
    assert report.check("mass_matrix_pd").passed


def test_power_neutrality_detects_a_working_residual():
    q, qd, p = ca.SX.sym("q", 2), ca.SX.sym("qd", 2), ca.SX.sym("p", 0)

    class S:
        parameters = {}

    S.q = q
    ok, value = _power_neutral(ca.vertcat(qd[0] * qd[1], -(qd[0] ** 2)), q, qd, p, S)
    assert ok and value < 1e-12  # q_dot^T g = qd0^2 qd1 - qd1 qd0^2 = 0
    ok, value = _power_neutral(ca.vertcat(qd[0] ** 2, 0), q, qd, p, S)
    assert not ok and value > 0.1


# The fast path (FREE_MOTION: Adams, functional iteration, no Jacobian) against the reference
# path (REFERENCE: BDF, Newton iteration on the Jacobian), both at abstol = reltol = 1e-12.
# Each path's integration error is ~1e-10 or less, so their figures may differ by that much:
# 1e-9 is a thousandth of the checks' tolerance of 1e-6.
PATHS_AGREE = 1e-9


def _drift(model, profile, seed=7):
    return check_energy_drift(model, model.p_vector(), np.random.default_rng(seed), profile=profile).value


@pytest.mark.parametrize("n", [3, SYMBOLIC_SOLVE_MAX_N + 2])  # symbolic solve, numeric solve of M
def test_fast_energy_drift_equals_the_reference_path(n):
    model = cart_pendulum_chain(n)
    fast, ref = _drift(model, FREE_MOTION), _drift(model, REFERENCE)
    assert fast < PATHS_AGREE and ref < PATHS_AGREE
    assert abs(fast - ref) <= PATHS_AGREE


def test_fast_path_measures_the_same_drift_of_wrong_dynamics():
    """C scaled by 1.01 does work q_dot^T (0.01 C) q_dot = 0.005 q_dot^T M_dot q_dot: T + V drifts by
    percent, and both paths give that figure to 1e-7 of itself."""
    m = cart_pendulum_chain(3)
    wrong = tampered(m, 1.01 * m.dynamics.C)
    fast, ref = _drift(wrong, FREE_MOTION), _drift(wrong, REFERENCE)
    assert fast > 1e-3
    assert abs(fast - ref) <= 1e-7 * ref


def test_fast_path_reaches_the_reference_final_state():
    """The same free motion of a 10-link chain over 1 s: final states agree to 1e-8, and no Jacobian is formed."""
    m = cart_pendulum_chain(SYMBOLIC_SOLVE_MAX_N + 2)
    x, P, ode = _free_rhs(m)
    rng = np.random.default_rng(11)
    x0 = np.r_[rng.uniform(-0.5, 0.5, m.n), rng.uniform(-1.0, 1.0, m.n)]
    p = m.p_vector()
    fast, ref = _free_integrator(x, P, ode, 1.0, FREE_MOTION), _free_integrator(x, P, ode, 1.0, REFERENCE)
    xf_fast = np.array(fast(x0=x0, p=p)["xf"]).ravel()
    xf_ref = np.array(ref(x0=x0, p=p)["xf"]).ravel()
    assert np.max(np.abs(xf_fast - xf_ref)) <= 1e-8 * max(1.0, np.max(np.abs(xf_ref)))
    assert fast.stats()["nlinsetups"] == 0 and ref.stats()["nlinsetups"] > 0


def test_underived_right_hand_side_changes_no_value():
    """Functional iteration on the ODE with and without its derivatives built: bit-identical states."""
    m = cart_pendulum_chain(SYMBOLIC_SOLVE_MAX_N + 2)
    x, P, ode = _free_rhs(m)
    t = ca.MX.sym("t")
    none = ca.MX(0, 1)
    derived = ca.Function(
        "dae", [t, x, ca.MX.sym("z", 0), P, ca.MX.sym("u", 0)], [ode, none, none, none], ca.dyn_in(), ca.dyn_out()
    )
    x0 = np.r_[np.linspace(-0.4, 0.4, m.n), np.linspace(1.0, -1.0, m.n)]
    p = m.p_vector()
    a = np.array(cvodes("a", {"x": x, "p": P, "ode": ode}, [1.0], FREE_MOTION)(x0=x0, p=p)["xf"])
    b = np.array(cvodes("b", derived, [1.0], FREE_MOTION)(x0=x0, p=p)["xf"])
    assert np.array_equal(a, b)


def test_fast_constraint_figure_equals_the_reference_path():
    """The constraint figure is a distance between two integrations (each some 1e-9 off after 1 s):
    the paths agree to 1e-8, a hundredth of the check's tolerance of 1e-6."""
    m = get_model("rolling-wheel")
    fast = check_constraint(m, m.p_vector(), np.random.default_rng(5), profile=FREE_MOTION).value
    ref = check_constraint(m, m.p_vector(), np.random.default_rng(5), profile=REFERENCE).value
    assert fast < 1e-8 and ref < 1e-8
    assert abs(fast - ref) <= 1e-8


@pytest.mark.slow
def test_forty_link_chain_passes_every_check():
    """The benchmark's largest chain (82 states, numeric solve of M): every check passes, drift far below 1e-6."""
    report = verify(cart_pendulum_chain(40), cache=False)
    assert report.passed, report.to_dict()
    assert report.check("energy_drift").value < PATHS_AGREE


def test_a_potential_that_is_not_a_number_fails_the_checks_it_enters():
    """(g - g)/(g - g) cos(a) is NaN everywhere: Lagrange's residual is NaN, which must fail (not
    count as 0), and so must the energy drift."""
    import casadi as ca

    from usmc.models.model import Model, Symbols
    from usmc.models.verify import verify

    s = Symbols(["a"], {"g": 9.81}, ["u"])
    a, a_dot, g = s["a"], s["a_dot"], s["g"]
    model = Model.declare("nan-potential", s, 0.5 * a_dot**2, (g - g) / (g - g) * ca.cos(a), [[1]])
    report = verify(model, cache=False)
    assert not report.passed
    assert not report.check("euler_lagrange").passed and report.check("euler_lagrange").value == float("inf")
    assert not report.check("energy_drift").passed
