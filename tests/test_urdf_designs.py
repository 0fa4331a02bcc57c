"""Designs whose model is a URDF (examples/urdf/design-*.toml) synthesise like any other.

The cart-pole's LQR gain is checked against an LQR computed from Pinocchio's linearisation of
the same URDF (ABA derivatives, scipy's Riccati solver); the balancer's design gives the same
linearisation and gains as the same design on the built-in ``segbot`` model.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from usmc.synth.design import load_design
from usmc.synth.design.loader import design_from_dict
from usmc.synth.pipeline import synthesize

pin = pytest.importorskip("pinocchio")

URDF = Path(__file__).resolve().parents[1] / "examples" / "urdf"


@pytest.mark.slow
def test_cart_pole_design_matches_lqr_of_pinocchio_linearisation():
    design = load_design(str(URDF / "design-cart-pole.toml"))
    assert design.model.coordinates == ("x", "theta") and design.model.inputs == ("F_x",)
    syn = synthesize(design)
    assert syn.exact and not syn.unstable
    pmodel = pin.buildModelFromUrdf(str(URDF / "cart-pole.urdf"))
    data = pmodel.createData()
    q = pin.neutral(pmodel)  # x = 0, theta = 0 (cos, sin) = (1, 0): upright
    v = np.zeros(pmodel.nv)
    pin.computeABADerivatives(pmodel, data, q, v, np.zeros(pmodel.nv))
    ix = [pmodel.joints[pmodel.getJointId(c)].idx_v for c in design.model.coordinates]
    dq, dv = np.asarray(data.ddq_dq)[np.ix_(ix, ix)], np.asarray(data.ddq_dv)[np.ix_(ix, ix)]
    Minv = np.asarray(data.Minv)
    Minv = (np.triu(Minv) + np.triu(Minv, 1).T)[np.ix_(ix, ix)]
    damping = np.diag(np.asarray(pmodel.damping)[ix])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [dq, dv - Minv @ damping]])
    B = np.vstack([np.zeros((2, 1)), Minv @ np.array([[1.0], [0.0]])])
    np.testing.assert_allclose(syn.A, A, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(syn.B, B, rtol=1e-9, atol=1e-12)
    Q, R = np.diag([1.0, 10.0, 1.0, 1.0]), np.array([[0.1]])
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ P)
    np.testing.assert_allclose(syn.K_lqr, K, rtol=1e-7)
    np.testing.assert_allclose(syn.K_linearized, K, rtol=1e-6)


@pytest.mark.slow
def test_balancer_design_is_the_segbot_design():
    path = URDF / "design-balancer.toml"
    data = tomllib.loads(path.read_text())
    urdf = synthesize(load_design(str(path)))
    data["model"] = "segbot"
    builtin = synthesize(design_from_dict(data, "segbot-copy", path.parent))
    assert not urdf.unstable and urdf.rate == builtin.rate == 400.0
    np.testing.assert_allclose(urdf.A, builtin.A, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(urdf.B, builtin.B, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(urdf.K_linearized, builtin.K_linearized, rtol=1e-9, atol=1e-10)
