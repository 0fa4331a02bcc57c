"""``[inputs] limits`` of a model file: peak inputs beyond them are flagged by the simulation."""

from pathlib import Path

import pytest

from usmc.errors import ModelError
from usmc.models.toml_model import load_model_toml
from usmc.synth.design import load_design
from usmc.synth.run import simulate

ROOT = Path(__file__).resolve().parents[1]


def _with_limits(tmp_path, limits: str) -> Path:
    text = (ROOT / "examples/models/cart-pole.toml").read_text()
    text = text.replace('map = [["1"], ["0"]]', f'map = [["1"], ["0"]]\nlimits = {limits}')
    (tmp_path / "models").mkdir()
    (tmp_path / "models/cart-pole.toml").write_text(text)
    (tmp_path / "designs").mkdir()
    design = (ROOT / "examples/designs/cart-pole-explicit.toml").read_text()
    (tmp_path / "designs/d.toml").write_text(design)
    return tmp_path / "designs/d.toml"


def test_peak_beyond_the_model_limit_is_flagged(tmp_path):
    path = _with_limits(tmp_path, "[5.0]")
    design = load_design(str(path))
    assert design.model.input_limits == {"F": 5.0}
    res = simulate(design, "usmc", t_end=1.0)
    peak = res.metrics["peak_input"]["F"]
    assert peak > 5.0  # x_d = -2 cos t from rest at x = -2 asks for more than 5 N at once
    assert res.metrics["input_limits"] == {"F": 5.0}
    assert "exceeds the limit 5" in res.metrics["inputs_over_limit"]["F"]


def test_a_limit_above_the_peak_is_not_flagged(tmp_path):
    res = simulate(load_design(str(_with_limits(tmp_path, "[1e6]"))), "usmc", t_end=1.0)
    assert "inputs_over_limit" not in res.metrics


@pytest.mark.parametrize(
    "limits, where", [("[0.0]", r"inputs.limits\[0\]"), ("[1, 2]", "inputs.limits"), ('["a"]', r"inputs.limits\[0\]")]
)
def test_bad_limits_name_the_key(tmp_path, limits, where):
    path = _with_limits(tmp_path, limits)
    with pytest.raises(ModelError, match=where):
        load_model_toml(path.parent.parent / "models/cart-pole.toml")


def test_a_dc_motor_is_limited_to_its_stall_torque():
    """DC motors deliver K_t V_s / R_a at stall: Table 11 (K_t = 0.594 N m/A, R_a = 12.36 ohm) and
    V_s = 12.08 V give 0.58054 N m; a peak beyond it (the motor braking against its own
    back-EMF) is flagged, one below it is not."""
    design = load_design(str(ROOT / "examples/designs/segbot-hw-sampled.toml"))
    stall = 0.594 * 12.08 / 12.36
    res = simulate(design, "usmc", t_end=0.5)
    assert res.metrics["input_limits"] == pytest.approx({"tau_r": stall, "tau_l": stall}, rel=1e-12)
    over = {u for u, v in res.metrics["peak_input"].items() if v > stall}
    assert over and set(res.metrics["inputs_over_limit"]) == over
