"""Controllability audit: linear staircase rank and the Lie-bracket accessibility rank.

Thesis eq 78-85 (rolling wheel, lines ~905-990), the classic driftless unicycle, and the
numerical properties the audit promises (Hall basis, scale invariance, no double counting).
"""

import json

import casadi as ca
import numpy as np
import pytest

from usmc.errors import InputError
from usmc.models import get_model
from usmc.models.accessibility import (
    ControlAffine,
    _Brackets,
    audit,
    audit_system,
    hall_words,
    lie_bracket,
    numerical_rank,
)
from usmc.models.chain import cart_pendulum_chain
from usmc.models.linearise import linearize

STEADY = {"psi_dot": 2.0}  # thesis eq 79/84: all zero except a constant rolling rate
THESIS_85 = ["g1", "g2", "[f,g1]", "[f,g2]", "[f,[f,g2]]", "[g1,[f,g2]]"]


@pytest.fixture(scope="module")
def wheel():
    return get_model("rolling-wheel")


def _unicycle(extra=None):
    X, Y, phi = ca.SX.sym("X"), ca.SX.sym("Y"), ca.SX.sym("phi")
    g = [[ca.cos(phi), ca.sin(phi), 0], [0, 0, 1]]
    if extra is not None:
        g.append(extra(phi))
    return ControlAffine.from_expressions(ca.vertcat(X, Y, phi), g, name="unicycle")


# --------------------------------------------------------------------------- Hall basis
@pytest.mark.parametrize("letters, counts", [(3, [3, 3, 8, 18]), (2, [2, 1, 2, 3, 6])])
def test_hall_basis_has_witt_dimensions(letters, counts):
    alphabet = ["f"] + [f"g{i}" for i in range(1, letters)]
    words = list(hall_words(alphabet, len(counts)))
    assert [sum(w.degree == d for w in words) for d in range(1, len(counts) + 1)] == counts
    assert len({w.name for w in words}) == len(words)


def test_hall_basis_breadth_first_names():
    names = [w.name for w in hall_words(["f", "g1", "g2"], 3)]
    assert names[:6] == ["f", "g1", "g2", "[f,g1]", "[f,g2]", "[g1,g2]"]
    # the thesis's words (eq 85) are Hall words as written, not only up to sign
    assert {"[f,[f,g2]]", "[g1,[f,g2]]"} <= set(names)
    assert "[f,f]" not in names and "[g2,g1]" not in names  # antisymmetry
    assert "[g1,[f,g1]]" in names and "[f,[g1,g1]]" not in names


def test_lie_bracket_definition():
    x = ca.SX.sym("x", 2)
    a = ca.vertcat(x[1], 0)
    b = ca.vertcat(0, x[0] ** 2)
    # [a, b] = (db/dx) a - (da/dx) b = (0, 2 x0 x1) - (x0^2, 0)
    val = ca.Function("v", [x], [lie_bracket(a, b, x)])([3.0, 5.0])
    assert np.allclose(np.array(val).ravel(), [-9.0, 30.0], rtol=0, atol=1e-14)


# --------------------------------------------------------------------------- rolling wheel
def test_rolling_wheel_at_rest(wheel):
    # thesis after eq 78: "the controllability matrix ... has a rank of only 4"
    res = audit(wheel, {}, depth=3)
    assert res.linear_rank == 4
    modes = res.uncontrollable_modes
    assert [m["eigenvalue"] for m in modes] == [0.0] and modes[0]["multiplicity"] == 2
    # the heading: a 2 x 2 Jordan block (phi, phi_dot) with the single PBH vector w = e_phi_dot
    assert set(modes[0]["left_eigenvector"]) == {"phi_dot"}
    # thesis after eq 85: full rank needs psi_dot != 0 -- reproduced for brackets of depth <= 3 ...
    assert res.accessibility_rank == 5
    assert res.brackets == ["g1", "g2", "[f,g1]", "[f,g2]", "[g1,[f,g2]]"]
    assert res.generic_rank == 6  # ... nearby (psi_dot != 0) the rank is full
    assert "LARC not met" in res.verdict


def test_rolling_wheel_at_rest_depth_4_is_stlc(wheel):
    # Not in the thesis: one more letter, [g1,[f,[f,g2]]], completes the rank at rest, and the
    # only bad brackets up to degree 4 ([g1,[f,g1]], [g2,[f,g2]]) vanish there, so Sussmann's
    # sufficient condition proves small-time local controllability of the upright wheel at rest.
    res = audit(wheel, {}, depth=4)
    assert res.accessibility_rank == 6
    assert res.brackets[-1] == "[g1,[f,[f,g2]]]"
    assert "small-time locally controllable (Sussmann" in res.verdict


def test_rolling_wheel_steady_rolling(wheel):
    res = audit(wheel, STEADY, depth=3)
    assert res.linear_rank == 5  # thesis after eq 79: "increases in rank to 5"
    assert res.accessibility_rank == 6  # thesis eq 85: full rank
    assert res.brackets == THESIS_85  # the thesis's very columns, found greedily
    assert all(b.count("f") + b.count("g") <= 3 for b in res.brackets)
    assert res.generic_rank == 6
    # thesis after eq 85 concludes STLC; full rank only gives local accessibility, and since
    # x0 is not an equilibrium for any input (psi_dot = 2 moves psi), STLC fails for bounded inputs.
    assert res.verdict.startswith("locally accessible (LARC)")
    assert "NOT small-time locally controllable" in res.verdict


def test_rolling_wheel_linearisation_agrees_with_linearise(wheel):
    system = ControlAffine.from_model(wheel)
    A, B = system.linearize(system.state_vector(STEADY))
    lin = linearize(wheel, STEADY)
    assert np.allclose(A, lin.A, rtol=1e-12, atol=1e-12)
    assert np.allclose(B, lin.B, rtol=1e-12, atol=1e-12)


def test_rolling_wheel_fields_against_thesis_eq_84_85(wheel):
    # Eq 84 prints g1 = (0, 0, 0, 2/3, 0, -4 theta), g2 = (0, 0, 0, 0, 4/5, 0): these are the
    # values for m R^2 = 1 (here m = 4, R = 0.5), not Table 5's m R^2 = 1.25.  By hand from the
    # model's M (M11 = 3/2 mR^2, M13 = 3/2 mR^2 sin(theta), M22 = 5/4 mR^2,
    # M33 = 3/2 mR^2 - 5/4 mR^2 cos(theta)^2): g1 = M^-1 e1 has phi_ddot entry
    # -4 sin(theta) / (mR^2 cos(theta)^2), i.e. -4 theta to first order, and psi_ddot entry
    # 2/(3 mR^2) at theta = 0; g2 = M^-1 e2 has theta_ddot entry 4/(5 mR^2).
    system = ControlAffine.from_model(wheel, parameters={"m": 4.0})
    theta = 0.3
    g1 = system.evaluate(system.vector_field("g1"), {"psi_dot": 2.0, "theta": theta}).ravel()
    assert g1[5] == pytest.approx(-4 * np.sin(theta) / np.cos(theta) ** 2, rel=1e-12)
    x0 = system.state_vector(STEADY)
    value = {w: system.evaluate(system.vector_field(w), x0).ravel() for w in THESIS_85 + ["f"]}
    g, R, psid = 9.81, 0.5, 2.0
    tol = dict(rel=1e-12, abs=1e-12)
    assert value["g1"] == pytest.approx([0, 0, 0, 2 / 3, 0, 0], **tol)
    assert value["g2"] == pytest.approx([0, 0, 0, 0, 4 / 5, 0], **tol)
    assert value["f"] == pytest.approx([psid, 0, 0, 0, 0, 0], **tol)
    # eq 85 columns at theta = theta_dot = phi_dot = 0
    assert value["[f,g1]"] == pytest.approx([-2 / 3, 0, 0, 0, 0, 0], **tol)
    assert value["[f,g2]"] == pytest.approx([0, -4 / 5, 0, 0, 0, 8 / 5 * psid], **tol)
    assert value["[f,[f,g2]]"] == pytest.approx(
        [0, 0, -8 / 5 * psid, 0, -16 / 25 * (-g + 3 * psid**2 * R) / R, 0], **tol
    )
    # Eq 85 prints -16/5 for the phi_ddot entry of [g1,[f,g2]]; from eq 84's own fields it is
    # (d[f,g2]/dx) g1 - (dg1/dx) [f,g2] = 8/5 * 2/3 - (-4)(-4/5) = -32/15 (the thesis dropped the
    # first term).  The rank is unaffected: it is the column's only non-zero entry.
    assert value["[g1,[f,g2]]"] == pytest.approx([0, 0, 0, 0, 0, -32 / 15], **tol)


def test_rolling_wheel_full_state_steady_rolling(wheel):
    # With the contact point (X, Y) in the state (8 states): the straight, upright steady roll is
    # a degenerate point.  Every bracket up to depth 6 (checked off-line: 7 at depth 6, 16 s)
    # leaves out one direction, annihilated by R dpsi - dX: along the heading the contact point
    # and the wheel angle move together to first order in phi (X_dot - R psi_dot = R psi_dot
    # (cos(phi) - 1)).  Nearby (theta != 0) the rank is 8: the contact point is accessible, as
    # known for the rolling disk, but the rank at this point needs deeper brackets.
    res3 = audit(wheel, STEADY, depth=3, full=True)
    assert res3.state == ["psi", "theta", "phi", "X", "Y", "psi_dot", "theta_dot", "phi_dot"]
    assert res3.linear_rank == 6
    assert (res3.accessibility_rank, res3.generic_rank) == (6, 7)
    assert res3.brackets == THESIS_85
    res5 = audit(wheel, STEADY, depth=5, full=True)
    assert (res5.accessibility_rank, res5.generic_rank) == (7, 8)
    assert res5.brackets == THESIS_85 + ["[f,[f,[f,g2]]]"]
    assert "LARC not met" in res5.verdict
    system = ControlAffine.from_model(wheel, full=True)
    x0 = system.state_vector(STEADY)
    cols = np.column_stack([system.evaluate(system.vector_field(w), x0).ravel() for w in res5.brackets])
    covector = np.zeros(8)
    covector[0], covector[3] = 0.5, -1.0  # R dpsi - dX, R = 0.5
    assert np.max(np.abs(covector @ cols)) < 1e-12 * np.max(np.abs(cols))
    tilted = audit(wheel, {"psi_dot": 2.0, "theta": 0.2}, depth=5, full=True)
    assert tilted.accessibility_rank == 8


def test_full_state_is_the_same_for_holonomic_models():
    model = get_model("cart-pole")
    a, b = ControlAffine.from_model(model), ControlAffine.from_model(model, full=True)
    assert a.names == b.names and ca.is_equal(a.f, b.f, 50)


# --------------------------------------------------------------------------- balancing robots
@pytest.mark.parametrize("name, n", [("cart-pole", 4), ("segbot", 6)])
def test_balancing_robots_at_rest(name, n):
    # single (cart-pole) or common-mode (segbot) input: ad_f^k g is needed to k = 3, depth 4
    res = audit(get_model(name), {}, depth=4)
    assert res.linear_rank == n and res.uncontrollable_modes == []
    assert res.accessibility_rank == n and res.generic_rank == n
    assert res.verdict.startswith("small-time locally controllable (controllable linearisation")
    assert res.brackets[-1] == "[f,[f,[f,g1]]]"
    shallow = audit(get_model(name), {}, depth=3)
    assert shallow.accessibility_rank == n - 1  # depth 3 is one letter short


@pytest.mark.parametrize("n", [6, 10])
def test_pendulum_chain_staircase_rank_where_ctrb_fails(n):
    import control

    model = cart_pendulum_chain(n)
    res = audit(model, {}, depth=2)
    assert res.linear_rank == 2 * (n + 1)
    assert res.verdict.startswith("small-time locally controllable (controllable linearisation")
    lin = linearize(model)
    # the reason for the staircase: rank(ctrb) loses directions to the columns' scale spread
    assert np.linalg.matrix_rank(control.ctrb(lin.A, lin.B)) < 2 * (n + 1)


# --------------------------------------------------------------------------- driftless systems
def test_unicycle_is_stlc_by_chow():
    res = audit_system(_unicycle(), [0.0, 0.0, 0.0], depth=3)
    assert res.linear_rank == 2  # A = 0: only the span of B
    assert res.accessibility_rank == 3 and res.generic_rank == 3
    assert res.brackets == ["g1", "g2", "[g1,g2]"]
    assert "small-time locally controllable (Chow-Rashevskii)" in res.verdict
    assert res.state == ["X", "Y", "phi"]


def test_dependent_brackets_are_not_counted_twice():
    # g3 = 2 g1 + g2: three inputs, still rank 3, and g3 (and its brackets) are not listed
    res = audit_system(_unicycle(lambda phi: [2 * ca.cos(phi), 2 * ca.sin(phi), 1]), [0.0, 0.0, 0.7])
    assert res.accessibility_rank == 3
    assert res.brackets == ["g1", "g2", "[g1,g2]"]
    # g2 = 2 g1 exactly, with drift: the pair counts once
    x = ca.SX.sym("x", 2)
    system = ControlAffine.from_expressions(x, [[0, 1], [0, 2]], f=ca.vertcat(x[1], 0))
    res = audit_system(system, [0.0, 0.0])
    assert res.brackets == ["g1", "[f,g1]"] and res.accessibility_rank == 2


def test_rounding_residue_of_a_zero_bracket_is_zero(wheel):
    # [g2,[f,g2]] of the rolling wheel vanishes identically but evaluates to ~1e-17 at generic
    # states (the symbolic solve leaves rounding in off-diagonal entries of M^-1)
    system = ControlAffine.from_model(wheel)
    x = np.random.default_rng(0).normal(0, 0.3, 6)
    raw = system.evaluate(system.vector_field("[g2,[f,g2]]"), x)
    assert 0 < np.max(np.abs(raw)) < 1e-15
    table = _Brackets(system, system.f, 3)
    assert table.complete(3)  # every word of up to 3 letters, one Function per degree
    index = [w.name for w in table.words].index("[g2,[f,g2]]")
    assert table.value(index, x) is None
    assert table.value([w.name for w in table.words].index("[g1,[f,g2]]"), x) is not None


# --------------------------------------------------------------------------- scale invariance
def test_rank_is_column_scale_invariant():
    cols = np.array([[1.0, 1e-9], [0.0, 1e-9], [0.0, 0.0]])
    assert numerical_rank(cols) == 2
    assert numerical_rank(cols * [1e6, 1e-6]) == 2
    assert numerical_rank(np.column_stack([cols, 2e12 * cols[:, 0] - 1e3 * cols[:, 1]])) == 2


@pytest.mark.parametrize("full", [False, True])
def test_wheel_ranks_survive_unit_changes(wheel, full):
    # kg -> g (masses x 1000) and m -> mm (lengths and g x 1000): the same physics, rank unchanged
    base = audit(wheel, STEADY, depth=3, full=full)
    for scale in ({"m": 5e3}, {"m": 5e3, "R": 500.0, "g": 9810.0}):
        res = audit(wheel, STEADY, depth=3, full=full, parameters=scale)
        assert (res.linear_rank, res.accessibility_rank, res.generic_rank) == (
            base.linear_rank,
            base.accessibility_rank,
            base.generic_rank,
        )
        assert res.brackets == base.brackets


def test_cart_pole_ranks_survive_unit_changes():
    model = get_model("cart-pole")
    d = model.defaults
    base = audit(model, {}, depth=4)
    grams = {"Mm": d["Mm"] * 1e3, "m_p": d["m_p"] * 1e3, "J": d["J"] * 1e3}
    millimetres = {**grams, "l": d["l"] * 1e3, "g": d["g"] * 1e3, "J": d["J"] * 1e9}
    for scale in (grams, millimetres):
        res = audit(model, {}, depth=4, parameters=scale)
        assert (res.linear_rank, res.accessibility_rank, res.generic_rank) == (4, 4, 4)
        assert res.brackets == base.brackets


# --------------------------------------------------------------------------- API
def test_to_dict_keys_and_json(wheel):
    data = audit(wheel, STEADY).to_dict()
    required = {
        "state",
        "linear_rank",
        "uncontrollable_modes",
        "accessibility_rank",
        "brackets",
        "generic_rank",
        "depth",
        "verdict",
    }
    assert (
        required <= set(data) <= required | {"model", "n_states", "tolerance", "rank_by_depth", "stopped", "pbh_modes"}
    )
    assert json.loads(json.dumps(data)) == data
    assert data["uncontrollable_modes"][0]["eigenvalue"] == 0.0


def test_full_state_operating_point_names_eliminated_coordinates(wheel):
    res = audit(wheel, {"psi_dot": 2.0, "X": 3.0, "Y": -1.0}, depth=3, full=True)
    assert res.accessibility_rank == 6  # X, Y are cyclic: the point's position does not matter
    with pytest.raises(InputError, match="no state or input 'X'"):
        audit(wheel, {"X": 1.0})


def test_user_errors(wheel):
    with pytest.raises(InputError, match="depth"):
        audit(wheel, {}, depth=0)
    with pytest.raises(InputError, match="no state 'Z'"):
        audit_system(_unicycle(), {"Z": 1.0})
    with pytest.raises(InputError, match="expected"):
        _unicycle().vector_field("[g1,g3]")


# --------------------------------------------------------------------------- PBH test of every mode


def test_pbh_modes_of_a_system_with_one_uncontrollable_mode():
    """A = diag(-1, -2, 3), B = e1 + e3: the mode -2 has no input (its PBH rank drops), the others
    keep rank 3 with sigma_min([A - lambda I, B]) as numpy's SVD gives it."""
    from usmc.models.controllability import pbh_modes

    A = np.diag([-1.0, -2.0, 3.0])
    B = np.array([[1.0], [0.0], [1.0]])
    modes = pbh_modes(A, B)
    assert [m["eigenvalue"] for m in modes] == [-2.0, -1.0, 3.0]
    assert [m["controllable"] for m in modes] == [False, True, True]
    norm = np.linalg.norm(np.hstack([A, B]), 2)
    for m in modes[1:]:
        lam = m["eigenvalue"]
        expected = np.linalg.svd(np.hstack([A - lam * np.eye(3), B]), compute_uv=False)[-1] / norm
        assert m["sigma_min_relative"] == pytest.approx(expected, rel=1e-12)
        assert m["multiplicity"] == 1
    assert modes[0]["sigma_min_relative"] == 0.0


def test_audit_shows_the_pbh_test_of_every_mode_human_and_json():
    from typer.testing import CliRunner

    from usmc.cli import app

    runner = CliRunner()
    result = runner.invoke(app, ["audit", "cart-pole", "--json"])
    assert result.exit_code == 0, result.stderr
    modes = json.loads(result.stdout)["pbh_modes"]
    # Upright cart-pole: eigenvalues 0 (twice) and +-sqrt(m_p g (l/2) Mm / (J Mm - (m_p l/2)^2)).
    m = get_model("cart-pole")
    v = m.defaults
    a = v["m_p"] * v["l"] / 2
    w = np.sqrt(a * v["g"] * v["Mm"] / (v["J"] * v["Mm"] - a**2))
    assert [mode["eigenvalue"] for mode in modes] == pytest.approx([-w, 0.0, w], abs=1e-9)
    assert [mode["multiplicity"] for mode in modes] == [1, 2, 1]
    assert all(mode["controllable"] for mode in modes)
    human = runner.invoke(app, ["audit", "rolling-wheel", "--at", "psi_dot=2", "--depth", "3"])
    assert human.exit_code == 0, human.stderr
    assert "PBH test of each mode" in human.stdout
    row = next(line for line in human.stdout.splitlines() if line.startswith("0 "))
    assert row.split()[:3] == ["0", "4", "NO"]  # the heading's mode is lost in the linearisation
