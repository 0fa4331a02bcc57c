"""Hostile input: every case is exit 2 (or the documented code), one line on stderr, no
traceback, nothing written.  Categories: numbers on the command line, mass matrix, overflow,
files, escaping into generated files, the exported step's singular status, library warnings,
usage errors.

Tests run as root, which ignores file permissions: an unwritable place is made with a regular
file where a folder should be (``ENOTDIR``), with /proc (no new entries can be created there),
and disk-full with /dev/full or an ``OSError(ENOSPC)`` injected into the write.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
import threading
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from typer.testing import CliRunner

from usmc.cli import app
from usmc.errors import InputError

RUNNER = CliRunner()


def cli(*args: str):
    result = RUNNER.invoke(app, list(args))
    return result.exit_code, result.stdout, result.stderr


def assert_one_line(code, err, expected=2, needle=None):
    assert code == expected, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("usmc: "), err
    if needle:
        assert needle in lines[0], lines[0]


# --------------------------------------------------------------------------- numbers

SIMULATE_CASES = [
    (["--rate", "nan"], "--rate"),
    (["--rate", "inf"], "--rate"),
    (["--rate", "-inf"], "--rate"),
    (["--rate", "-100"], "--rate"),
    (["--rate", "0"], "--rate"),
    (["--t-end", "inf"], "--t-end"),
    (["--t-end", "nan"], "--t-end"),
    (["--t-end", "1e9"], "--t-end"),
    (["--t-end", "100001"], "--t-end"),
    (["--t-end", "0"], "--t-end"),
    (["--t-end", "-1"], "--t-end"),
    (["--t-end", "100", "--rate", "1e6"], "--rate"),  # 1e8 steps
    (["--t-end", "1e5"], "--t-end"),  # 1e7 output steps of 0.01 s is the cap: 1e5 s passes it, so ...
    (["--window", "1,nan"], "--window"),
    (["--window", "-1,2"], "--window"),
    (["--window", "3,1"], "--window"),
    (["--window", "1,20"], "--window"),  # past t_end = 10 s of cart-pole-x
    (["--window", "1"], "--window"),
    (["--window", "a,b"], "--window"),
    (["--window", "1,2,3"], "--window"),
    (["--initial", "theta=1e999-1e999"], "--initial"),
    (["--initial", "theta=1/0"], "--initial"),
    (["--initial", "theta=0/0"], "--initial"),
    (["--initial", "theta=sqrt(-1)"], "--initial"),
    (["--initial", "theta=log(0)"], "--initial"),
    (["--initial", "bogus=1"], None),
]


@pytest.mark.parametrize("flags, flag", SIMULATE_CASES)
def test_simulate_numbers_are_checked(tmp_path, flags, flag):
    if flags == ["--t-end", "1e5"]:
        # ... the cap is inclusive; 1e5 s with 1e6 Hz is refused by the step count instead.
        flags = ["--t-end", "1e5", "--rate", "1e3"]
        flag = "--rate"
    csv = tmp_path / "run.csv"
    code, out, err = cli("simulate", "cart-pole-x", *flags, "--csv", str(csv))
    assert_one_line(code, err, needle=flag)
    assert not csv.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "command, flags, flag",
    [
        ("dynamics", ["--at", "theta=1e999"], "--at"),
        ("dynamics", ["--at", "theta=-1/0"], "--at"),
        ("dynamics", ["--at", "theta=1e999-1e999"], "--at"),
        ("linearize", ["--at", "theta=0/0"], "--at"),
        ("dynamics", ["--param", "m_p=1e999"], "--param"),
        ("dynamics", ["--param", "l=sqrt(-1)"], "--param"),
        ("audit", ["--param", "g=log(0)"], "--param"),
        ("verify", ["--param", "J=1/0"], "--param"),
    ],
)
def test_plant_numbers_are_checked(command, flags, flag):
    code, out, err = cli(command, "cart-pole", *flags)
    assert_one_line(code, err, needle=flag)
    assert out == ""


@pytest.mark.parametrize("dt", ["nan", "inf", "0", "-0.01", "1e-9"])
def test_synthesize_dt_is_checked(tmp_path, dt):
    out = tmp_path / "out"
    code, _, err = cli("synthesize", "cart-pole-x", "--out", str(out), "--dt", dt)
    assert_one_line(code, err, needle="--dt")
    assert list(tmp_path.iterdir()) == []


def test_number_helper_bounds():
    from usmc.commands.common import _number

    assert _number(None, "--x") is None
    assert _number(2.0, "--x", low=0.0, low_open=True, high=2.0) == 2.0
    for bad in (0.0, -1.0, float("nan"), float("inf"), 2.5):
        with pytest.raises(InputError, match=r"^--x: "):
            _number(bad, "--x", low=0.0, low_open=True, high=2.0)


# --------------------------------------------------------------------------- mass matrix

MODEL = """
name = "{name}"
coordinates = ["x", "theta"]
[parameters]
m = 1.0
g = 9.81
[energy]
kinetic = "{kinetic}"
potential = "m*g*cos(theta)"
[inputs]
names = ["F"]
map = [["1"], ["0"]]
"""

SINGULAR = {
    "missing": "0.5*m*x_dot^2",  # theta_dot absent: M = diag(m, 0)
    "indefinite": "0.5*m*x_dot^2 - 0.5*m*theta_dot^2",  # M = diag(m, -m)
    "rank-one": "0.5*m*(x_dot + theta_dot)^2",  # M = m [[1, 1], [1, 1]]
    "vanishing": "0.5*m*x_dot^2 + 0.5*m*sin(theta)^2*theta_dot^2",  # singular at theta = 0
}


@pytest.fixture
def singular_models(tmp_path):
    paths = {}
    for name, kinetic in SINGULAR.items():
        p = tmp_path / f"{name}.toml"
        p.write_text(MODEL.format(name=name, kinetic=kinetic))
        paths[name] = p
    return paths


@pytest.mark.parametrize("kind", sorted(SINGULAR))
@pytest.mark.parametrize("command", ["dynamics", "linearize", "audit"])
def test_singular_mass_matrix_is_exit_2(singular_models, kind, command):
    code, out, err = cli(command, str(singular_models[kind]))
    assert_one_line(code, err, needle="mass matrix")
    assert ("indefinite" if kind == "indefinite" else "singular") in err
    assert out == ""


@pytest.mark.parametrize("kind", ["indefinite", "missing", "rank-one"])
def test_verify_fails_the_mass_matrix_check(singular_models, kind):
    # ("vanishing" is singular only on theta = 0, which verify's random samples miss.)
    code, out, err = cli("verify", str(singular_models[kind]), "--json")
    assert code == 1, err
    checks = {c["name"]: c for c in json.loads(out)["checks"]}
    assert checks["mass_matrix_pd"]["passed"] is False


def test_mass_matrix_problem_names_the_coordinate(singular_models):
    from usmc.models import get_model

    model = get_model(str(singular_models["missing"]))
    assert "'theta' does not appear in the kinetic energy" in model.mass_matrix_problem()
    model = get_model(str(singular_models["vanishing"]))
    assert "singular at x = 0, theta = 0" in model.mass_matrix_problem()
    assert model.mass_matrix_problem(q=[0.0, 1.0]) is None  # M = diag(1, sin(1)^2) there


def test_builtin_models_are_regular():
    from usmc.models import builtin_names, get_model

    for name in builtin_names():
        assert get_model(name).mass_matrix_problem() is None, name


# --------------------------------------------------------------------------- overflow


@pytest.mark.parametrize(
    "command, at",
    [
        ("linearize", "theta_dot=1e308"),
        ("audit", "theta_dot=1e308"),
        ("audit", "theta=1e308,theta_dot=1e308"),
        ("dynamics", "theta=1,theta_dot=1e308"),
        ("linearize", "theta=1,theta_dot=1e200"),
    ],
)
def test_huge_states_overflow_is_exit_2(command, at):
    code, out, err = cli(command, "cart-pole", "--at", at, "--json")
    assert_one_line(code, err, needle="overflow")
    assert out == ""


def test_huge_but_harmless_state_is_fine():
    # cos and sin of 1e308 are finite: nothing overflows, the output is strict JSON.
    code, out, err = cli("linearize", "cart-pole", "--at", "theta=1e308", "--json")
    assert code == 0, err
    json.loads(out, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))


# --------------------------------------------------------------------------- files


def test_folder_is_replaced_whole_and_old_files_go(tmp_path):
    from usmc.writing import write_folder

    out = tmp_path / "out"
    write_folder(out, {"gains.json": "{}", "report.pdf": b"old"})
    write_folder(out, {"gains.json": '{"new": 1}', "controller.c": "int x;"})
    assert sorted(p.name for p in out.iterdir()) == ["controller.c", "gains.json"]
    assert (out / "gains.json").read_text() == '{"new": 1}'
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


@pytest.mark.parametrize("exchange", [True, False])
def test_concurrent_writers_end_with_one_complete_folder(tmp_path, monkeypatch, exchange):
    import usmc.writing as writing

    if not exchange:
        monkeypatch.setattr(writing, "_EXCHANGE", None)  # the rename-aside fallback
    out = tmp_path / "out"
    errors = []

    def run(k):
        try:
            for i in range(15):
                tag = f"{k}-{i}"
                writing.write_folder(out, {"gains.json": tag, "controller.c": tag, "controller.h": tag})
        except BaseException as err:  # noqa: BLE001 - reported below
            errors.append(err)

    threads = [threading.Thread(target=run, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    contents = {p.name: p.read_text() for p in out.iterdir()}
    assert set(contents) == {"gains.json", "controller.c", "controller.h"}
    assert len(set(contents.values())) == 1  # all three files from the same run
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_two_processes_into_one_out(tmp_path):
    code = (
        "import sys; from usmc.writing import write_folder\n"
        "for i in range(30): write_folder(sys.argv[1], {'gains.json': sys.argv[2] + str(i), "
        "'controller.c': sys.argv[2] + str(i)})\n"
    )
    out = tmp_path / "out"
    procs = [subprocess.Popen([sys.executable, "-c", code, str(out), tag]) for tag in "ab"]
    assert [p.wait(timeout=120) for p in procs] == [0, 0]
    files = {p.name: p.read_text() for p in out.iterdir()}
    assert set(files) == {"gains.json", "controller.c"} and len(set(files.values())) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_a_folder_where_a_file_goes_leaves_the_old_folder_untouched(tmp_path):
    out = tmp_path / "X"
    (out / "controller.c").mkdir(parents=True)
    (out / "notes.txt").write_text("mine")
    code, _, err = cli("synthesize", "cart-pole-x", "--out", str(out))
    assert_one_line(code, err, needle="--out")
    assert sorted(p.name for p in out.iterdir()) == ["controller.c", "notes.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["X"]


@pytest.mark.parametrize(
    "make, out",
    [
        (None, ""),
        (None, "."),
        (None, ".."),
        ("file", "f"),  # --out is a regular file
        ("file", "f/sub"),  # a file where a folder should be (ENOTDIR)
        ("foreign", "home"),  # a folder with files usmc did not write
        (None, "/proc/usmc-test-out"),  # nothing can be created in /proc, not even by root
    ],
)
def test_synthesize_out_errors(tmp_path, monkeypatch, make, out):
    monkeypatch.chdir(tmp_path)
    if make == "file":
        (tmp_path / "f").write_text("x")
    if make == "foreign":
        (tmp_path / "home" / ".ssh").mkdir(parents=True)
    before = sorted(p.name for p in tmp_path.rglob("*"))
    code, _, err = cli("synthesize", "cart-pole-x", "--out", out)
    assert_one_line(code, err, needle="--out")
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


@pytest.mark.parametrize("flag", ["--csv", "--plot"])
@pytest.mark.parametrize("target", ["dir", "missing/x.out", "file/x.out", "", "/proc/usmc-test.out"])
def test_simulate_file_errors(tmp_path, monkeypatch, flag, target):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "dir").mkdir()
    (tmp_path / "file").write_text("x")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    code, _, err = cli("simulate", "cart-pole-x", "--t-end", "0.05", flag, target)
    assert_one_line(code, err, needle=flag)
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


def test_dangling_symlink_is_replaced_by_the_file(tmp_path):
    from usmc.writing import write_file

    link = tmp_path / "run.csv"
    link.symlink_to(tmp_path / "nowhere" / "target.csv")
    write_file(link, "t\n0\n")
    assert not link.is_symlink() and link.read_text() == "t\n0\n"


def test_disk_full_leaves_nothing(tmp_path, monkeypatch):
    import usmc.writing as writing

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(writing.os, "fsync", full)
    with pytest.raises(InputError, match="No space left on device"):
        writing.write_folder(tmp_path / "out", {"gains.json": "{}"}, label="--out")
    with pytest.raises(InputError, match=r"^--csv .*No space left on device"):
        writing.write_file(tmp_path / "a.csv", "x", label="--csv")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(not Path("/dev/full").is_char_device(), reason="needs /dev/full")
def test_a_device_is_never_replaced():
    code, _, err = cli("simulate", "cart-pole-x", "--t-end", "0.05", "--csv", "/dev/full")
    assert_one_line(code, err, needle="--csv")
    assert Path("/dev/full").is_char_device()


# --------------------------------------------------------------------------- escaping

HOSTILE = r"""*/ #error boom /* " \\ \" ''' \"\"\" $\\frob$ ??/ ??= %s {0} \u00e9 end"""


HOSTILE_NAME = 'evil */ " ??/ $\\frob$'
HOSTILE_UNIT = "m*/\\"


def _toml(text: str) -> str:
    return json.dumps(text, ensure_ascii=False)  # a JSON string is a TOML basic string


@pytest.fixture
def hostile_design(tmp_path):
    model = f"""
name = {_toml(HOSTILE_NAME)}
coordinates = ["x", "theta"]
description = {_toml(HOSTILE)}
reference = {_toml(HOSTILE)}
[parameters]
Mm = 5.0
m_p = 1.0
l = 0.7
J = 0.2
g = 9.81
[units]
Mm = {_toml(HOSTILE)}
l = {_toml(HOSTILE_UNIT)}
[energy]
kinetic = "0.5*Mm*x_dot^2 - 0.5*m_p*l*cos(theta)*x_dot*theta_dot + 0.5*J*theta_dot^2"
potential = "0.5*m_p*g*l*cos(theta)"
[inputs]
names = ["F"]
map = [["1"], ["0"]]
"""
    design = f"""
description = {_toml(HOSTILE)}
thesis = {_toml(HOSTILE)}
model = "evil.toml"
[control]
tracked = ["x"]
free = ["theta"]
free_reference = "constant"
[gains]
Lambda = [0.57, 4.14]
Kd = [[9.06, -15.0], [-15.0, 28.93]]
[reference]
x = "-2*cos(2*t)"
[simulation]
t_end = 1.0
"""
    (tmp_path / "evil.toml").write_text(model)
    (tmp_path / "evil-design.toml").write_text(design)
    return tmp_path / "evil-design.toml"


@pytest.mark.compiler
@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_hostile_text_exports_to_c_that_compiles_and_python_that_imports(hostile_design, tmp_path):
    out = tmp_path / "out"
    code, _, err = cli("synthesize", str(hostile_design), "--out", str(out))
    assert code == 0, err
    for std in ("c99", "c11"):
        done = subprocess.run(
            [
                "gcc",
                f"-std={std}",
                "-Wall",
                "-Werror",
                "-Wno-unused",
                "-trigraphs",
                "-fsyntax-only",
                "controller.c",
                "controller_main.c",
            ],
            cwd=out,
            capture_output=True,
            text=True,
        )
        assert done.returncode == 0, done.stderr
    done = subprocess.run(
        [sys.executable, "-c", "import controller, json; print(json.dumps([controller.MODEL, controller.__doc__]))"],
        cwd=out,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    name, doc = json.loads(done.stdout)
    assert name == HOSTILE_NAME
    assert "$\\frob$" in doc


def test_report_markup_sets_design_text_literally():
    """Design text with Typst's markup characters is escaped: the PDF's text is the text as written."""
    from pypdf import PdfReader

    from usmc.reports.markup import esc
    from usmc.reports.pdf import compile_pdf

    text = "gain $\\frob$ and $x^$ cost 5$ #set *bold* _i_ [a] <b> @c // d = -1 + 'q' \"r\" ~"
    pdf = compile_pdf(esc(text), {})
    import io

    got = PdfReader(io.BytesIO(pdf)).pages[0].extract_text()
    assert " ".join(got.split()) == " ".join(text.split())


@pytest.mark.slow
def test_hostile_text_report_renders(hostile_design, tmp_path):
    pdf = tmp_path / "r.pdf"
    code, _, err = cli("report", str(hostile_design), "--out", str(pdf))
    assert code == 0, err
    from pypdf import PdfReader

    text = " ".join(page.extract_text() for page in PdfReader(pdf).pages)
    assert "$\\frob$" in text


# --------------------------------------------------------------------------- singular status


@pytest.fixture(scope="module")
def wheel_step():
    from usmc.synth.design.loader import load_design
    from usmc.synth.law.controller import build_controller, step_function, term_scale
    from usmc.synth.pipeline import synthesize

    d = load_design("rolling-wheel")
    syn = synthesize(d)
    ctrl = build_controller(syn, "usmc", None, None)
    step = step_function(syn, 0.01, "usmc", None, None, controller=ctrl)
    f = ctrl.function
    t, x, qe, z, p = (ca.SX.sym(nm, f.size1_in(i)) for i, nm in enumerate(("t", "x", "qe", "z", "p")))
    den = f(t=t, x=x, qe=qe, z=z, p=p)["den"]
    scale = ca.Function(
        "S", [t, x, qe, z, p], [den, term_scale(ca.Function("d", [t, x, qe, z, p], [den]), [t, x, qe, z, p])]
    )
    z0 = np.asarray(ctrl.initial_state(np.zeros(6), syn.p, d.free_value), dtype=float)
    return ctrl, step, scale, syn.p, z0


def test_term_scale_bounds_the_value_and_sums_magnitudes():
    from usmc.synth.law.controller import term_scale

    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    e = 3 * a - ca.sin(b) * a / b + a**2
    S = ca.Function("S", [a, b], [term_scale(ca.Function("e", [a, b], [e]), [a, b])])
    for av, bv in [(1.0, 2.0), (-0.5, 0.3), (2.0, -1.0)]:
        expected = 3 * abs(av) + abs(np.sin(bv)) * abs(av) / abs(bv) + av**2
        assert float(S(av, bv)) == pytest.approx(expected, rel=1e-15)


def test_singular_status_near_the_rolling_wheels_surface(wheel_step):
    from usmc.synth.law.controller import DEN_RTOL

    ctrl, step, scale, p, z = wheel_step
    qe, t = np.zeros(2), 0.3
    den = lambda x: float(scale(t, x, qe, z, p)[0])
    rng = np.random.default_rng(7)
    for _ in range(500):
        a, b = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
        if np.sign(den(a)) != np.sign(den(b)):
            break
    else:
        pytest.fail("no sign change of den found")
    lo, hi = 0.0, 1.0  # bisection onto the surface den = 0 along a -> b
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if np.sign(den(a + mid * (b - a))) == np.sign(den(a)) else (lo, mid)
    s0, direction = lo, b - a
    x0 = a + s0 * direction
    S0 = float(scale(t, x0, qe, z, p)[1])
    # slope of den along the line, by a central difference well outside the band
    h = 1e-3
    slope = abs(den(x0 + h * direction) - den(x0 - h * direction)) / (2 * h)
    band = DEN_RTOL * S0 / slope  # the stated half-width: |den| <= rtol S to first order
    # |u den| is smooth across the surface: its value near it bounds |u| outside the band
    u_den = max(
        float(np.max(np.abs(np.array(ctrl.function(t=t, x=x0 + s * direction, qe=qe, z=z, p=p)["u"]))))
        * abs(den(x0 + s * direction))
        for s in (1e-3, -1e-3)
    )
    worst = 0.0
    for k in np.linspace(-1.0, 3.0, 41):
        for sign in (1, -1):
            x = x0 + sign * band * 10.0**k * direction
            r = step(t=t, x=x, qe=qe, z=z, p=p)
            status, u = int(r["status"]), np.array(r["u"]).ravel()
            d, S = (float(v) for v in scale(t, x, qe, z, p))
            assert status == (1 if abs(d) <= DEN_RTOL * S else 0)
            if 10.0**k < 0.5:
                assert status == 1, (k, d, S)
            if 10.0**k > 2.0:
                assert status == 0, (k, d, S)
            if status == 0:
                worst = max(worst, float(np.max(np.abs(u))))
                assert np.max(np.abs(u)) <= 2.0 * u_den / (DEN_RTOL * S)
            else:
                assert np.all(u == 0.0)
    assert worst > 0.0


HARNESS = r"""
#include <stdio.h>
#include "controller.h"
int main(void) {
    double t, x[USMC_NX], qe[USMC_DIM(USMC_NQE)], z[USMC_DIM(USMC_NZ)], p[USMC_DIM(USMC_NP)];
    double u[USMC_NU], z_next[USMC_DIM(USMC_NZ)];
    int i;
    while (scanf("%lf", &t) == 1) {
        for (i = 0; i < USMC_NX; i++) scanf("%lf", &x[i]);
        for (i = 0; i < USMC_NQE; i++) scanf("%lf", &qe[i]);
        for (i = 0; i < USMC_NZ; i++) scanf("%lf", &z[i]);
        for (i = 0; i < USMC_NP; i++) scanf("%lf", &p[i]);
        printf("%d", usmc_step(t, x, qe, z, p, u, z_next));
        for (i = 0; i < USMC_NU; i++) printf(" %.17g", u[i]);
        printf("\n");
    }
    return 0;
}
"""


@pytest.mark.compiler
@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_exported_c_and_python_agree_on_the_status_near_the_surface(wheel_step, tmp_path):
    import importlib.util

    from usmc.synth.export import CExporter, PythonExporter
    from usmc.synth.export.common import export_info
    from usmc.synth.law.controller import DEN_RTOL

    ctrl, step, scale, p, z = wheel_step
    syn = ctrl  # the info needs the synthesis: rebuild it from the fixture's design
    from usmc.synth.design.loader import load_design
    from usmc.synth.pipeline import synthesize

    syn = synthesize(load_design("rolling-wheel"))
    info = export_info(syn, 0.01)
    files = {**CExporter(step, info).render(), **PythonExporter(step, info).render()}
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    (tmp_path / "harness.c").write_text(HARNESS)
    subprocess.run(
        ["gcc", "-std=c99", "-O2", "-o", "harness", "harness.c", "controller.c", "-lm"], cwd=tmp_path, check=True
    )
    spec = importlib.util.spec_from_file_location("wheel_controller", tmp_path / "controller.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    qe, t = np.zeros(2), 0.3
    rng = np.random.default_rng(3)
    rows, expected = [], []
    den = lambda x: float(scale(t, x, qe, z, p)[0])
    while len(rows) < 60:
        a, b = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
        if np.sign(den(a)) == np.sign(den(b)):
            continue
        lo, hi = 0.0, 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if np.sign(den(a + mid * (b - a))) == np.sign(den(a)) else (lo, mid)
        for k in (-9, -7, -6, -5, -4, -3):
            x = a + (lo + 10.0**k) * (b - a)
            rows.append(x)
            r = step(t=t, x=x, qe=qe, z=z, p=p)
            expected.append((int(r["status"]), np.array(r["u"]).ravel()))
    text = "".join(" ".join(repr(float(v)) for v in [t, *x, *qe, *z, *p]) + "\n" for x in rows)
    done = subprocess.run(["./harness"], cwd=tmp_path, input=text, capture_output=True, text=True, check=True)
    statuses = set()
    for line, x, (status, u) in zip(done.stdout.splitlines(), rows, expected):
        c_status, *c_u = line.split()
        py_u, _, py_status = mod.usmc_step(t, x, qe, z, p)
        assert int(c_status) == int(py_status) == status
        np.testing.assert_allclose(np.array(c_u, dtype=float), u, rtol=1e-9, atol=1e-9 * max(1.0, np.max(np.abs(u))))
        np.testing.assert_allclose(np.asarray(py_u, dtype=float), u, rtol=1e-9, atol=1e-9 * max(1.0, np.max(np.abs(u))))
        statuses.add(status)
    assert statuses == {0, 1} and DEN_RTOL == 1e-6


# --------------------------------------------------------------------------- warnings


def test_library_lines_and_warnings_are_hidden_unless_verbose(capsys):
    from usmc.commands import common

    with common._quiet_libraries():
        warnings.warn("overflow encountered in exp", RuntimeWarning)
        np.exp(np.array([1000.0]))
        sys.stderr.write("solver:nlp_grad_f failed: NaN detected for output grad_f_x\n")
        sys.stderr.write("usmc: warning: kept")
        sys.stderr.write(" in two writes\n")
    err = capsys.readouterr().err
    assert err == "usmc: warning: kept in two writes\n"
    common._OPTIONS["verbose"] = True
    try:
        with common._quiet_libraries():
            sys.stderr.write("solver:nlp_grad_f failed\n")
    finally:
        common._OPTIONS["verbose"] = False
    assert "nlp_grad_f" in capsys.readouterr().err


def test_cvodes_message_of_a_failed_run_is_hidden(tmp_path):
    # A run-away baseline ends in "integration failed"; CVODES's own lines must not show.
    code, out, err = cli("simulate", "cart-pole-x", "--controller", "pfl-noncollocated", "--t-end", "2")
    assert code in (0, 4), err
    assert all(line.startswith("usmc: ") for line in err.strip().splitlines() if line)


def test_verbose_flag_is_accepted():
    code, out, err = cli("-v", "models")
    assert code == 0, err and "cart-pole" in out


# --------------------------------------------------------------------------- usage errors


@pytest.mark.parametrize(
    "args",
    [
        ["--bogus"],
        ["bogus-command"],
        ["simulate"],
        ["simulate", "cart-pole-x", "--bogus"],
        ["simulate", "cart-pole-x", "--rate"],
        ["simulate", "cart-pole-x", "--rate", "fast"],
        ["simulate", "cart-pole-x", "extra-argument"],
        ["synthesize", "cart-pole-x"],
        ["audit", "cart-pole", "--depth", "0"],
        ["audit", "cart-pole", "--depth", "two"],
        ["verify"],
    ],
)
def test_usage_errors_are_one_line(args):
    code, out, err = cli(*args)
    assert_one_line(code, err, needle="error")
    assert "╭" not in err and "Usage:" not in err


def test_usage_error_in_a_subprocess_is_one_line():
    done = subprocess.run(
        [sys.executable, "-m", "usmc", "simulate", "--nope"], capture_output=True, text=True, timeout=120
    )
    assert_one_line(done.returncode, done.stderr, needle="--nope")
