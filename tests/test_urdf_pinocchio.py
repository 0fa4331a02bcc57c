"""URDF models against Pinocchio: M (crba), C q_dot and G (rnea), q_ddot (aba) from the same file.

Pinocchio builds its model from the URDF with urdfdom and computes the dynamics by spatial
recursions (Featherstone); usmc builds the energies from the tree and differentiates them.  The
two agree to 1e-10 relative at 50 seeded random states for every example URDF.  The model
TOML written by ``--toml`` loads to the same M, C, G, B and Cd (1e-12).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from usmc.models.toml_model import model_from_dict
from usmc.models.urdf_model import load_model_urdf, urdf_to_toml

pin = pytest.importorskip("pinocchio")

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "urdf"
URDFS = sorted(p.name for p in EXAMPLES.glob("*.urdf"))
STATES = 50
RTOL = 1e-10


def _fixed_base_overlay(tmp_path: Path, name: str) -> str | None:
    """The balancer's own overlay rolls it on the ground; Pinocchio sees its URDF with the axle fixed."""
    if name != "balancer.urdf":
        return None
    path = tmp_path / "fixed.usmc.toml"
    path.write_text('[inputs]\nactuated = ["psi_r", "psi_l"]\n')
    return str(path)


def _pin_q(model, pmodel, q: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration: continuous joints are (cos q, sin q)."""
    out = pin.neutral(pmodel)
    for c, value in zip(model.coordinates, q):
        joint = pmodel.joints[pmodel.getJointId(c)]
        if joint.nq == 2:
            out[joint.idx_q : joint.idx_q + 2] = (np.cos(value), np.sin(value))
        else:
            out[joint.idx_q] = value
    return out


def _pin_v_index(model, pmodel) -> list[int]:
    return [pmodel.joints[pmodel.getJointId(c)].idx_v for c in model.coordinates]


def _close(a, b, what: str, rtol: float = RTOL, scale: float = 0.0) -> None:
    """|a - b| <= rtol max(|b|, scale): relative, with ``scale`` where b may vanish identically."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    err = np.linalg.norm(a - b)
    ref = max(float(np.linalg.norm(b)), scale)
    assert err <= rtol * ref, f"{what}: |difference| {err:.3g} vs |value| {ref:.3g}"


@pytest.mark.parametrize("name", URDFS)
def test_dynamics_equal_pinocchio(name, tmp_path):
    path = str(EXAMPLES / name)
    model = load_model_urdf(path, _fixed_base_overlay(tmp_path, name))
    pmodel = pin.buildModelFromUrdf(path)
    data = pmodel.createData()
    assert pmodel.nv == model.n
    idx = _pin_v_index(model, pmodel)
    f = model.dynamics.functions
    p = model.p_vector()
    rng = np.random.default_rng(17)
    for _ in range(STATES):
        q = rng.uniform(-np.pi, np.pi, model.n)
        qd = rng.uniform(-2.0, 2.0, model.n)
        u = rng.uniform(-1.0, 1.0, model.m)
        pq = _pin_q(model, pmodel, q)
        pv = np.zeros(pmodel.nv)
        pv[idx] = qd
        M_pin = pin.crba(pmodel, data, pq)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        G_pin = pin.computeGeneralizedGravity(pmodel, data, pq)
        Cqd_pin = pin.rnea(pmodel, data, pq, pv, np.zeros(pmodel.nv)) - G_pin
        M = np.array(f["M"](q=q, p=p)["M"])
        C = np.array(f["C"](q=q, q_dot=qd, p=p)["C"])
        G = np.array(f["G"](q=q, p=p)["G"]).ravel()
        B = np.array(f["B"](q=q, p=p)["B"])
        Cd = np.array(f["Cd"](q=q, p=p)["Cd"])
        _close(M, M_pin[np.ix_(idx, idx)], f"{name} M")
        # C q_dot vanishes for a fixed axle (every joint on one axis): relative to |M| |q_dot|^2 then.
        _close(C @ qd, Cqd_pin[idx], f"{name} C q_dot", scale=np.linalg.norm(M) * float(qd @ qd))
        _close(G, G_pin[idx], f"{name} G")
        tau = np.zeros(pmodel.nv)
        tau[idx] = B @ u - Cd @ qd
        qdd_pin = pin.aba(pmodel, data, pq, pv, tau)
        qdd = np.array(f["q_ddot"](q=q, q_dot=qd, u=u, p=p)["q_ddot"]).ravel()
        _close(qdd, qdd_pin[idx], f"{name} q_ddot")


def test_damping_is_the_urdf_damping():
    model = load_model_urdf(str(EXAMPLES / "arm3.urdf"))
    pmodel = pin.buildModelFromUrdf(str(EXAMPLES / "arm3.urdf"))
    Cd = np.array(model.dynamics.functions["Cd"](q=np.zeros(3), p=model.p_vector())["Cd"])
    idx = _pin_v_index(model, pmodel)
    np.testing.assert_allclose(np.diag(Cd), np.asarray(pmodel.damping)[idx], rtol=0, atol=1e-15)
    assert np.count_nonzero(Cd - np.diag(np.diag(Cd))) == 0


@pytest.mark.parametrize("name", URDFS)
def test_toml_round_trip_gives_the_same_functions(name, tmp_path):
    path = str(EXAMPLES / name)
    model = load_model_urdf(path)
    text = urdf_to_toml(path)
    again = model_from_dict(tomllib.loads(text), "round-trip.toml")
    assert again.coordinates == model.coordinates and again.inputs == model.inputs
    assert again.parameters == model.parameters and again.eliminated == model.eliminated
    assert again.defaults == model.defaults and again.input_limits == model.input_limits
    f, g = model.dynamics.functions, again.dynamics.functions
    p = model.p_vector()
    rng = np.random.default_rng(23)
    for _ in range(STATES):
        q = rng.uniform(-np.pi, np.pi, model.n)
        qd = rng.uniform(-2.0, 2.0, model.n)
        for key, args in (("M", dict(q=q, p=p)), ("C", dict(q=q, q_dot=qd, p=p)), ("G", dict(q=q, p=p))):
            scale = np.linalg.norm(np.array(f["M"](q=q, p=p)["M"])) * float(qd @ qd)
            _close(g[key](**args)[key], f[key](**args)[key], f"{name} {key}", 1e-12, scale)
        for key in ("B", "Cd"):
            np.testing.assert_allclose(np.array(g[key](q=q, p=p)[key]), np.array(f[key](q=q, p=p)[key]), atol=1e-15)
        if model.eliminated:
            _close(g["qe_dot"](q=q, q_dot=qd, p=p)["qe_dot"], f["qe_dot"](q=q, q_dot=qd, p=p)["qe_dot"], name, 1e-12)
