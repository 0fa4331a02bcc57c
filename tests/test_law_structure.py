"""Typed interfaces of the law: the controller-state layout, the gain packing, the named caps."""

import casadi as ca
import numpy as np
import pytest

from usmc.models import get_model
from usmc.synth.design import design_from_dict
from usmc.synth.law.gain_vector import Gains, pack_gains, unpack_gains
from usmc.synth.law.state import StateKind
from usmc.synth.law.underactuation import DENOMINATOR_MAX_FREE
from usmc.synth.law.usmc import build_law
from usmc.synth.pipeline import synthesize


def test_gain_packing_round_trips_numerically_and_symbolically():
    rng = np.random.default_rng(3)
    Lambda, Kd = rng.uniform(0.5, 2.0, 3), rng.normal(size=(3, 3))
    k = pack_gains(Lambda, Kd)
    assert k.shape == (12,) and np.array_equal(k[:3], Lambda) and np.array_equal(k[3:6], Kd[0])  # row-major
    g = Gains.unpack(k, 3)
    assert np.array_equal(g.Lambda, Lambda) and np.array_equal(g.Kd, Kd)
    ks = ca.SX.sym("k", 12)
    lam_s, Kd_s = unpack_gains(ks, 3)
    f = ca.Function("f", [ks], [lam_s, Kd_s])
    lam_v, Kd_v = (np.array(v) for v in f(k))
    assert np.array_equal(lam_v.ravel(), Lambda) and np.array_equal(Kd_v, Kd)
    assert np.allclose(g.sym_Kd_eigenvalues, np.linalg.eigvalsh(0.5 * (Kd + Kd.T)))


def test_state_layout_names_kinds_and_initial_values():
    law = build_law(get_model("rolling-wheel"), ["psi", "phi"], ["theta"], "integrated")
    assert [(e.kind, e.target) for e in law.state] == [(StateKind.FREE_POSITION, "theta")]
    assert law.z_names == ["qd:theta"]
    adaptive = build_law(get_model("cart-pole"), ["x"], ["theta"], "integrated", adaptive=("Mm",), gamma=(0.1,))
    assert adaptive.state.targets(StateKind.ESTIMATE) == ["Mm"]
    assert adaptive.z_names == ["qd:theta", "qd_dot:theta", "a:Mm"]
    model = adaptive.model
    x0 = np.array([0.0, 0.2, 0.0, -0.3])
    z0 = adaptive.initial_state(x0, model.p_vector())
    assert z0 == pytest.approx([0.2, -0.3, model.p_vector()[model.parameters.index("Mm")]])


def test_denominator_is_monitored_up_to_the_cap_and_synthesis_says_so_above():
    assert DENOMINATOR_MAX_FREE == 3
    three = build_law(get_model("chain-3"), ["x"], ["theta1", "theta2", "theta3"])
    assert three.underactuation.denominator is not None
    free4 = ["theta1", "theta2", "theta3", "theta4"]
    four = build_law(get_model("chain-4"), ["x"], free4)
    assert four.underactuation.denominator is None
    design = design_from_dict(
        {
            "model": "chain-4",
            "control": {"tracked": ["x"], "free": free4, "accept_unstable": True},
            "gains": {"Lambda": [1.0] * 5, "Kd": np.eye(5).tolist()},
        },
        "chain4.toml",
    )
    syn = synthesize(design)
    assert any("not monitored for singularity" in w for w in syn.warnings)
    out = syn.law.function(x=np.zeros(10), r=np.zeros(4), z=np.zeros(0), k=syn.k, p=syn.p)
    assert float(out["den"]) == 1.0  # the exported step's singular status never fires
