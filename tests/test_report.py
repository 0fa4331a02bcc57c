"""Reports: a Run rendered, deterministic and readable; readable expressions; figures; atomic writing."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import sympy as sp  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from usmc.errors import InputError  # noqa: E402
from usmc.models import get_model  # noqa: E402
from usmc.reports import dynamics as dyn  # noqa: E402
from usmc.reports import figures  # noqa: E402
from usmc.reports.canvas import Page, overflow  # noqa: E402
from usmc.reports.data import ReportData, collect  # noqa: E402
from usmc.reports.expressions import constant, simplify, sx_to_sympy, tree_size  # noqa: E402
from usmc.reports.formatting import number, scientific  # noqa: E402
from usmc.reports.latex import display_fractions, expression_latex, renders, symbol_latex  # noqa: E402
from usmc.reports.pdf import comparison_table, render_pages, report, report_files, write_pdf  # noqa: E402
from usmc.reports.plot import Axes  # noqa: E402
from usmc.synth.run import read_sweep, run  # noqa: E402

REPORTS = Path(__file__).resolve().parents[1] / "usmc" / "reports"


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def cache_home(tmp_path_factory):
    """A private user cache folder for this module (the expression cache starts empty)."""
    mp = pytest.MonkeyPatch()
    folder = tmp_path_factory.mktemp("cache")
    mp.setenv("XDG_CACHE_HOME", str(folder))
    yield folder
    mp.undo()


@pytest.fixture(scope="module")
def segbot(cache_home):
    """The segbot Run, its report data and its report files (built once for the module)."""
    r = run("segbot")
    files = report_files(r)
    return r, replace(collect(r), appendix_name="dynamics.json"), files


@pytest.fixture(scope="module")
def seg_pdf(segbot, tmp_path_factory):
    path = tmp_path_factory.mktemp("pdf") / "report.pdf"
    path.write_bytes(segbot[2]["report.pdf"])
    return path


@pytest.fixture(scope="module")
def seg_pages(segbot):
    return render_pages(segbot[1])


def _pdf_pages(data: bytes) -> list[str]:
    import io

    pypdf = pytest.importorskip("pypdf")
    return [(p.extract_text() or "").replace("\u2212", "-") for p in pypdf.PdfReader(io.BytesIO(data)).pages]


def _numbers(value):
    """Every number in a nested list / dict of gains.json."""
    if value is None or isinstance(value, (bool, str)):
        return []
    if isinstance(value, (int, float)):
        return [float(value)]
    if isinstance(value, dict):
        return [x for v in value.values() for x in _numbers(v)]
    return [x for v in value for x in _numbers(v)]


def _assert_gains_printed(text: str, gains: dict):
    for key in ("Lambda", "Kd", "K_linearized", "sym_Kd_eigenvalues", "K_lqr"):
        for x in _numbers(gains.get(key)):
            assert number(x) in text, f"{key} entry {x!r} printed as {number(x)!r} is not in the PDF"


# --------------------------------------------------------------------------- the Run and what reports do


def test_reports_compute_nothing():
    """No module of usmc/reports simulates, synthesises, verifies, linearises or audits."""
    call = re.compile(r"\b(simulate|synthesize|verify|linearize|audit|match_gains|match_design|run)\(")
    imports = re.compile(r"from usmc\.(synth\.(sim|gains|pipeline|run)|models\.(verify|linearise|accessibility))\b")
    for path in sorted(REPORTS.glob("*.py")):
        for k, line in enumerate(path.read_text().splitlines(), 1):
            code = line.split("#")[0]
            if code.lstrip().startswith(("def ", ">>>")) or '"' in code.split("(")[0]:
                continue
            assert not call.search(code), f"{path.name}:{k}: {line.strip()}"
            assert not imports.search(code), f"{path.name}:{k}: {line.strip()}"


def test_run_holds_every_stage(segbot):
    r, data, _ = segbot
    assert r.usmc is not None and r.usmc.verdict == "ok"
    assert set(r.simulations) == {"usmc", "linear"}
    assert set(r.skipped) == {"pfl-collocated", "pfl-noncollocated"}  # segbot is not simply underactuated
    assert r.verification.passed and len(r.verification.checks) == 6
    assert r.audit.accessibility_rank == len(r.audit.state)
    assert "Run(design='segbot'" in repr(r)
    header, rows = comparison_table(data)
    assert header == ["figure", "usmc", "linear"]
    assert rows[0][1] == "ok"


@pytest.mark.slow
def test_synthesize_report_matches_once_and_prints_gains_json(tmp_path, monkeypatch, cache_home):
    """``synthesize --report`` solves the IPOPT match as often as ``synthesize`` alone (once per start),
    and the PDF prints the numbers of gains.json."""
    from usmc.cli import app
    from usmc.synth.design.loader import load_design
    from usmc.synth.pipeline import synthesize

    created = {"n": 0}
    original = ca.nlpsol

    def counting(*args, **kwargs):
        created["n"] += 1
        return original(*args, **kwargs)

    from importlib import resources

    # Its sampled loop at 100 Hz is unstable: written anyway, so that the report is made.
    text = (resources.files("usmc.synth.design") / "builtin" / "segbot-matched.toml").read_text()
    if "accept_unstable" not in text:
        text = text.replace("[control]\n", "[control]\naccept_unstable = true\n", 1)
    design = tmp_path / "segbot-matched.toml"
    design.write_text(text)
    monkeypatch.setattr(ca, "nlpsol", counting)
    synthesize(load_design(str(design)))
    alone = created["n"]
    assert alone >= 1
    created["n"] = 0
    out = tmp_path / "seg"
    result = CliRunner().invoke(app, ["synthesize", str(design), "--out", str(out), "--report"])
    assert result.exit_code == 0, result.output
    assert created["n"] == alone
    gains = json.loads((out / "gains.json").read_text())
    text = "\n".join(_pdf_pages((out / "report.pdf").read_bytes()))
    _assert_gains_printed(text, gains)
    assert scientific(gains["residual"]) in text
    appendix = json.loads((out / "dynamics.json").read_text())
    assert appendix["model"] == "segbot" and set(appendix["matrices"]) >= {"M", "C", "G", "B"}


# --------------------------------------------------------------------------- deterministic


@pytest.mark.slow
def test_same_report_twice_also_under_load(segbot, tmp_path, monkeypatch):
    """A second report from an empty expression cache, with a busy process beside it, has the same text,
    the same page count and the same bytes."""
    r, _, first = segbot
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cold"))
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        second = report_files(r)
    finally:
        busy.kill()
        busy.wait()
    a, b = _pdf_pages(first["report.pdf"]), _pdf_pages(second["report.pdf"])
    assert len(a) == len(b)
    assert a == b
    assert first["report.pdf"] == second["report.pdf"]
    assert first["dynamics.json"] == second["dynamics.json"]
    assert b"CreationDate" not in first["report.pdf"]


def test_expression_cache_is_keyed_by_the_model(cache_home, segbot):
    model = get_model("segbot")
    key = dyn.model_key(model)
    path = dyn.cache_folder() / f"{key}.json"
    assert path.is_file()  # written by the fixture's report
    again = dyn.readable_dynamics(model)
    assert again == dyn.readable_dynamics(model, cache=False)  # the cached form is the computed one
    heavier = model.with_parameters({"m_p": 2.0})
    assert dyn.model_key(heavier) == key  # parameters stay symbolic: same equations, same key
    assert dyn.model_key(get_model("rolling-wheel")) != key
    path.write_text("{not json")
    assert dyn.readable_dynamics(model) == again  # a damaged cache file is recomputed and replaced
    assert json.loads(path.read_text())["key"] == key


# --------------------------------------------------------------------------- readable


def test_segbot_matrices_are_simplified(segbot):
    _, data, _ = segbot
    M = data.matrices["M"]
    assert M.symmetric
    assert M.entries[2][2].text in ("I2 + h_c**2*m_p", "h_c**2*m_p + I2")
    assert "cos(theta)" in M.entries[0][2].text
    for row in data.matrices["C"].entries:
        for e in row:
            assert e.status in ("simplified", "unchanged") and e.size < 100 and e.omitted == 0
    for (e,) in data.coriolis.entries:  # C q_dot: each entry a sum over products of rates
        assert e.size < 150 and e.omitted == 0


def test_shown_expressions_equal_the_derived_ones(segbot, rng):
    """Every entry of M, C, G, B and C q_dot as printed (its sympy text, definitions substituted back)
    evaluates to the model's own matrices at random points; dynamics.json holds the same text."""
    _, data, files = segbot
    appendix = json.loads(files["dynamics.json"])
    model = get_model("segbot")
    d = model.dynamics
    defs = {sp.Symbol(k, real=True): sx_to_sympy(v)[0, 0] for k, v in model.symbols.definitions.items()}
    names = list(model.state) + list(model.parameters) + list(model.symbols.definitions)
    local = {s: sp.Symbol(s, real=True) for s in names}
    shown = dict(data.matrices, Cqdot=data.coriolis)
    derived = {"M": d.M, "C": d.C, "G": d.G, "B": d.B, "Cqdot": ca.mtimes(d.C, model.symbols.q_dot)}
    for key, sx in derived.items():
        mat = shown[key]
        rows, cols = mat.shape
        sym = sp.Matrix(rows, cols, lambda i, j: sp.sympify(mat.entries[i][j].text, locals=local).subs(defs))
        _compare(sx, rng, samples=6, rtol=1e-10, sym=sym)
        if key != "Cqdot":
            assert [[e["text"] for e in row] for row in appendix["matrices"][key]] == [
                [e.text for e in row] for row in mat.entries
            ]


def test_every_typeset_string_parses_in_mathtext(segbot):
    _, data, _ = segbot
    for mat in list(data.matrices.values()) + [data.coriolis]:
        for row in mat.entries:
            for e in row:
                for tex in [e.latex, e.prefix + "x" + e.suffix if e.prefix else "", *e.terms]:
                    if tex:
                        assert renders(display_fractions(tex)), tex
    for name in data.latex_names.values():
        assert renders(name), name


def test_rolling_constraints_and_definitions_are_shown(segbot):
    _, seg, _ = segbot
    assert [eq.lhs for eq in seg.constraints] == [r"\dot{X}", r"\dot{Y}"]
    assert r"\cos" in seg.constraints[0].rhs.latex and r"\phi" in seg.constraints[0].rhs.latex
    assert seg.definitions[0].lhs == r"\phi"


def test_simplification_is_bounded_by_size_not_time():
    x, y = sp.symbols("x y", real=True)
    phi = sp.Symbol("phi", real=True)
    expr = (sp.sin(x) ** 2 + sp.cos(x) ** 2) * (x + y) ** 3
    done = simplify(expr, kinematic=[x, y])
    assert done.status == "simplified"
    assert sp.expand(done.expr - (x + y) ** 3) == 0
    assert tree_size(done.expr) < tree_size(expr)
    folded = simplify(sp.sin(2 * (x - y)) * sp.cos(2 * y - 2 * x), kinematic=[x, y], definitions=[(phi, 2 * x - 2 * y)])
    assert folded.expr == sp.sin(phi) * sp.cos(phi)
    assert simplify(sp.sin(x) ** 2 + sp.cos(x) ** 2, nodes=10**6).status == "too large"


# --------------------------------------------------------------------------- the PDF


def test_pdf_text_holds_the_gains_verdicts_and_every_check(segbot):
    _, data, files = segbot
    pages = _pdf_pages(files["report.pdf"])
    text = "\n".join(pages)
    _assert_gains_printed(text, data.gains)
    for check in data.checks:
        assert check.name in text and scientific(check.value) in text
    assert f"design '{data.design}'" in text and "all 6 checks passed" in text
    for question in ("model verified?", "closed loop stable (linearised)?", "tracks (nonlinear simulation)?"):
        assert question in pages[0]
    assert "term of" not in text  # no placeholders for long entries
    assert "dynamics.json" in text


def test_contents_lists_the_page_of_each_section(segbot):
    pages = _pdf_pages(segbot[2]["report.pdf"])
    for title in (
        "1  Model",
        "2  Verification",
        "3  Linearisation and controllability",
        "4  Synthesis",
        "5  Simulation",
    ):
        found = re.search(re.escape(title) + r"\s+page (\d+)", pages[0])
        assert found, title
        page = int(found.group(1))
        assert title.split("  ")[1] in pages[page - 1]
        assert all(title not in p for p in pages[1 : page - 1])


def test_verify_command_and_report_show_the_same_figures(segbot):
    from usmc.cli import app

    r, data, files = segbot
    assert r.parameter_overrides == {"I1": 0.0049}  # the design's [parameters] table
    assert data.verify_command == "usmc verify segbot --param I1=0.0049"
    result = CliRunner().invoke(app, data.verify_command.split()[1:] + ["--json"])
    assert result.exit_code == 0, result.output
    cli = {c["name"]: c["value"] for c in json.loads(result.output)["checks"]}
    assert cli == {c.name: c.value for c in data.checks}
    text = "\n".join(_pdf_pages(files["report.pdf"]))
    assert all(scientific(v) in text for v in cli.values())
    assert data.verify_command in text


def test_nothing_crosses_a_page_edge(seg_pages):
    for k, page in enumerate(seg_pages, 1):
        assert overflow(page) == [], f"page {k}"


def test_plots_show_tracking_errors_baselines_and_no_invented_command(segbot, seg_pages):
    _, data, _ = segbot
    s = data.simulation
    assert s.position_error.shape == s.t.shape and np.all(np.isfinite(s.position_error))
    ix, iy = s.qe_names.index("X"), s.qe_names.index("Y")
    assert s.position_error[0] == pytest.approx(np.hypot(s.qe[0, ix] - s.path[0, 0], s.qe[0, iy] - s.path[0, 1]))
    assert np.all(np.abs(s.heading_error) <= np.pi + 1e-12)
    assert not data.free_desired_given  # constant free reference without a value: no command of theta drawn
    labels = {ax.get_ylabel(): ax for page in seg_pages for ax in page.axes}
    pos = labels["|p - p_d| (m)"]
    assert {line.get_label() for line in pos.get_lines()} >= {"usmc", "linear"}
    theta = labels[r"$\theta$ (rad)"]
    assert "command" not in {line.get_label() for line in theta.get_lines()}
    psi = labels[r"$\psi_{r}$ (rad)"]
    assert "command" in {line.get_label() for line in psi.get_lines()}


def test_input_axis_is_clipped_after_the_transient():
    t = np.linspace(0.0, 10.0, 1001)
    u = np.sin(t)[:, None] + np.where(t < 0.1, 50.0, 0.0)[:, None]
    fig, peak = figures.plot_inputs_clipped(t, u, ["u"], ["N"])
    lo, hi = fig.axes[0].get_ylim()
    assert peak == pytest.approx(50.0 + np.sin(0.1), rel=1e-3)  # the largest sample of the transient
    assert -1.3 < lo < -0.9 and 0.9 < hi < 1.3
    _, none = figures.plot_inputs_clipped(t, np.sin(t)[:, None], ["u"], ["N"])
    assert none is None


def test_sweep_results_are_rendered(segbot, tmp_path):
    r, _, _ = segbot
    folder = tmp_path / "sweep"
    folder.mkdir()
    (folder / "summary.json").write_text(json.dumps({"runs": 3, "diverged": 1, "parameter": "m_p"}))
    (folder / "runs.csv").write_text("m_p,verdict,max_theta\n0.9,ok,0.5\n1.0,ok,0.6\n1.1,diverged,1.6\n")
    sweep = read_sweep(folder)
    assert sweep.columns == ("m_p", "verdict", "max_theta") and sweep.rows[2]["verdict"] == "diverged"
    np.testing.assert_array_equal(sweep.column("max_theta"), [0.5, 0.6, 1.6])
    data = collect(replace(r, sweep=sweep))
    labels = [ax.get_xlabel() for page in render_pages(data) for ax in page.axes]
    assert "max_theta" in labels
    with pytest.raises(InputError, match="summary.json"):
        read_sweep(tmp_path)


def test_adaptive_design_plots_the_adaptive_run(cache_home):
    r = run("cart-pole-adaptive", controllers=["usmc", "adaptive"], t_end=2.0)
    data = collect(r)
    assert list(data.series) == ["usmc", "adaptive"]
    assert data.series["adaptive"].controller == "adaptive"
    assert not np.allclose(data.series["adaptive"].q, data.series["usmc"].q)


# --------------------------------------------------------------------------- atomic writing


def test_a_failure_while_writing_leaves_no_file(segbot, tmp_path, monkeypatch):
    import usmc.reports.pdf as pdf_module
    from usmc.reports.pdfwriter import PdfWriter

    _, data, _ = segbot
    quick = [Page(8.27, 11.69) for _ in range(4)]  # stand-ins: only the writing is tested
    monkeypatch.setattr(pdf_module, "render_pages", lambda d: quick)
    calls = {"n": 0}
    original = PdfWriter.add_page

    def failing(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise RuntimeError("disk full (simulated)")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(PdfWriter, "add_page", failing)
    target = tmp_path / "report.pdf"
    with pytest.raises(RuntimeError, match="disk full"):
        write_pdf(data, target)
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []
    target.write_bytes(b"previous report")
    calls["n"] = 0
    with pytest.raises(RuntimeError, match="disk full"):
        write_pdf(data, target)
    assert target.read_bytes() == b"previous report"
    calls["n"] = -100  # no failure: the file is replaced
    write_pdf(data, target)
    assert target.read_bytes().startswith(b"%PDF")
    assert list(tmp_path.iterdir()) == [target]


def test_report_writes_the_appendix_beside_the_pdf(segbot, tmp_path, monkeypatch):
    import usmc.reports.pdf as pdf_module

    r, _, _ = segbot
    monkeypatch.setattr(pdf_module, "render_pages", lambda d: [Page(8.27, 11.69)])
    path = report(r, tmp_path / "seg.pdf")
    assert path.read_bytes().startswith(b"%PDF")
    appendix = json.loads((tmp_path / "seg.dynamics.json").read_text())
    assert appendix["coordinates"] == ["psi_r", "psi_l", "theta"]
    with pytest.raises(InputError, match="does not exist"):
        write_pdf(collect(r), tmp_path / "no" / "such" / "report.pdf")


def test_report_data_is_plain(segbot):
    """No CasADi or sympy object (nor a Model or Design) anywhere in ReportData."""
    import dataclasses

    allowed = (str, int, float, bool, type(None), np.ndarray, np.floating, np.integer, complex)

    def walk(value, where):
        if dataclasses.is_dataclass(value):
            for f in dataclasses.fields(value):
                walk(getattr(value, f.name), f"{where}.{f.name}")
        elif isinstance(value, dict):
            for k, v in value.items():
                walk(k, where)
                walk(v, f"{where}[{k!r}]")
        elif isinstance(value, (list, tuple)):
            for i, v in enumerate(value):
                walk(v, f"{where}[{i}]")
        else:
            assert isinstance(value, allowed), f"{where} is a {type(value)}"
            if isinstance(value, np.ndarray):
                assert value.dtype != object, where

    data = segbot[1]
    assert isinstance(data, ReportData)
    walk(data, "data")


# --------------------------------------------------------------------------- conversion


def _compare(expr_sx, rng, samples=20, rtol=1e-12, sym=None):
    """The sympy form (lambdify) equals the CasADi Function at random points."""
    expr_sx = ca.SX(expr_sx)
    free = ca.symvar(expr_sx)
    fun = ca.Function("f", free, [ca.densify(expr_sx)])
    mat = sx_to_sympy(expr_sx) if sym is None else sym
    symbols = [sp.Symbol(s.name(), real=True) for s in free]
    lam = sp.lambdify(symbols, mat, "numpy")
    for _ in range(samples):
        x = rng.uniform(0.2, 1.5, len(free))
        want = np.array(fun.call([float(v) for v in x])[0], dtype=float)
        got = np.array(lam(*x), dtype=float).reshape(want.shape)
        scale = np.maximum(1.0, np.abs(want))
        assert np.all(np.abs(got - want) <= rtol * scale), (got, want)


@pytest.mark.parametrize("model", ["segbot", "rolling-wheel", "acrobot"])
def test_converter_reproduces_m_c_g_b(model, rng):
    d = get_model(model).dynamics
    for mat in (d.M, d.C, d.G, d.B):
        _compare(mat, rng)


def test_converter_handles_every_elementary_operation(rng):
    x, y = ca.SX.sym("x"), ca.SX.sym("y_dot")
    exprs = [
        ca.sin(x) * ca.cos(y) / ca.tan(x + 1),
        ca.sqrt(x) + ca.exp(-y) - ca.log(x + y),
        x**2.5,
        x**y,
        ca.atan2(y, x),
        ca.fabs(x - y),
        1 / x,
        -x * 2,
        ca.asin(x / 3) + ca.acos(y / 3) + ca.atan(x),
        ca.sinh(x) + ca.cosh(y) + ca.tanh(x),
        ca.fmin(x, y) + ca.fmax(x, y),
        ca.hypot(x, y),
        0.1 * x + 1 / 3.0 * y + 0.75,
    ]
    for e in exprs:
        _compare(e, rng)
    assert sx_to_sympy(ca.SX(0.75))[0, 0] == sp.Rational(3, 4)
    assert sx_to_sympy(1 / 3.0 * x)[0, 0] == x_sym("x") / 3


def x_sym(name):
    return sp.Symbol(name, real=True)


def test_constants_become_rationals_only_when_exact():
    assert constant(0.5) == sp.Rational(1, 2)
    assert constant(2.0) == 2 and constant(2.0).is_Integer
    assert constant(0.1016).is_Float and float(constant(0.1016)) == 0.1016
    assert constant(-1 / 3.0) == sp.Rational(-1, 3)
    assert float(constant(np.pi)) == np.pi
    assert constant(np.pi).is_Float


def test_long_sums_are_truncated_with_a_count():
    xs = sp.symbols("a0:60", real=True)
    e = expression_latex(sp.Add(*xs))
    assert e.omitted == 60 - len(e.terms) > 0
    assert e.latex == ""  # not typeset whole


def test_symbol_names():
    assert symbol_latex("theta") == r"\theta"
    assert symbol_latex("psi_r_dot") == r"\dot{\psi}_{r}"
    assert symbol_latex("m_p") == r"m_{p}"
    assert symbol_latex("I1") == r"I_{1}"
    assert symbol_latex("I_theta") == r"I_{\theta}"
    assert symbol_latex("tau_l") == r"\tau_{l}"
    assert symbol_latex("x_dot") == r"\dot{x}"
    assert symbol_latex("Mm") == "Mm"
    assert display_fractions(r"\frac{a^{\frac{1}{2}}}{b}") == r"\dfrac{a^{\frac{1}{2}}}{b}"


def test_number_format():
    assert number(2.3073033498157547) == "2.307"
    assert number(-32.910000000000004) == "-32.91"
    assert number(-0.0) == "0" and number(1e-20) == "1e-20" and number(None) == "-"
    assert scientific(0.004541628385470602) == "4.54e-03"


# --------------------------------------------------------------------------- figures


def _figure_calls(data) -> list:
    s = data.simulation
    q, qd = s.q[:, 0], s.desired[:, 0]  # the first coordinate against its command
    eig = {"open loop": data.linear.open_loop_eigenvalues, **data.gains["closed_loop_eigenvalues"]}
    return [
        lambda ax: figures.plot_checks(data.checks, ax),
        lambda ax: figures.plot_eigenvalues(eig, ax),
        lambda ax: figures.plot_compare([("usmc", s.t, q)], r"$\psi$ (rad)", ax, desired=(s.t, qd)),
        lambda ax: figures.plot_inputs_clipped(s.t, s.u, [r"\tau_{1}", r"\tau_{2}"], ["N m", "N m"], ax)[0],
        lambda ax: figures.plot_lyapunov(s.t, s.V, ax),
        lambda ax: figures.plot_paths([("usmc", s.qe[:, 0], s.qe[:, 1])], s.path, ax),
    ]


def test_figures_take_an_axes_and_return_its_figure(segbot):
    """The figure functions draw into a matplotlib Axes (notebooks, Run.plot) and into a report
    page's Axes with the same calls; the page's axes agree with matplotlib's on labels, scales and
    autoscaled limits."""
    _, data, _ = segbot
    fig = Figure(layout="constrained")
    axes = fig.subplots(2, 3).ravel()
    results = [draw(ax) for draw, ax in zip(_figure_calls(data), axes)]
    assert all(r is fig for r in results)
    for ax in axes:
        assert ax.get_xlabel()
    assert axes[0].get_xscale() == "log"
    FigureCanvasAgg(fig).draw()  # lays out and renders under Agg without error
    alone = figures.plot_checks(data.checks)
    assert isinstance(alone, Figure) and alone is not fig
    # the same calls on a report page's axes: the same labels, scales and limits, drawn without matplotlib
    page = Page(8.27, 11.69)
    boxes = [(0.8 + 2.5 * (k % 3), 1.0 + 3.0 * (k // 3), 2.0, 2.0) for k in range(6)]
    mine = [Axes(page, b) for b in boxes]
    for draw, ax in zip(_figure_calls(data), mine):
        assert draw(ax) is page
    for a, b in zip(axes, mine):
        assert (a.get_xlabel(), a.get_ylabel(), a.get_xscale(), a.get_yscale()) == (
            b.get_xlabel(),
            b.get_ylabel(),
            b.get_xscale(),
            b.get_yscale(),
        )
    np.testing.assert_allclose(mine[2].get_xlim(), axes[2].get_xlim(), rtol=1e-12)  # data limits, 5 % margins
    np.testing.assert_allclose(mine[2].get_ylim(), axes[2].get_ylim(), rtol=1e-12)
    np.testing.assert_allclose(mine[3].get_ylim(), axes[3].get_ylim(), rtol=1e-12)  # clipped after the transient
    from usmc.reports.pdfwriter import PdfWriter

    content = page.render(PdfWriter())
    assert content.count(b" re W n") == 6  # each axes clips its data to its frame


def test_key_placed_best_avoids_lines_not_only_their_samples():
    """A line whose samples lie outside the view still crosses the top of the axes: the key goes
    to the bottom (matplotlib's "best" counts line crossings too)."""
    from usmc.reports.pdfwriter import PdfWriter

    page = Page(8.27, 11.69)
    ax = Axes(page, (1.0, 1.0, 3.0, 2.0))
    ax.plot([0.0, 1.0], [0.9, 0.9], label="line")
    ax.set_xlim(0.2, 0.8)
    ax.set_ylim(0.0, 1.0)
    key = ax.legend()
    page.render(PdfWriter())
    _, fy, _, fh = ax.frame()
    _, y, _, h = key.placed
    assert y + h < fy + 0.5 * fh  # below the line at 90 % of the height
