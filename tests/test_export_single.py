"""Single-precision export and the actuator maps, against the double step and independent maps.

Tolerance of the single-precision step (docs/export.md).  An IEEE single operation rounds with
relative error at most eps = 2^-24.  Rounding the inputs moves u by at most
eps * S, S = sum_j |du/dv_j| |v_j| over every input entry v (t, x, qe, z, p; the Jacobian of
the double step, by CasADi); each of the step's N instructions adds an error of at most eps
times the magnitude it carries, and these errors add up like a random walk.  The stated
tolerance is

    |u_single - u_double| <= 4 sqrt(N) eps (S + |u_double|) + 1e-30,

tested at 1,000 seeded states per design.  A PWM count rounds the duty: it may differ by one
count where counts * D lies within the duty's tolerance of a half-integer, and equals the
double count everywhere else.
"""

from __future__ import annotations

import math
import shutil
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from usmc.synth.design.actuator import Actuator
from usmc.synth.design.loader import load_design
from usmc.synth.export import hardware_step, render_all
from usmc.synth.export.inloop import SingleStep, precision_comparison
from usmc.synth.export.precision import EPS_SINGLE
from usmc.synth.law.controller import step_function
from usmc.synth.pipeline import synthesize
from usmc.writing import write_folder

pytestmark = [pytest.mark.compiler, pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")]

FURUTA = str(Path(__file__).parent / "data" / "furuta-pwm.toml")
DESIGNS = ["segbot-hw-figure8-sampled", FURUTA]
N_STATES = 1000


class Case:
    """A synthesised design, its double hardware step, its single-precision C and Python."""

    def __init__(self, name: str, folder: Path):
        self.design = load_design(name)
        self.syn = synthesize(self.design)
        self.dt = 1.0 / float(self.syn.rate)
        self.step = hardware_step(self.design, step_function(self.syn, self.dt))
        files = render_all(self.syn, precision="single")
        write_folder(folder, files)
        self.folder = folder
        m = self.design.model
        self.sizes = (2 * m.n, len(m.eliminated), self.step.size1_in(3), len(m.parameters), m.m)
        self.pwm = self.design.actuator is not None and str(self.design.actuator.type) == "pwm"
        self.single = SingleStep(files, self.sizes)
        sys.path.insert(0, str(folder))
        try:
            import importlib.util

            spec = importlib.util.spec_from_file_location(f"controller_single_{folder.name}", folder / "controller.py")
            assert spec is not None and spec.loader is not None
            self.python = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(self.python)
        finally:
            sys.path.pop(0)

    def states(self, n: int, seed: int = 7):
        """n seeded states about the operating point (spread 0.2 in q, 1 in q_dot), t in one run."""
        rng = np.random.default_rng(seed)
        nx, nqe, nz, _, _ = self.sizes
        x0 = np.asarray(self.syn.x0, float)
        spread = np.r_[np.full(nx // 2, 0.2), np.full(nx // 2, 1.0)]
        X = x0 + rng.normal(0.0, 1.0, (n, nx)) * spread
        QE = rng.normal(0.0, 1.0, (n, nqe))
        Z = rng.normal(0.0, 0.1, (n, nz))
        t = rng.uniform(0.0, 20.0, n)
        return t, X, QE, Z

    def tolerance(self, t, x, qe, z) -> tuple[np.ndarray, np.ndarray]:
        """(u_double, the stated tolerance) at one state (module docstring)."""
        args = [ca.DM(v) for v in (t, x, qe, z, self.syn.p)]
        u = self.step(*args)[0]
        sym = [ca.SX.sym(nm, self.step.size1_in(i)) for i, nm in enumerate(self.step.name_in())]
        if not hasattr(self, "_jac"):
            out = self.step(*sym)[0]
            self._jac = ca.Function("J", sym, [ca.jacobian(out, ca.vertcat(*sym))])
        J = np.array(self._jac(*args))
        v = np.abs(np.concatenate([np.atleast_1d(np.asarray(a, float).ravel()) for a in (t, x, qe, z, self.syn.p)]))
        S = np.abs(J) @ v
        ud = np.array(u).ravel()
        N = self.step.n_instructions()
        return ud, 4.0 * math.sqrt(N) * EPS_SINGLE * (S + np.abs(ud)) + 1e-30


@pytest.fixture(scope="module")
def cases(tmp_path_factory) -> dict[str, Case]:
    return {name: Case(name, tmp_path_factory.mktemp("single")) for name in DESIGNS}


@pytest.mark.slow
@pytest.mark.parametrize("name", DESIGNS)
def test_single_step_equals_double_within_the_stated_tolerance(cases, name):
    case = cases[name]
    pwm = case.pwm
    t, X, QE, Z = case.states(N_STATES)
    count_steps = 0
    for k in range(N_STATES):
        us, _, status = case.single(t[k], X[k], QE[k], Z[k], case.syn.p)
        ud, tol = case.tolerance(t[k], X[k], QE[k], Z[k])
        assert status == 0, f"{name}, state {k}: status {status}"
        if pwm:
            assert np.all(us == np.round(us)), f"{name}, state {k}: counts {us} are not integers"
            assert np.all(np.abs(us - ud) <= 1.0), f"{name}, state {k}: counts {us} vs {ud}"
            count_steps += int(np.sum(us != ud))
        else:
            assert np.all(np.abs(us - ud) <= tol), f"{name}, state {k}: {us} vs {ud}, tolerance {tol}"
    if pwm:
        # a count may differ only within the duty's tolerance of a rounding boundary: rare
        assert count_steps <= 0.01 * N_STATES * case.sizes[4], f"{name}: {count_steps} counts differ by one"


@pytest.mark.slow
@pytest.mark.parametrize("name", DESIGNS)
def test_python_single_path_equals_the_float_c(cases, name):
    """controller.py's single path rounds as float C does: equal but for the libm's sinf/cosf last bit."""
    case = cases[name]
    t, X, QE, Z = case.states(200, seed=3)
    same = total = 0
    for k in range(200):
        a = case.python.usmc_step(t[k], X[k], QE[k], Z[k], case.syn.p)
        b = case.single(t[k], X[k], QE[k], Z[k], case.syn.p)
        _, tol = case.tolerance(t[k], X[k], QE[k], Z[k])
        assert a[2] == b[2]
        assert np.all(np.abs(a[0] - b[0]) <= (1.0 if case.pwm else tol))
        same += int(np.sum(a[0] == b[0]))
        total += a[0].size
    assert case.python.PRECISION == "single"
    assert same >= 0.9 * total, f"{name}: only {same} of {total} inputs bit-identical"


@pytest.mark.slow
@pytest.mark.parametrize("name", DESIGNS)
def test_single_controller_in_the_loop_keeps_the_verdict_and_the_tracking(cases, name):
    case = cases[name]
    cmp = precision_comparison(case.design, synthesis=case.syn)
    assert cmp.double.verdict == "ok" and cmp.single.verdict == "ok"
    key = "lap_2" if "lap_2" in cmp.metric_changes else "rms_error_theta"
    assert abs(cmp.metric_changes[key]) < 0.01, cmp.to_dict()
    # the largest command difference is within the single-precision tolerance of the step
    assert 0.0 <= cmp.max_input_difference <= (1.0 if cmp.command_unit == "counts" else 1e-3), cmp.to_dict()


# --------------------------------------------------------------------------- actuator maps


def _design_with(actuator: dict):
    from dataclasses import replace

    base = load_design("cart-pole-theta")
    return replace(base, actuator=actuator)


def test_torque_actuator_saturates_per_input():
    design = _design_with({"type": "torque", "limit": {"F": 3.0}})
    act = Actuator.of(design, design.model.p_vector())
    tau = np.array([-7.0, -3.0, -1.25, 0.0, 2.5, 3.0, 9.0])
    got = [float(act.command(ca.DM([v]), ca.DM([0.0]))) for v in tau]
    assert got == list(np.clip(tau, -3.0, 3.0))
    assert act.motors is False and design.actuator.to_dict() == {"type": "torque", "limit": {"F": 3.0}}


def test_pwm_counts_are_the_rounded_duty_with_the_dead_band():
    model_params = {"K_t": 0.5, "K_b": 0.1, "R_a": 2.0, "V_s": 12.0}
    design = _design_with({"type": "pwm", "speed": {"F": "x_dot"}, "counts": 400, "dead_band": 3, **model_params})
    act = Actuator.of(design, design.model.p_vector())
    rng = np.random.default_rng(5)
    for tau, omega in zip(rng.normal(0.0, 4.0, 200), rng.normal(0.0, 3.0, 200)):
        D = min(1.0, max(-1.0, (2.0 * tau / 0.5 + 0.1 * omega) / 12.0))  # eq 110-113, by hand
        n = math.copysign(math.floor(abs(400 * D) + 0.5), D)
        n = 0.0 if abs(n) < 3 else n
        got = float(act.command(ca.DM([tau]), ca.DM([omega])))
        assert got == n, (tau, omega, got, n)
        assert float(act.held(ca.DM([got]))) == n / 400


def test_actuator_table_errors_name_the_key(tmp_path):
    from usmc.errors import DesignError

    for table, needle in (
        ({"type": "torque"}, "actuator.limit"),
        ({"type": "torque", "limit": {"F": -1.0}}, "actuator.limit.F"),
        ({"type": "pwm", "speed": {"F": "x_dot"}, "K_t": 1, "K_b": 1, "R_a": 1, "V_s": 1}, "actuator.counts"),
        (
            {
                "type": "pwm",
                "speed": {"F": "x_dot"},
                "K_t": 1,
                "K_b": 1,
                "R_a": 1,
                "V_s": 1,
                "counts": 10,
                "dead_band": 10,
            },
            "actuator.dead_band",
        ),
        ({"type": "servo"}, "actuator.type"),
    ):
        with pytest.raises(DesignError, match=needle.replace(".", r"\.")):
            _design_with(table)


def test_exported_step_outputs_the_duty_with_the_safe_output_on_a_bad_status():
    design = _design_with(
        {"type": "dc-motor", "speed": {"F": "x_dot"}, "K_t": 0.5, "K_b": 0.1, "R_a": 2.0, "V_s": 12.0}
    )
    syn = synthesize(design)
    dt = 1.0 / float(syn.rate)
    raw = step_function(syn, dt)
    hw = hardware_step(design, raw)
    rng = np.random.default_rng(2)
    for _ in range(50):
        x = rng.normal(0.0, 0.3, 4)
        args = dict(t=float(rng.uniform(0, 5)), x=x, qe=[], z=[], p=syn.p)
        tau = float(raw(**args)["u"])
        D = min(1.0, max(-1.0, (2.0 * tau / 0.5 + 0.1 * x[2]) / 12.0))
        assert abs(float(hw(**args)["u"]) - D) <= 1e-12 * max(1.0, abs(D))
    bad = hw(t=0.0, x=[math.nan, 0, 0, 0], qe=[], z=[], p=syn.p)
    assert int(bad["status"]) == 2 and float(bad["u"]) == 0.0


def test_export_precision_from_the_design_file(tmp_path):
    text = (
        Path(FURUTA)
        .read_text()
        .replace(
            'model = "../../examples/models/furuta.toml"',
            f'model = "{Path(FURUTA).parent.parent.parent / "examples/models/furuta.toml"}"',
        )
    )
    path = tmp_path / "d.toml"
    path.write_text(text + '\n[export]\nprecision = "single"\n')
    design = load_design(str(path))
    assert str(design.export.precision) == "single" and design.to_dict()["export"] == {"precision": "single"}
    bad = tmp_path / "bad.toml"
    bad.write_text(text + '\n[export]\nprecision = "half"\n')
    from usmc.errors import DesignError

    with pytest.raises(DesignError, match=r"export\.precision"):
        load_design(str(bad))


@pytest.mark.slow
def test_torque_actuator_in_the_simulation_is_the_saturation():
    """A limit above the peak torque changes nothing; a limit below it caps every held torque at it."""
    from dataclasses import replace

    from usmc.synth.sim.runner import simulate

    base = load_design(str(Path(__file__).parent.parent / "examples" / "designs" / "cart-pole-sampled.toml"))
    free = simulate(base, synthesis=synthesize(base))
    peak = float(np.max(np.abs(free.u)))
    wide = replace(base, actuator={"type": "torque", "limit": 10.0 * peak})
    run = simulate(wide, synthesis=synthesize(wide))
    assert np.array_equal(run.u, free.u) and run.metrics["rms_error"] == free.metrics["rms_error"]
    assert run.metrics["saturated_fraction"] == 0.0
    tight = replace(base, actuator={"type": "torque", "limit": 0.8 * peak})
    capped = simulate(tight, synthesis=synthesize(tight))
    assert np.max(np.abs(capped.u)) == pytest.approx(0.8 * peak, rel=1e-15)
    assert capped.metrics["saturated_fraction"] > 0.0


@pytest.mark.slow
def test_simulate_precision_single_on_the_command_line():
    import json
    import subprocess

    def usmc(*args):
        return subprocess.run([sys.executable, "-m", "usmc", *args], capture_output=True, text=True, timeout=600)

    done = usmc("simulate", FURUTA, "--precision", "single", "--t-end", "2", "--json")
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    assert data["precision"]["verdict_single"] == data["precision"]["verdict_double"] == data["verdict"] == "ok"
    assert data["precision"]["command_unit"] == "counts" and data["precision"]["max_input_difference"] == 0.0
    bad = usmc("simulate", FURUTA, "--precision", "single", "--rate", "100", "--t-end", "1")
    assert bad.returncode == 2 and "judged" in bad.stderr and "Traceback" not in bad.stderr
    wrong = usmc("simulate", FURUTA, "--precision", "quad")
    assert wrong.returncode == 2 and "--precision" in wrong.stderr
