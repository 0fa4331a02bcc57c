"""Input refused before the work starts: one line, exit 2, nothing written, the work never called.

Outputs (--out over a folder usmc did not write, --csv/--plot to a folder or under a missing
folder), rates whose run would take too many integration substeps, a list where a string is
expected, a reference that is not finite on the simulated window, a model whose energy is not a
number.  The work functions are replaced by ones that fail the test if they are reached.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from usmc.cli import app

RUNNER = CliRunner()
EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
ARM_MODEL = EXAMPLES / "models" / "two-link-arm.toml"
ARM_DESIGN = EXAMPLES / "designs" / "two-link-arm.toml"


def cli(*args: str):
    result = RUNNER.invoke(app, [str(a) for a in args])
    return result.exit_code, result.stdout, result.stderr


def assert_refused(code, err, needle):
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("usmc: error: "), err
    assert needle in lines[0], lines[0]


@pytest.fixture
def no_work(monkeypatch):
    """Synthesis, simulation, free motion, the report's run and the fit fail the test if called."""

    def reached(*args, **kwargs):
        raise AssertionError("the work started before the input was checked")

    for target in (
        "usmc.synth.pipeline.synthesize",
        "usmc.synth.sim.runner.simulate",
        "usmc.synth.sim.free.free_motion",
        "usmc.synth.run.run",
        "usmc.synth.identify.identify",
    ):
        monkeypatch.setattr(target, reached)


@pytest.fixture
def places(tmp_path):
    foreign = tmp_path / "thesis"
    foreign.mkdir()
    (foreign / "chapter1.tex").write_text("mine")
    (tmp_path / "afile").write_text("x")
    return tmp_path


def test_out_over_a_folder_usmc_did_not_write(no_work, places):
    code, _, err = cli("synthesize", "cart-pole-x", "--out", places / "thesis")
    assert_refused(code, err, "holds the file 'chapter1.tex', which usmc did not write")
    assert sorted(p.name for p in (places / "thesis").iterdir()) == ["chapter1.tex"]
    code, _, err = cli("synthesize", "cart-pole-x", "--out", places / "afile" / "sub")
    assert_refused(code, err, "afile is not a folder")
    code, _, err = cli("sweep", "cart-pole-x", "--grid", "theta=-1:1:3", "--out", places / "thesis")
    assert_refused(code, err, "which usmc did not write")


@pytest.mark.parametrize("flag", ["--csv", "--plot"])
def test_csv_and_plot_to_a_folder_or_under_a_missing_folder(no_work, places, flag):
    code, _, err = cli("simulate", "cart-pole-x", flag, places / "thesis")
    assert_refused(code, err, "is a folder (expected a file name)")
    code, _, err = cli("simulate", "cart-pole-x", flag, places / "missing" / "run.out")
    assert_refused(code, err, "does not exist")
    code, _, err = cli("simulate", ARM_MODEL, "--controller", "none", flag, places / "missing" / "run.out")
    assert_refused(code, err, "does not exist")


def test_report_and_identify_outputs(no_work, places):
    code, _, err = cli("report", "cart-pole-x", "--out", places / "thesis")
    assert_refused(code, err, "is a folder")
    data = EXAMPLES / "data" / "motor_step.csv"
    code, _, err = cli("identify", "dc-motor", "--data", data, "--fit", "J", "--plot", places / "missing" / "a.png")
    assert_refused(code, err, "--plot")


@pytest.mark.parametrize("rate", ["1e-9", "0.5", "3.99"])
def test_rates_whose_samples_take_too_many_substeps(no_work, rate):
    code, _, err = cli("simulate", "cart-pole-x", "--rate", rate)
    assert_refused(code, err, "(expected at most 100: a rate >= 4 Hz)")


def test_free_reference_given_as_a_list(no_work, tmp_path):
    text = ARM_DESIGN.read_text().replace("free = []", 'free = []\nfree_reference = ["constant"]')
    text = text.replace("../models/two-link-arm.toml", str(ARM_MODEL))
    (tmp_path / "d.toml").write_text(text)
    code, _, err = cli("synthesize", tmp_path / "d.toml", "--out", tmp_path / "out")
    assert_refused(code, err, "control.free_reference: is a list (expected one of 'constant'")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "expr,needle",
    [
        ("sqrt(-t)", "its first derivative is inf at t = 0 s"),  # sqrt(-0) = -0: d/dt = -1/(2 (-0))
        ("log(3 - t)", "the value is -inf at t = 3 s"),  # the window is [0, 5] s, sampled every 2.5 ms
        ("1/(t - 2.5)", "the value is inf at t = 2.5 s"),
    ],
)
def test_references_not_finite_on_the_simulated_window(no_work, tmp_path, expr, needle):
    text = ARM_DESIGN.read_text().replace('q1 = "0.5*sin(t)"', f'q1 = "{expr}"')
    text = text.replace("../models/two-link-arm.toml", str(ARM_MODEL))
    (tmp_path / "d.toml").write_text(text)
    code, _, err = cli("synthesize", tmp_path / "d.toml", "--out", tmp_path / "out")
    assert_refused(code, err, "reference.q1: ")
    assert needle in err and "0 <= t <= 5 s" in err
    assert not (tmp_path / "out").exists()


def test_a_longer_t_end_is_checked_against_the_reference(no_work, tmp_path):
    text = ARM_DESIGN.read_text().replace('q1 = "0.5*sin(t)"', 'q1 = "sqrt(6 - t)"')
    text = text.replace("../models/two-link-arm.toml", str(ARM_MODEL))
    (tmp_path / "d.toml").write_text(text)
    code, _, err = cli("simulate", tmp_path / "d.toml", "--t-end", "8")
    assert_refused(code, err, "--t-end: reference.q1: 'sqrt(6 - t)': its first derivative is -inf at t = 6 s")


@pytest.mark.parametrize(
    "potential,needle",
    [
        ("(g-g)/(g-g)*cos(q1)", "energy.potential: is "),
        ("cos(q1) + sqrt(g - 10)", "energy.potential: is nan at q1=0, q2=0"),
        ("m1*g*log(cos(q1) - 2)", "energy.potential: is nan"),
    ],
)
def test_an_energy_that_is_not_a_number_is_refused(tmp_path, potential, needle):
    text = ARM_MODEL.read_text()
    start = text.index("potential = ")
    end = text.index("\n", start)
    (tmp_path / "m.toml").write_text(text[:start] + f'potential = "{potential}"' + text[end:])
    for command in ("verify", "dynamics"):
        code, _, err = cli(command, tmp_path / "m.toml")
        assert_refused(code, err, needle)


def test_free_motion_of_a_model_file_and_its_csv(tmp_path):
    """The arm released at q1 = 0.4 from rest swings without losing energy; the CSV has E, not V."""
    shutil.copy(ARM_MODEL, tmp_path / "arm.toml")
    csv = tmp_path / "free.csv"
    code, out, err = cli(
        "simulate", tmp_path / "arm.toml", "--controller", "none", "--initial", "q1=0.4", "--t-end", "2", "--csv", csv
    )
    assert code == 0, err
    header, *rows = csv.read_text().splitlines()
    assert header.split(",") == ["t", "q1", "q2", "q1_dot", "q2_dot", "tau1", "tau2", "E"]
    energy = [float(r.split(",")[-1]) for r in rows]
    # E(0) = V(q1 = 0.4, q2 = 0) = -(m1 lc1 + m2 (l1 + lc2)) g cos 0.4, by hand.
    assert energy[0] == pytest.approx(-(0.5 + 1.5) * 9.81 * 0.9210609940028851, rel=1e-9)  # 10 digits
    assert max(abs(e - energy[0]) for e in energy) < 1e-6 * abs(energy[0])


def test_out_over_an_earlier_run_with_its_report_is_replaced(tmp_path):
    out = tmp_path / "arm"
    out.mkdir()
    for name in ("gains.json", "controller.c", "report.pdf", "dynamics.json", "update.py"):
        (out / name).write_text("earlier run")
    code, _, err = cli("synthesize", ARM_DESIGN, "--out", out)
    assert code == 0, err
    assert "report.pdf" not in {p.name for p in out.iterdir()}  # the folder is the new run's, whole


@pytest.mark.parametrize("command", ["synthesize", "simulate", "report", "sweep"])
def test_a_design_whose_mass_matrix_is_singular_at_rest(no_work, tmp_path, command):
    """A kinetic energy without the pendulum's rate at theta = 0 (J theta_dot^2 sin^2 theta / 2):
    M = diag(Mm, J sin^2 theta) is singular at rest, named before any work."""
    (tmp_path / "models").mkdir()
    (tmp_path / "designs").mkdir()
    text = (EXAMPLES / "models" / "cart-pole.toml").read_text()
    start = text.index("kinetic = ")
    end = text.index("\n", start)
    kinetic = 'kinetic = "0.5*Mm*x_dot^2 + 0.5*J*theta_dot^2*sin(theta)^2"'
    (tmp_path / "models" / "cart-pole.toml").write_text(text[:start] + kinetic + text[end:])
    shutil.copy(EXAMPLES / "designs" / "cart-pole-explicit.toml", tmp_path / "designs" / "d.toml")
    out = tmp_path / ("out.pdf" if command == "report" else "out")
    args = [command, tmp_path / "designs" / "d.toml"] + ([] if command == "simulate" else ["--out", out])
    args += ["--grid", "theta=-0.1:0.1:3"] if command == "sweep" else []
    code, _, err = cli(*args)
    assert_refused(code, err, "the mass matrix is singular at x = 0, theta = 0")
    assert not out.exists()
