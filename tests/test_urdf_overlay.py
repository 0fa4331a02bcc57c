"""Overlay features beyond the examples: a floating joint replaced by [base], another gravity."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from usmc.models import load_model

pin = pytest.importorskip("pinocchio")

URDF = Path(__file__).resolve().parents[1] / "examples" / "urdf"


def test_floating_joint_with_a_base_is_the_rooted_balancer(tmp_path):
    """world --floating--> axle: the overlay's [base] poses the axle, as when the axle is the root."""
    text = (URDF / "balancer.urdf").read_text()
    text = text.replace(
        '<link name="axle"/>',
        '<link name="world"/>\n  <link name="axle"/>\n  <joint name="free" type="floating">'
        '<parent link="world"/><child link="axle"/></joint>',
    )
    (tmp_path / "floating.urdf").write_text(text)
    (tmp_path / "floating.usmc.toml").write_text((URDF / "balancer.usmc.toml").read_text())
    floating = load_model(str(tmp_path / "floating.urdf"))
    rooted = load_model(str(URDF / "balancer.urdf"))
    assert floating.coordinates == rooted.coordinates and floating.parameters == rooted.parameters
    rng = np.random.default_rng(3)
    p = rooted.p_vector()
    for _ in range(20):
        q, qd = rng.uniform(-3, 3, 3), rng.uniform(-2, 2, 3)
        for key, args in (("M", dict(q=q, p=p)), ("C", dict(q=q, q_dot=qd, p=p)), ("G", dict(q=q, p=p))):
            a = np.array(floating.dynamics.functions[key](**args)[key])
            b = np.array(rooted.dynamics.functions[key](**args)[key])
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)


def test_gravity_from_the_overlay_equals_pinocchio_with_that_gravity(tmp_path):
    """The Furuta pendulum with gravity along -x at 3.7 m/s^2: G as Pinocchio's with model.gravity set."""
    (tmp_path / "furuta.urdf").write_text((URDF / "furuta.urdf").read_text())
    (tmp_path / "furuta.usmc.toml").write_text("gravity = [-3.7, 0.0, 0.0]\n")
    model = load_model(str(tmp_path / "furuta.urdf"))
    assert model.defaults["g"] == pytest.approx(3.7, rel=1e-15)
    pmodel = pin.buildModelFromUrdf(str(tmp_path / "furuta.urdf"))
    pmodel.gravity.linear = np.array([-3.7, 0.0, 0.0])
    data = pmodel.createData()
    rng = np.random.default_rng(8)
    idx = [pmodel.joints[pmodel.getJointId(c)].idx_v for c in model.coordinates]
    for _ in range(20):
        q = rng.uniform(-3, 3, 2)
        pq = pin.neutral(pmodel)
        pq[pmodel.joints[pmodel.getJointId("alpha")].idx_q] = q[0]
        j = pmodel.joints[pmodel.getJointId("beta")]
        pq[j.idx_q : j.idx_q + 2] = (np.cos(q[1]), np.sin(q[1]))
        G_pin = pin.computeGeneralizedGravity(pmodel, data, pq)[idx]
        G = np.array(model.dynamics.functions["G"](q=q, p=model.p_vector())["G"]).ravel()
        assert np.linalg.norm(G - G_pin) <= 1e-10 * np.linalg.norm(G_pin)


def test_a_number_above_the_base_cannot_be_a_parameter(tmp_path):
    from usmc.errors import ModelError

    text = (
        (URDF / "balancer.urdf")
        .read_text()
        .replace(
            '<link name="axle"/>',
            '<link name="world"/>\n  <link name="axle"/>\n  <joint name="free" type="floating">'
            '<parent link="world"/><child link="axle"/><origin xyz="0 0 0.3"/></joint>',
        )
    )
    (tmp_path / "floating.urdf").write_text(text)
    overlay = (URDF / "balancer.usmc.toml").read_text().replace('m_p = "body.mass"', 'm_p = "body.mass"\nz0 = "free.z"')
    (tmp_path / "floating.usmc.toml").write_text(overlay)
    with pytest.raises(
        ModelError, match=r"parameters.z0: 'free.z' does not move with the model \(it is above its base 'axle'\)"
    ):
        load_model(str(tmp_path / "floating.urdf"))
