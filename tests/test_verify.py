"""`usmc verify`: every built-in model passes; deliberately wrong dynamics fail."""

from dataclasses import replace

import casadi as ca
import pytest

from usmc.models import builtin_names, get_model
from usmc.models.dynamics import Dynamics, _power_neutral
from usmc.models.verify import verify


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
