"""Seeded random kinematic trees against Pinocchio, beyond the hand-written examples.

Each tree has 2 to 5 joints of random types (revolute, continuous, prismatic, fixed) on random
parents (so branches occur), random axes, origins and rotations, and random inertials (positive
masses, inertia tensors R diag(d) R^T with d satisfying the triangle inequality, rotated by a
random rpy).  M, C q_dot, G and q_ddot must equal Pinocchio's to 1e-10 at 10 states per tree,
and the model file written by --toml must give the same M, C, G (1e-12).
"""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from usmc.models.toml_model import model_from_dict
from usmc.models.urdf_model import load_model_urdf, urdf_to_toml

pin = pytest.importorskip("pinocchio")

TREES = 8


def _triple(v) -> str:
    return " ".join(repr(float(x)) for x in v)


def random_urdf(seed: int) -> str:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 6))
    links = ['  <link name="base"/>']
    joints, transmissions = [], []
    kinds = ["revolute", "continuous", "prismatic", "fixed"]
    for k in range(1, n + 1):
        d = rng.uniform(0.01, 0.05, 3)
        d[2] = rng.uniform(abs(d[0] - d[1]) + 1e-3, d[0] + d[1])  # triangle inequality
        c, s = np.cos(rng.uniform(0, np.pi)), np.sin(rng.uniform(0, np.pi))
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        inertia = R @ np.diag(d) @ R.T
        links.append(
            f'  <link name="l{k}"><inertial><origin xyz="{_triple(rng.uniform(-0.2, 0.2, 3))}" '
            f'rpy="{_triple(rng.uniform(-1, 1, 3))}"/><mass value="{rng.uniform(0.2, 2.0):.17g}"/>'
            f'<inertia ixx="{inertia[0, 0]:.17g}" ixy="{inertia[0, 1]:.17g}" ixz="{inertia[0, 2]:.17g}" '
            f'iyy="{inertia[1, 1]:.17g}" iyz="{inertia[1, 2]:.17g}" izz="{inertia[2, 2]:.17g}"/></inertial></link>'
        )
        parent = "base" if k == 1 else f"l{int(rng.integers(1, k))}"
        kind = kinds[int(rng.integers(0, 3 if k == 1 else 4))]
        axis = rng.normal(size=3)
        if rng.uniform() < 0.5:
            axis = np.eye(3)[int(rng.integers(0, 3))]
        limit = '<limit effort="10" velocity="5" lower="-3" upper="3"/>' if kind in ("revolute", "prismatic") else ""
        joints.append(
            f'  <joint name="j{k}" type="{kind}"><parent link="{parent}"/><child link="l{k}"/>'
            f'<origin xyz="{_triple(rng.uniform(-0.3, 0.3, 3))}" rpy="{_triple(rng.uniform(-1.5, 1.5, 3))}"/>'
            f'<axis xyz="{_triple(axis)}"/>{limit}<dynamics damping="{rng.uniform(0, 0.1):.17g}"/></joint>'
        )
        if kind != "fixed":
            transmissions.append(
                f'  <transmission name="t{k}"><type>transmission_interface/SimpleTransmission</type>'
                f'<joint name="j{k}"/><actuator name="a{k}"/></transmission>'
            )
    return "\n".join(['<?xml version="1.0"?>', f'<robot name="random{seed}">', *links, *joints, *transmissions])


def _pin_state(model, pmodel, q, qd):
    pq, pv = pin.neutral(pmodel), np.zeros(pmodel.nv)
    for c, a, b in zip(model.coordinates, q, qd):
        joint = pmodel.joints[pmodel.getJointId(c)]
        if joint.nq == 2:
            pq[joint.idx_q : joint.idx_q + 2] = (np.cos(a), np.sin(a))
        else:
            pq[joint.idx_q] = a
        pv[joint.idx_v] = b
    return pq, pv


def _close(a, b, rtol, scale=0.0):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert np.linalg.norm(a - b) <= rtol * max(float(np.linalg.norm(b)), scale)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(TREES))
def test_random_tree_equals_pinocchio(seed, tmp_path):
    path = tmp_path / f"random{seed}.urdf"
    path.write_text(random_urdf(seed) + "\n</robot>\n")  # the first joint always moves
    model = load_model_urdf(str(path))
    pmodel = pin.buildModelFromUrdf(str(path))
    data = pmodel.createData()
    assert pmodel.nv == model.n
    idx = [pmodel.joints[pmodel.getJointId(c)].idx_v for c in model.coordinates]
    again = model_from_dict(tomllib.loads(urdf_to_toml(str(path))), "again")
    f, g = model.dynamics.functions, again.dynamics.functions
    p = model.p_vector()
    rng = np.random.default_rng(100 + seed)
    for _ in range(10):
        q, qd = rng.uniform(-2, 2, model.n), rng.uniform(-2, 2, model.n)
        u = rng.uniform(-1, 1, model.m)
        pq, pv = _pin_state(model, pmodel, q, qd)
        M_pin = pin.crba(pmodel, data, pq)
        M_pin = (np.triu(M_pin) + np.triu(M_pin, 1).T)[np.ix_(idx, idx)]
        G_pin = pin.computeGeneralizedGravity(pmodel, data, pq)
        Cqd_pin = (pin.rnea(pmodel, data, pq, pv, np.zeros(pmodel.nv)) - G_pin)[idx]
        M = np.array(f["M"](q=q, p=p)["M"])
        C = np.array(f["C"](q=q, q_dot=qd, p=p)["C"])
        scale = np.linalg.norm(M) * float(qd @ qd)
        _close(M, M_pin, 1e-10)
        _close(C @ qd, Cqd_pin, 1e-10, scale)
        _close(np.array(f["G"](q=q, p=p)["G"]).ravel(), G_pin[idx], 1e-10, np.linalg.norm(M))
        tau = np.zeros(pmodel.nv)
        B = np.array(f["B"](q=q, p=p)["B"])
        Cd = np.array(f["Cd"](q=q, p=p)["Cd"])
        tau[idx] = B @ u - Cd @ qd
        qdd_pin = pin.aba(pmodel, data, pq, pv, tau)[idx]
        _close(np.array(f["q_ddot"](q=q, q_dot=qd, u=u, p=p)["q_ddot"]).ravel(), qdd_pin, 1e-10)
        _close(g["M"](q=q, p=p)["M"], M, 1e-12)
        _close(g["C"](q=q, q_dot=qd, p=p)["C"], C, 1e-12, scale)
        _close(g["G"](q=q, p=p)["G"], f["G"](q=q, p=p)["G"], 1e-12, np.linalg.norm(M))
