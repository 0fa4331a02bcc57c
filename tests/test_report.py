"""PDF reports: data collection, readable expressions, figures, layout and atomic writing."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess

import matplotlib

matplotlib.use("Agg")

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import sympy as sp  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from usmc.errors import InputError  # noqa: E402
from usmc.models import get_model  # noqa: E402
from usmc.reports import figures  # noqa: E402
from usmc.reports.data import ReportData, collect  # noqa: E402
from usmc.reports.expressions import Deadline, constant, simplify_guarded, sx_to_sympy, tree_size  # noqa: E402
from usmc.reports.formatting import number, scientific  # noqa: E402
from usmc.reports.latex import display_fractions, expression_latex, renders, symbol_latex  # noqa: E402
from usmc.reports.layout import overflow  # noqa: E402
from usmc.reports.pdf import comparison_table, render_pages, summary_lines, write_pdf  # noqa: E402

DESIGNS = ("segbot", "rolling-wheel")


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    """ReportData and the written PDF for each design (built once for the module)."""
    folder = tmp_path_factory.mktemp("reports")
    out = {}
    for name in DESIGNS:
        data = collect(name)
        path = write_pdf(data, folder / f"{name}.pdf")
        out[name] = (data, path)
    return out


@pytest.fixture(scope="module")
def pages(reports):
    """The laid-out pages of each report."""
    return {name: render_pages(data) for name, (data, _) in reports.items()}


def _pdf_text(path) -> str:
    pypdf = pytest.importorskip("pypdf")
    text = "\n".join(page.extract_text() or "" for page in pypdf.PdfReader(str(path)).pages)
    return text.replace("\u2212", "-")


def _numbers(value):
    """Every number in a nested list / dict of gains.json."""
    if value is None or isinstance(value, (bool, str)):
        return []
    if isinstance(value, (int, float)):
        return [float(value)]
    if isinstance(value, dict):
        return [x for v in value.values() for x in _numbers(v)]
    return [x for v in value for x in _numbers(v)]


# --------------------------------------------------------------------------- the PDF


@pytest.mark.parametrize("name", DESIGNS)
def test_pdf_text_holds_the_gains_and_every_check(reports, name):
    data, path = reports[name]
    text = _pdf_text(path)
    g = data.gains
    for key in ("Lambda", "Kd", "K_linearized", "sym_Kd_eigenvalues", "K_lqr"):
        for x in _numbers(g.get(key)):
            assert number(x) in text, f"{key} entry {x!r} printed as {number(x)!r} is not in the PDF"
    for pairs in g["closed_loop_eigenvalues"].values():
        for re_, _ in pairs:
            assert number(re_) in text
    for check in data.checks:
        assert check.name in text
        assert scientific(check.value) in text
    assert f"design '{data.design}'" in text
    assert "all 6 checks passed" in text
    assert f"USMC report: {name}" in text


@pytest.mark.parametrize("name", DESIGNS)
def test_every_page_renders(reports, name, tmp_path):
    pypdf = pytest.importorskip("pypdf")
    _, path = reports[name]
    pages = len(pypdf.PdfReader(str(path)).pages)
    assert pages >= 5
    if shutil.which("pdftoppm") is None:
        pytest.skip("pdftoppm (poppler-utils) is not installed")
    done = subprocess.run(
        ["pdftoppm", "-r", "30", "-png", str(path), str(tmp_path / "page")], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert "Error" not in done.stderr
    pngs = sorted(tmp_path.glob("page-*.png"))
    assert len(pngs) == pages
    assert all(p.stat().st_size > 1000 for p in pngs)


@pytest.mark.parametrize("name", DESIGNS)
def test_nothing_crosses_a_page_edge(pages, name):
    for k, page in enumerate(pages[name], 1):
        assert overflow(page) == [], f"page {k}"


def test_summary_says_what_was_synthesised(reports):
    seg, _ = reports["segbot"]
    what, track, gains, checks = summary_lines(seg)
    assert "design 'segbot'" in what and "model 'segbot'" in what
    assert "Tracked" in track and r"\psi_{r}" in track and r"\theta" in track
    assert "explicit" in gains
    assert checks.startswith("Verification: all")
    wheel, _ = reports["rolling-wheel"]
    assert "velocity level" in summary_lines(wheel)[1]


def test_comparison_lists_the_controllers_that_apply(reports):
    seg, _ = reports["segbot"]
    names = [r.controller for r in seg.comparison]
    assert names[:2] == ["usmc", "linear"]
    skipped = {r.controller: r.skipped for r in seg.comparison if r.skipped}
    assert set(skipped) == {"pfl-collocated", "pfl-noncollocated"}  # segbot is not simply underactuated
    header, rows = comparison_table(seg)
    assert header == ["figure", "usmc", "linear"]
    assert rows[0][1] == seg.comparison[0].verdict
    wheel, _ = reports["rolling-wheel"]
    assert "pfl-collocated" in comparison_table(wheel)[0]


def test_report_data_is_plain(reports):
    """No CasADi or sympy object (nor a Model or Design) anywhere in ReportData."""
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

    for data, _ in reports.values():
        assert isinstance(data, ReportData)
        walk(data, "data")


def test_segbot_report_is_fast(reports):
    data, _ = reports["segbot"]
    assert data.timings["readable expressions"] < 25.0  # 15 s budget, plus conversion and typesetting
    assert sum(data.timings.values()) < 60.0


def test_planar_designs_have_an_xy_path(reports):
    for data, _ in reports.values():
        assert data.planar
        s = data.simulation
        assert s.qe.shape == (len(s.t), 2) and s.path.shape == (len(s.t), 2)
        assert np.all(np.isfinite(s.path))


def test_rolling_constraints_and_definitions_are_shown(reports):
    seg, _ = reports["segbot"]
    assert [eq.lhs for eq in seg.constraints] == [r"\dot{X}", r"\dot{Y}"]
    assert r"\cos" in seg.constraints[0].rhs.latex and r"\phi" in seg.constraints[0].rhs.latex
    assert seg.definitions[0].lhs == r"\phi"


# --------------------------------------------------------------------------- atomic writing


def test_a_failure_while_writing_leaves_no_file(reports, tmp_path, monkeypatch):
    from matplotlib.backends.backend_pdf import PdfPages

    import usmc.reports.pdf as pdf_module

    data, _ = reports["rolling-wheel"]
    quick = [Figure(figsize=(8.27, 11.69)) for _ in range(4)]  # stand-ins: only the writing is tested
    monkeypatch.setattr(pdf_module, "render_pages", lambda d: quick)
    calls = {"n": 0}
    original = PdfPages.savefig

    def failing(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise RuntimeError("disk full (simulated)")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(PdfPages, "savefig", failing)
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
    assert list(tmp_path.iterdir()) == [target]

    calls["n"] = -100  # no failure: the file is replaced
    write_pdf(data, target)
    assert target.read_bytes().startswith(b"%PDF")
    assert list(tmp_path.iterdir()) == [target]


def test_a_missing_folder_is_an_input_error(reports, tmp_path):
    data, _ = reports["rolling-wheel"]
    with pytest.raises(InputError, match="does not exist"):
        write_pdf(data, tmp_path / "no" / "such" / "report.pdf")


# --------------------------------------------------------------------------- readable expressions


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


@pytest.mark.parametrize("model", ["segbot", "rolling-wheel", "cart-pole", "acrobot"])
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


@pytest.mark.parametrize("name", DESIGNS)
def test_shown_expressions_equal_the_derived_ones(reports, name, rng):
    """Every entry of M, C, G, B as printed (its sympy text, definitions substituted back)
    evaluates to the model's own matrices at random points."""
    data, _ = reports[name]
    model = get_model(data.model)
    d = model.dynamics
    defs = {sp.Symbol(k, real=True): sx_to_sympy(v)[0, 0] for k, v in model.symbols.definitions.items()}
    names = list(model.state) + list(model.parameters) + list(model.symbols.definitions)
    local = {s: sp.Symbol(s, real=True) for s in names}
    for key in ("M", "C", "G", "B"):
        shown = data.matrices[key]
        rows, cols = shown.shape
        sym = sp.Matrix(rows, cols, lambda i, j: sp.sympify(shown.entries[i][j].text, locals=local).subs(defs))
        assert all(e.status != "time limit" for row in shown.entries for e in row)
        _compare(getattr(d, key), rng, samples=8, rtol=1e-10, sym=sym)


def test_segbot_matrices_are_simplified(reports):
    data, _ = reports["segbot"]
    M = data.matrices["M"]
    assert M.symmetric
    assert M.entries[2][2].text in ("I2 + h_c**2*m_p", "h_c**2*m_p + I2")
    assert "cos(theta)" in M.entries[0][2].text
    for row in data.matrices["C"].entries:
        for e in row:
            assert e.status in ("simplified", "unchanged") and e.size < 200 and e.omitted == 0


def test_every_typeset_string_parses_in_mathtext(reports):
    for data, _ in reports.values():
        for mat in data.matrices.values():
            for row in mat.entries:
                for e in row:
                    for tex in [e.latex, e.prefix + "x" + e.suffix if e.prefix else "", *e.terms]:
                        if tex:
                            assert renders(display_fractions(tex)), tex
        for name in data.latex_names.values():
            assert renders(name), name


def test_simplification_respects_its_deadline():
    x, y = sp.symbols("x y", real=True)
    expr = (sp.sin(x) ** 2 + sp.cos(x) ** 2) * (x + y) ** 3
    late = simplify_guarded(expr, Deadline(0.0))
    assert late.status == "time limit" and late.expr == expr
    done = simplify_guarded(expr, Deadline(10.0), kinematic=[x])
    assert done.status == "simplified"
    assert sp.simplify(done.expr - (x + y) ** 3) == 0
    assert tree_size(done.expr) < tree_size(expr)


def test_size_guard_skips_huge_entries():
    x = sp.Symbol("x", real=True)
    result = simplify_guarded(sp.sin(x) ** 2 + sp.cos(x) ** 2, Deadline(10.0), nodes=10**6)
    assert result.status == "too large"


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


def test_figures_take_an_axes_and_return_its_figure(reports):
    data, _ = reports["rolling-wheel"]
    s = data.simulation
    fig = Figure(layout="constrained")
    axes = fig.subplots(2, 3).ravel()
    results = [
        figures.plot_checks(data.checks, axes[0]),
        figures.plot_eigenvalues(
            {"open loop": data.linear.open_loop_eigenvalues, **data.gains["closed_loop_eigenvalues"]}, axes[1]
        ),
        figures.plot_tracking(s.t, s.q[:, 0], s.desired[:, 0], r"\psi", "rad", axes[2]),
        figures.plot_inputs(s.t, s.u, [r"\tau_{1}", r"\tau_{2}"], ["N m", "N m"], axes[3]),
        figures.plot_lyapunov(s.t, s.V, axes[4]),
        figures.plot_path(s.qe[:, 0], s.qe[:, 1], s.path, axes[5]),
    ]
    assert all(r is fig for r in results)
    for ax in axes:
        assert ax.get_xlabel()
    assert axes[0].get_xscale() == "log"
    FigureCanvasAgg(fig).draw()  # lays out and renders under Agg without error
    alone = figures.plot_checks(data.checks)
    assert isinstance(alone, Figure) and alone is not fig
