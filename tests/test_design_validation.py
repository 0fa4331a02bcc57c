"""Design files are validated completely at load: one line naming file and key, before any derivation."""

import copy
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import usmc.models.dynamics as dynamics
from usmc.errors import DesignError, ModelError
from usmc.models import get_model
from usmc.synth.design import (
    STEPS_MAX,
    T_END_MAX,
    DutyLaw,
    FreeReference,
    NavigationLaw,
    builtin_designs,
    design_from_dict,
    load_design,
)

EXAMPLES = sorted((Path(__file__).parent.parent / "examples" / "designs").glob("*.toml"))
CLI = [str(Path(sys.executable).parent / "usmc")]

BASE = {
    "model": "cart-pole",
    "control": {"tracked": ["x"], "free": ["theta"]},
    "gains": {"Lambda": [0.57, 4.14], "Kd": [[9.06, -15.0], [-15.0, 28.93]]},
    "reference": {"x": "-2*cos(t)"},
    "simulation": {"t_end": 10.0},
}
MATCH = {"at": {"theta": 0.0}, "Q": [1, 1, 10, 1], "R": [1]}
NAV = {
    "model": "segbot",
    "control": {"tracked": ["psi_r", "psi_l"], "free": ["theta"]},
    "gains": {"Lambda": [1.0, 1.0, 6.46], "Kd": [[2.31, 2.73, 0.0], [1.31, 3.72, 0.0], [10.0, 15.64, 21.11]]},
    "navigation": {"path": "figure8", "r": 10.0, "omega": 0.5, "k1": 1.0, "k2": 1.0},
    "actuator": {"speed": {"tau_r": "psi_r_dot", "tau_l": "psi_l_dot"}, "K_t": 0.5, "K_b": 0.5, "R_a": 10, "V_s": 12},
}


def with_(base, path, value):
    """A copy of ``base`` with the dotted key set (``value = ...`` deletes it)."""
    d = copy.deepcopy(base)
    *head, last = path.split(".")
    node = d
    for key in head:
        node = node.setdefault(key, {})
    if value is ...:
        node.pop(last, None)
    else:
        node[last] = value
    return d


@pytest.mark.parametrize("name", builtin_designs())
def test_builtin_designs_round_trip(name):
    d = load_design(name)
    again = design_from_dict(d.to_dict(), "again")
    assert again == d
    assert again.to_dict() == d.to_dict()
    assert np.array_equal(again.Kd, d.Kd) and again.model.defaults == d.model.defaults


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_designs_round_trip(path):
    d = load_design(str(path))
    assert design_from_dict(d.to_dict()) == d


def test_round_trip_is_not_vacuous():
    d = load_design("segbot-matched")
    other = design_from_dict(with_(d.to_dict(), "match.Q", [1, 1, 10, 1, 1, 6]))
    assert other != d
    assert design_from_dict(with_(d.to_dict(), "control.accept_unstable", True)) != d


def test_specs_are_typed_and_aliases_normalised():
    d = design_from_dict(with_(with_(NAV, "navigation.law", "mfile"), "actuator.duty", "eq119"), "nav.toml")
    assert d.navigation.law is NavigationLaw.LATERAL_BIAS and d.navigation.law == "lateral-bias"
    assert d.actuator.duty is DutyLaw.SCALED_BACK_EMF
    assert design_from_dict(with_(NAV, "navigation.law", "eq72")).navigation.law is NavigationLaw.LYAPUNOV
    assert d.free_reference is FreeReference.CONSTANT and d.free_reference == "constant"
    assert d.navigation.k[2] == pytest.approx(2.0)  # k3 = 2 sqrt(k2)
    assert d.accept_unstable is False and d.control.accept_unstable is False
    assert design_from_dict(with_(BASE, "control.accept_unstable", True)).accept_unstable is True
    m = design_from_dict(with_(BASE, "match", {**MATCH, "rate": 100.0, "delay": 1})).match
    assert (m.rate, m.delay, m.rho_max) == (100.0, 1, 0.99)
    assert design_from_dict(with_(BASE, "match", MATCH)).match.rate is None
    sim = design_from_dict(with_(BASE, "simulation.t_end", "4*pi")).simulation
    assert sim.t_end == pytest.approx(4 * np.pi) and sim.get("t_end") == sim.t_end  # mapping view


BAD = [
    # (change, key in the message, what the message says)
    (("model", 3), "model", "expected a string"),
    (("model", "cartpole"), "model", "unknown model"),
    (("colour", 1), "colour", "unknown key"),
    (("control", "x"), "control", "expected a table"),
    (("control", ...), "control", "missing"),
    (("control.tracked", "x"), "control.tracked", "expected a list"),
    (("control.tracked", ["y"]), "control.tracked", "model 'cart-pole' has no coordinate 'y'"),
    (("control.tracked", ["x", "theta"]), "control.tracked", "expected 1"),
    (("control.free", ["x"]), "control.free", "every coordinate once"),
    (("control.free_reference", "fixed"), "control.free_reference", "expected one of"),
    (("control.free_acceleration", 0), "control.free_acceleration", "expected one of"),
    (("control.free_value", {"x": 1.0}), "control.free_value.x", "has no free coordinate"),
    (("control.free_value", {"theta": "a"}), "control.free_value.theta", "unknown name 'a'"),
    (("control.parameters", {"Mm": -1.0}), "control.parameters.Mm", "expected a positive number"),
    (("control.parameters", {"M": 1.0}), "control.parameters.M", "has no parameter 'M'"),
    (("control.accept_unstable", "no"), "control.accept_unstable", "expected true or false"),
    (("control.accept_unstable", 1), "control.accept_unstable", "expected true or false"),
    (("control.gains", 1), "control.gains", "unknown key"),
    (("parameters", {"l": 0.0}), "parameters.l", "positive"),
    (("parameters", {"g": float("nan")}), "parameters.g", "finite|positive"),
    (("parameters", {"J": float("inf")}), "parameters.J", "not finite|too large"),
    (("parameters", {"J": "1e999"}), "parameters.J", "too large"),
    (("parameters", 5), "parameters", "expected a table"),
    (("gains", ...), "(top level)", "has no gains"),
    (("gains.Lambda", [1.0]), "gains.Lambda", "expected 2"),
    (("gains.Lambda", [1.0, 0.0]), "gains.Lambda", "entry 1 \\(theta\\) is 0 \\(expected positive"),
    (("gains.Lambda", [1.0, "x"]), "gains.Lambda[1]", "unknown name 'x'"),
    (("gains.Lambda", 1.0), "gains.Lambda", "expected a list"),
    (("gains.Kd", [[1.0, 2.0]]), "gains.Kd", "expected 2 x 2"),
    (("gains.Kd", [[1.0, 2.0], [3.0, float("inf")]]), "gains.Kd[1][1]", "not finite"),
    (("gains.Kd", [[1.0, 2.0], [3.0]]), "gains.Kd", "expected 2 x 2"),
    (("gains.kd", 1), "gains.kd", "unknown key"),
    (("reference.theta", "sin(t)"), "reference.theta", "free_reference = 'trajectory'"),
    (("reference.x", "sin(t"), "reference.x", "position 5"),
    (("reference.x", "1/0"), "reference.x", "division by zero"),
    (("reference.x", "x"), "reference.x", "unknown name 'x'"),
    (("reference.x", True), "reference.x", "expected an expression"),
    (("simulation.t_end", 0), "simulation.t_end", "positive"),
    (("simulation.t_end", -1.0), "simulation.t_end", "positive"),
    (("simulation.t_end", float("inf")), "simulation.t_end", "finite"),
    (("simulation.t_end", 1e9), "simulation.t_end", f"{T_END_MAX:g}"),
    (("simulation.t_end", "ten"), "simulation.t_end", "unknown name 'ten'"),
    (("simulation.rate", 0), "simulation.rate", "positive"),
    (("simulation.rate", -100.0), "simulation.rate", "positive"),
    (("simulation.rate", float("nan")), "simulation.rate", "finite"),
    (("simulation.rate", 1e7), "simulation.t_end", re.escape(f"at most {STEPS_MAX:g}")),
    (("simulation.window", [2.0, 1.0]), "simulation.window", "t0 < t1"),
    (("simulation.window", [0.0, 11.0]), "simulation.window[1]", "<= 10"),
    (("simulation.window", [-1.0, 1.0]), "simulation.window[0]", ">= 0"),
    (("simulation.window", [1.0]), "simulation.window", "expected 2"),
    (("simulation.initial", {"z": 1.0}), "simulation.initial.z", "has no state"),
    (("simulation.initial", {"x": "1e999-1e999"}), "simulation.initial.x", "too large"),
    (("simulation.initial", 1.0), "simulation.initial", "expected a table"),
    (("simulation.noise", {"x": -0.1}), "simulation.noise.x", ">= 0"),
    (("simulation.seed", -1), "simulation.seed", "integer"),
    (("simulation.seed", 1.5), "simulation.seed", "integer"),
    (("simulation.tend", 1.0), "simulation.tend", "unknown key"),
    (("simulation.angle_path", {"coordinate": "q"}), "simulation.angle_path.coordinate", "not a coordinate"),
    (("simulation.angle_path", {"coordinate": "theta", "amplitude": 1}), "simulation.angle_path.period", "missing"),
    (("adaptive", {"parameters": ["Mq"], "gamma": [1.0]}), "adaptive.parameters", "has no parameter 'Mq'"),
    (("adaptive", {"parameters": ["Mm"], "gamma": [0.0]}), "adaptive.gamma[0]", "positive"),
    (("adaptive", {"parameters": ["Mm"], "gamma": [1.0, 2.0]}), "adaptive.gamma", "expected 1"),
    (("adaptive", {"parameters": ["Mm"], "gamma": [1.0], "sign": "minus"}), "adaptive.sign", "expected one of"),
    (("adaptive", {"parameters": ["Mm"], "gamma": [1.0], "lower": [2.0], "upper": [1.0]}), "adaptive.upper", "lower"),
    (("baselines", {"K": [[1.0, 2.0]]}), "baselines.K", "expected 1 x 4"),
    (("baselines", {"gain": 1}), "baselines.gain", "unknown key"),
    (("navigation", {"path": "figure8"}), "navigation", "no planar position"),
]


@pytest.mark.parametrize("change,key,message", BAD, ids=[f"{c[0]}={c[1]!r}"[:60] for c, _, _ in BAD])
def test_bad_designs_name_file_and_key(change, key, message):
    with pytest.raises(DesignError, match=message) as info:
        design_from_dict(with_(BASE, *change), "bad.toml")
    text = str(info.value)
    assert text.startswith(f"bad.toml: {key}: ") and "\n" not in text


BAD_MATCH = [
    (("match.Q", [1, 1, 10]), "match.Q", "expected 4"),
    (("match.Q", [[1, 2, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]), "match.Q", "not symmetric"),
    (("match.Q", [1, -1, 1, 1]), "match.Q", "semi-definite"),
    (("match.R", [0.0]), "match.R", "positive definite"),
    (("match.R", [float("nan")]), "match.R[0]", "finite"),
    (("match.R", ...), "match", "no target"),
    (("match.K", [[1.0, 2.0]]), "match.K", "expected 1 x 4"),
    (("match.bryson", {"x_max": [1, 1, 1, 0], "u_max": [1]}), "match.bryson.x_max[3]", "positive"),
    (("match.bryson", {"x_max": [1, 1, 1, 1]}), "match.bryson.u_max", "missing"),
    (("match.at", {"q": 0.0}), "match.at.q", "has no state or input"),
    (("match.columns", ["x", "v"]), "match.columns", "has no state 'v'"),
    (("match.accept_best_fit", "no"), "match.accept_best_fit", "expected true or false"),
    (("match.starts", 0), "match.starts", "integer 1 <= n"),
    (("match.starts", 2.5), "match.starts", "expected an integer"),
    (("match.rate", 0.0), "match.rate", "positive"),
    (("match.delay", 2), "match.delay", "0 <= n <= 1"),
    (("match.rho_max", 1.5), "match.rho_max", "<= 1"),
    (("match.rho_max", 0.0), "match.rho_max", "positive"),
    (("match.weights", 1), "match.weights", "unknown key"),
]


@pytest.mark.parametrize("change,key,message", BAD_MATCH, ids=[f"{c[0]}={c[1]!r}"[:60] for c, _, _ in BAD_MATCH])
def test_bad_match_tables(change, key, message):
    base = with_(BASE, "match", MATCH)
    with pytest.raises(DesignError, match=message) as info:
        design_from_dict(with_(base, *change), "bad.toml")
    assert str(info.value).startswith(f"bad.toml: {key}: ")


BAD_NAV = [
    (("navigation.path", "square"), "navigation.path", "expected one of"),
    (("navigation.k1", 0.0), "navigation.k1", "positive"),
    (("navigation.k4", -1.0), "navigation.k4", ">= 0"),
    (("navigation.r", "big"), "navigation.r", "unknown name"),
    (("navigation.law", "eq73"), "navigation.law", "expected one of"),
    (("navigation.acceleration", "fast"), "navigation.acceleration", "expected one of"),
    (("navigation.enabled", "yes"), "navigation.enabled", "true or false"),
    (("navigation.heading", "psi"), "navigation.heading", "not a coordinate or definition"),
    (("navigation.x", "t"), "navigation.x", 'path is not "expr"'),
    (("navigation.path", "expr"), "navigation.x", "missing"),
    (("navigation.speed", 1.0), "navigation.speed", "unknown key"),
    (("actuator.type", "stepper"), "actuator.type", "expected one of"),
    (("actuator.duty", "eq120"), "actuator.duty", "expected one of"),
    (("actuator.speed", {"tau_r": "psi_r_dot"}), "actuator.speed.tau_l", "missing"),
    (("actuator.speed.tau_x", "0"), "actuator.speed.tau_x", "has no input"),
    (("actuator.speed.tau_r", "omega"), "actuator.speed.tau_r", "unknown name 'omega'"),
    (("actuator.K_t", ...), "actuator", "needs K_t"),
    (("actuator.R_a", -1.0), "actuator.R_a", "positive"),
]


@pytest.mark.parametrize("change,key,message", BAD_NAV, ids=[f"{c[0]}={c[1]!r}"[:60] for c, _, _ in BAD_NAV])
def test_bad_navigation_and_actuator_tables(change, key, message):
    with pytest.raises(DesignError, match=message) as info:
        design_from_dict(with_(NAV, *change), "bad.toml")
    assert str(info.value).startswith(f"bad.toml: {key}: ")


@pytest.mark.parametrize(
    "content,message",
    [
        (b"model = \xff\xfe", "not UTF-8"),
        (b'model = "cart-pole"\n[control\n', "TOML syntax error"),
        (b'model = "cart-pole"\ncontrol = 5\n', "control: is a number"),
    ],
)
def test_bad_files(tmp_path, content, message):
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    with pytest.raises(DesignError, match=message):
        load_design(str(path))


MODEL_TOML = """name = "pendulum"
coordinates = ["q"]
[parameters]
m = 1.0
l = 1.0
g = 9.81
positive = ["m", "l", "g"]
[energy]
kinetic = "0.5*m*l^2*q_dot^2"
potential = "-m*g*l*cos(q)"
[inputs]
names = ["u"]
map = [["1"]]
"""


@pytest.mark.parametrize(
    "old,new,message",
    [
        ("g = 9.81\n", 'g = 9.81\nunits = "SI"\n', "parameters.units: must be a number"),
        ('coordinates = ["q"]', 'coordinates = ["q"]\nunits = "SI"', "units: must be a table"),
        ('coordinates = ["q"]', 'coordinates = ["q"]\ndescription = 3', "description: must be a string"),
        ('positive = ["m", "l", "g"]', 'positive = ["m", "k"]', "parameters.positive: 'k' is not a parameter"),
        ("l = 1.0", "l = -1.0", "parameters.l: is -1.0 .expected a positive number"),
        ("g = 9.81", "g = inf", "parameters.g: is inf .expected a finite number"),
        ("[inputs]", "[inputs]\nmatrix = 1", "inputs.matrix: unknown key"),
        ("[energy]", '[units]\nk = "m"\n[energy]', "units.k: is not a parameter, coordinate or input"),
        ('kinetic = "0.5*m*l^2*q_dot^2"', 'kinetic = "0.5*m*l^2*q_dot^2/0"', "kinetic: .*division by zero"),
    ],
)
def test_bad_model_files(tmp_path, old, new, message):
    assert old in MODEL_TOML
    path = tmp_path / "model.toml"
    path.write_text(MODEL_TOML.replace(old, new))
    with pytest.raises(ModelError, match=message):
        get_model(str(path))


def test_units_of_coordinates_and_inputs(tmp_path):
    """[units] may name a coordinate and an input; unnamed ones follow the naming rule (q: rad)."""
    from usmc.models.units import units_of

    path = tmp_path / "model.toml"
    path.write_text(MODEL_TOML.replace("[energy]", '[units]\nu = "N"\nm = "kg"\n[energy]'))
    assert units_of(get_model(str(path))) == {"q": "rad", "q_dot": "rad/s", "u": "N"}
    path.write_text(MODEL_TOML.replace("[energy]", '[units]\nq = "m"\n[energy]'))
    assert units_of(get_model(str(path))) == {"q": "m", "q_dot": "m/s", "u": "N"}  # u acts on a length only


def test_model_file_not_utf8(tmp_path):
    path = tmp_path / "model.toml"
    path.write_bytes(MODEL_TOML.encode("utf-16"))
    with pytest.raises(ModelError, match="not UTF-8"):
        get_model(str(path))


def test_positive_parameters_are_checked_on_overrides(tmp_path):
    path = tmp_path / "model.toml"
    path.write_text(MODEL_TOML)
    m = get_model(str(path))
    assert m.positive == ("m", "l", "g")
    assert m.with_parameters({"l": 2.0}).defaults["l"] == 2.0
    with pytest.raises(ModelError, match="'l' .* is -2.0 .expected a positive number"):
        m.with_parameters({"l": -2.0})
    with pytest.raises(ModelError, match="'g' .*expected a positive"):
        get_model("cart-pole").with_parameters({"g": 0.0})
    assert get_model("segbot-hw").with_parameters({"b_w": 0.0}).defaults["b_w"] == 0.0  # damping may be 0


def test_every_error_is_raised_before_derivation(tmp_path, monkeypatch):
    """A counter on the derivation: no bad design derives its model; a good one does."""
    model = tmp_path / "pendulum.toml"
    model.write_text(MODEL_TOML)
    calls = []
    real = dynamics.derive
    monkeypatch.setattr(dynamics, "derive", lambda *a, **k: calls.append(1) or real(*a, **k))
    good = {
        "model": "pendulum.toml",
        "control": {"tracked": ["q"], "free": []},
        "gains": {"Lambda": [1.0], "Kd": [[2.0]]},
        "reference": {"q": "sin(t)"},
    }
    bad = [
        ("gains.Kd", [[float("nan")]]),
        ("gains.Lambda", [-1.0]),
        ("reference.q", "sin(x)"),
        ("reference.p", "1"),
        ("parameters", {"m": -1.0}),
        ("control.parameters", {"k": 1.0}),
        ("control.tracked", ["r"]),
        ("simulation.t_end", 1e12),
        ("simulation.initial", {"p": 1.0}),
        ("match", {"Q": [1, 1], "R": [0]}),
        ("match", {"K": [[1, 2]], "columns": ["w"]}),
        ("actuator", {"speed": {"u": "q_dot"}}),
        ("navigation", {"path": "circle"}),
        ("adaptive", {"parameters": ["mass"], "gamma": [1]}),
        ("baselines", {"K": [[1.0]]}),
    ]
    for key, value in bad:
        with pytest.raises(DesignError, match=str(tmp_path)):
            design_from_dict(with_(good, key, value), str(tmp_path / "d.toml"), tmp_path)
    assert calls == []
    d = design_from_dict(good, str(tmp_path / "d.toml"), tmp_path)
    assert len(calls) == 1 and d.model.name == "pendulum"


@pytest.mark.parametrize(
    "text,key",
    [
        ('[control]\ntracked = ["x"]\nfree = ["theta"]\naccept_unstable = "no"\n', "control.accept_unstable"),
        ('[control]\ntracked = ["x"]\nfree = ["theta"]\n[simulation]\nrate = 0\n', "simulation.rate"),
        ('[control]\ntracked = ["x"]\nfree = ["theta"]\n[simulation]\nt_end = 1e9\n', "simulation.t_end"),
    ],
)
def test_cli_exit_2_one_line_nothing_written(tmp_path, text, key):
    gains = "[gains]\nLambda = [0.57, 4.14]\nKd = [[9.06, -15.0], [-15.0, 28.93]]\n"
    path = tmp_path / "bad.toml"
    path.write_text('model = "cart-pole"\n' + text + gains)
    out = tmp_path / "out"
    res = subprocess.run([*CLI, "synthesize", str(path), "--out", str(out)], capture_output=True, text=True)
    assert res.returncode == 2, res.stderr
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert any(f"{path}: {key}: " in line for line in lines), res.stderr
    assert len([line for line in lines if "error" in line]) == 1
    assert not out.exists()
