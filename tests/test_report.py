"""Reports: a Run rendered as a Typst document, deterministic and readable; readable
expressions; figures cached by content; atomic writing with the umask's modes."""

from __future__ import annotations

import io
import json
import os
import re
import stat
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
from typer.testing import CliRunner  # noqa: E402

from usmc.errors import InputError  # noqa: E402
from usmc.models import get_model  # noqa: E402
from usmc.models.symbolic import constant, sx_to_sympy  # noqa: E402
from usmc.reports import dynamics as dyn  # noqa: E402
from usmc.reports import figures  # noqa: E402
from usmc.reports.data import ReportData, collect  # noqa: E402
from usmc.reports.formatting import number, scientific  # noqa: E402
from usmc.reports.pdf import comparison_table, compile_pdf, report, report_files  # noqa: E402
from usmc.reports.render import Figures  # noqa: E402
from usmc.reports.typstmath import expression_typst, symbol_typst, to_typst  # noqa: E402
from usmc.synth.run import read_sweep, run  # noqa: E402

#: The report's numbered sections, in order.
SECTIONS = ("Model", "Verification", "Linearisation and controllability", "Synthesis", "Simulation")
REPORTS = Path(__file__).resolve().parents[1] / "usmc" / "reports"


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def cache_home(tmp_path_factory):
    """A private user cache folder for this module (expressions and figures start empty)."""
    mp = pytest.MonkeyPatch()
    folder = tmp_path_factory.mktemp("cache")
    mp.setenv("USMC_CACHE_DIR", str(folder))
    yield folder
    mp.undo()


@pytest.fixture(scope="module")
def segbot(cache_home):
    """The segbot Run, its report data and its report files (built once for the module)."""
    r = run("segbot")
    files = report_files(r, with_source=True)
    return r, replace(collect(r), appendix_name="dynamics.json"), files


def _reader(data: bytes):
    pypdf = pytest.importorskip("pypdf")
    return pypdf.PdfReader(io.BytesIO(data))


def _pdf_pages(data: bytes) -> list[str]:
    return [(p.extract_text() or "").replace("\u2212", "-") for p in _reader(data).pages]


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
    labels, marked = comparison_table(data, markup=True)
    assert len(marked) == len(rows) and [len(r) for r in marked] == [len(r) for r in rows]
    assert [r[1:] for r in rows] == [[c.replace("\\", "") for c in r[1:]] for r in marked]


@pytest.mark.slow
def test_synthesize_report_matches_once_and_prints_gains_json(tmp_path, monkeypatch, cache_home):
    """``synthesize --report`` solves the gain match as often as ``synthesize`` alone (once), and
    the PDF prints the numbers of gains.json."""
    from usmc.cli import app
    from usmc.synth.design.loader import load_design
    from usmc.synth.gains import match
    from usmc.synth.pipeline import synthesize

    created = {"n": 0}
    original = match.match_gains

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
    monkeypatch.setattr(match, "match_gains", counting)
    synthesize(load_design(str(design)))
    alone = created["n"]
    assert alone == 1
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


# --------------------------------------------------------------------------- the document


def test_pdf_text_holds_the_gains_verdicts_and_section_titles(segbot):
    r, data, files = segbot
    text = "\n".join(_pdf_pages(files["report.pdf"]))
    _assert_gains_printed(text, r.synthesis.gains_json())
    for v in data.verdicts:
        assert v.question in text and v.answer in text
    for title in SECTIONS:
        assert title in text
    for c in data.checks:
        assert c.name in text and scientific(c.value) in text


def test_outline_has_one_entry_per_section_and_verdicts_link_to_them(segbot):
    reader = _reader(segbot[2]["report.pdf"])
    top = [e for e in reader.outline if not isinstance(e, list)]
    assert [e.title.split(" ", 1)[1] if e.title[0].isdigit() else e.title for e in top] == list(SECTIONS)
    links = [a.get_object() for a in reader.pages[0].get("/Annots", []) if a.get_object().get("/Subtype") == "/Link"]
    assert len(links) >= len(segbot[1].verdicts)  # one link per verdict question (and the contents)


def test_same_report_twice_byte_identical_also_under_load(segbot, tmp_path, monkeypatch):
    """A second report with empty caches (every expression simplified and every figure drawn
    again) and a busy process beside it has the same bytes."""
    r, _, first = segbot
    monkeypatch.setenv("USMC_CACHE_DIR", str(tmp_path / "cold"))
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        second = report_files(r, with_source=True)
    finally:
        busy.kill()
        busy.wait()
    assert set(first) == set(second)
    for name in first:
        assert first[name] == second[name], name
    assert b"CreationDate" not in first["report.pdf"] and b"<dc:date>" not in first["report.pdf"]


def test_figures_are_cached_by_content(cache_home, tmp_path, monkeypatch):
    monkeypatch.setenv("USMC_CACHE_DIR", str(tmp_path / "figs"))
    t = np.linspace(0.0, 1.0, 50)
    a = Figures()
    p1 = a.add(figures.plot_lyapunov, t, np.exp(-t))
    assert a.drawn == 1 and p1.startswith("figures/") and p1.endswith(".svg")
    svg = a.files[p1.split("/")[1]]
    assert b"<dc:date>" not in svg and b"usmc" in svg
    b = Figures()
    assert b.add(figures.plot_lyapunov, t, np.exp(-t)) == p1 and b.drawn == 0  # taken from the cache
    assert b.files == a.files
    p2 = b.add(figures.plot_lyapunov, t, np.exp(-2 * t))
    assert p2 != p1 and b.drawn == 1
    assert Figures(use_cache=False).add(figures.plot_lyapunov, t, np.exp(-t)) == p1


def test_source_recompiles_to_the_same_pdf(segbot, tmp_path):
    """report.typ and its figures beside the PDF are the whole document: Typst alone makes the same PDF."""
    import typst

    files = segbot[2]
    for name, body in files.items():
        path = tmp_path / name
        path.parent.mkdir(exist_ok=True)
        path.write_bytes(body if isinstance(body, bytes) else body.encode())
    pdf = typst.compile(str(tmp_path / "report.typ"), ignore_system_fonts=True)
    assert pdf == files["report.pdf"]


def test_report_writes_files_with_the_umask_mode(segbot, tmp_path):
    r = segbot[0]
    old = os.umask(0o022)
    try:
        path = report(r, tmp_path / "seg.pdf", with_source=True)
    finally:
        os.umask(old)
    written = [p for p in tmp_path.rglob("*") if p.is_file()]
    names = {p.relative_to(tmp_path).as_posix() for p in written}
    assert {"seg.pdf", "seg.dynamics.json", "seg.typ"} <= names and any(n.startswith("seg.figures/") for n in names)
    for p in written:
        assert stat.S_IMODE(p.stat().st_mode) == 0o644, p
    assert path.read_bytes().startswith(b"%PDF")  # its text names seg.dynamics.json, not dynamics.json
    appendix = json.loads((tmp_path / "seg.dynamics.json").read_text())
    assert appendix["coordinates"] == ["psi_r", "psi_l", "theta"]
    assert "typst" in appendix["matrices"]["M"][0][0]
    with pytest.raises(InputError, match="does not exist"):
        report(r, tmp_path / "no" / "such" / "report.pdf")


def test_cache_entries_have_the_umask_mode(tmp_path, monkeypatch):
    from usmc import cache
    from usmc.writing import write_file

    monkeypatch.setenv("USMC_CACHE_DIR", str(tmp_path / "c"))
    old = os.umask(0o027)
    try:
        entry = cache.store("figures", cache.key("x") + ".svg", b"<svg/>")
        out = write_file(tmp_path / "f.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(entry.stat().st_mode) == 0o640 and stat.S_IMODE(out.stat().st_mode) == 0o640
    assert cache.load("figures", entry.name) == b"<svg/>"
    assert cache.load("figures", "missing.svg") is None


def test_a_failure_while_compiling_leaves_no_file(segbot, tmp_path, monkeypatch):
    import usmc.reports.pdf as pdf_module

    r = segbot[0]
    target = tmp_path / "report.pdf"
    target.write_bytes(b"previous report")

    def failing(typ, files):
        raise RuntimeError("disk full (simulated)")

    monkeypatch.setattr(pdf_module, "compile_pdf", failing)
    with pytest.raises(RuntimeError, match="disk full"):
        report(r, target)
    assert target.read_bytes() == b"previous report"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.pdf"]


def test_broken_typst_is_an_error_naming_the_source():
    with pytest.raises(RuntimeError, match="did not compile"):
        compile_pdf("#unknown-function()", {})


def test_sweep_results_are_rendered(segbot, tmp_path):
    r, _, _ = segbot
    folder = tmp_path / "sweep"
    folder.mkdir()
    (folder / "summary.json").write_text(json.dumps({"runs": 3, "diverged": 1, "parameter": "m_p"}))
    (folder / "runs.csv").write_text("m_p,verdict,max_theta\n0.9,ok,0.5\n1.0,ok,0.6\n1.1,diverged,1.6\n")
    sweep = read_sweep(folder)
    assert sweep.columns == ("m_p", "verdict", "max_theta") and sweep.rows[2]["verdict"] == "diverged"
    data = collect(replace(r, sweep=sweep))
    text = "\n".join(_pdf_pages(report_files(replace(r, sweep=sweep))["report.pdf"]))
    assert "Parameter sweep" in text and "ci95" not in text
    assert data.sweep.rows[2]["max_theta"] == 1.6
    with pytest.raises(InputError, match="summary.json"):
        read_sweep(tmp_path)


def test_a_grid_sweep_shows_the_survival_of_each_controller(segbot, tmp_path):
    """A 2-D initial state sweep: the map of each controller is the share of its runs that
    survived at each grid point (counted here from the rows), one panel per controller."""
    from usmc.reports.simulation import sweep_section

    r, data, _ = segbot
    folder = tmp_path / "grid"
    folder.mkdir()
    entry = {"runs": 4, "successes": 3, "success_fraction": 0.75, "boundaries": {"theta": {"lower": -0.1}}}
    summary = {"runs": 8, "sweep": {"grid": ["theta=-0.2:0.2:2", "psi_r=0:1:2"], "t_end": 2.0}}
    summary["controllers"] = {"usmc": entry, "linear": dict(entry, successes=1, success_fraction=0.25)}
    (folder / "summary.json").write_text(json.dumps(summary))
    verdicts = {"usmc": ["ok", "ok", "ok", "diverged"], "linear": ["ok", "diverged", "unstable", "diverged"]}
    points = [(-0.2, 0.0), (0.2, 0.0), (-0.2, 1.0), (0.2, 1.0)]
    lines = ["run,controller,theta,psi_r,verdict"]
    lines += [f"{k},{c},{x},{y},{v[k]}" for c, v in verdicts.items() for k, (x, y) in enumerate(points)]
    (folder / "runs.csv").write_text("\n".join(lines) + "\n")
    sweep = read_sweep(folder)
    assert sweep.grid() == [("theta", -0.2, 0.2, 2), ("psi_r", 0.0, 1.0, 2)]
    xs, ys, grid = sweep.survival_map("linear", ["theta", "psi_r"])
    assert xs == [-0.2, 0.2] and ys == [0.0, 1.0]
    np.testing.assert_array_equal(grid, [[1.0, 0.0], [0.0, 0.0]])  # only (-0.2, 0) survived
    figs = Figures(use_cache=False)
    markup = sweep_section(replace(data, sweep=sweep), figs)
    assert "Initial state sweep" in markup and figs.drawn == 2
    assert "3 of 4" in markup and "1 of 4" in markup and "\\-0.1 \\/ \\-" in markup


def test_an_unstable_run_says_why(segbot):
    """The verdict "unstable" (a bounded run of a loop unstable at its rate): no time of
    divergence, the reason on the first page and in the simulation section."""
    from usmc.reports.data import verdict_rows
    from usmc.reports.pdf import files_of

    r, data, _ = segbot
    why = "the sampled loop is unstable at 20 Hz (spectral radius 1.31)"
    s = replace(data.series["usmc"], verdict="unstable", t_diverged=None, reason=why)
    series = {**data.series, "usmc": s}
    assert s.outcome == f"unstable: {why}"
    rows = verdict_rows(r, data.checks, series)
    tracks = rows[-1]
    assert tracks.question.startswith("tracks") and tracks.answer == "no" and not tracks.good
    assert tracks.detail == f"unstable: {why}"
    unstable = replace(data, series=series, verdicts=rows)
    text = " ".join(" ".join(_pdf_pages(files_of(unstable)["report.pdf"])).split())
    assert text.count("unstable: the sampled loop is unstable at 20 Hz") >= 2  # verdicts and section 5


def test_survival_figures_of_a_grid_sweep(tmp_path):
    """A 2-D grid: the map's colours are the survival of each point; a 1-D grid: a verdict per value."""
    from matplotlib.figure import Figure

    xs, ys = [0.0, 0.1, 0.2], [0.0, 1.0]
    grid = np.array([[1.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    ax = Figure().add_subplot()
    figures.plot_survival_map(xs, ys, grid, ("theta", "psi_r"), nominal=(0.0, 0.0), ax=ax)
    mesh = ax.collections[0]
    np.testing.assert_array_equal(np.asarray(mesh.get_array()).reshape(2, 3), grid)
    assert ax.get_legend() is not None and ax.get_legend().get_bbox_to_anchor().y0 >= ax.bbox.y1 - 1
    ax = Figure().add_subplot()
    figures.plot_survival_line([0.0, 0.1, 0.2], [1.0, 1.0, 0.0], "theta", nominal=0.0, bounds=(0.15,), ax=ax)
    dots = [c for c in ax.collections if len(c.get_offsets())]
    assert sorted(len(c.get_offsets()) for c in dots) == [1, 2]
    assert any(np.allclose(line.get_xdata(), 0.15) for line in ax.get_lines())


def test_sampled_eigenvalues_are_drawn_against_the_unit_circle():
    from matplotlib.figure import Figure

    ax = Figure().add_subplot()
    figures.plot_sampled_eigenvalues(100.0, [[0.5, 0.2], [0.5, -0.2], [-1.2, 0.0]], ax=ax)
    circle = ax.get_lines()[0]
    np.testing.assert_allclose(np.hypot(circle.get_xdata(), circle.get_ydata()), 1.0, atol=1e-12)
    inside, outside = [c.get_offsets() for c in ax.collections[:2]]
    assert len(inside) == 2 and np.allclose(outside, [[-1.2, 0.0]])


def test_the_report_names_the_integration_and_the_lqr_target(segbot):
    from usmc.reports.simulation import integration_text

    _, data, files = segbot
    text = " ".join(" ".join(_pdf_pages(files["report.pdf"])).split())
    assert data.sample_rate is None and "CVODES" in integration_text(data) and "CVODES" in text
    sampled = replace(data, sample_rate=200.0)
    assert "200 Hz with a zero-order hold" in integration_text(sampled)
    assert "z-plane" in text  # the sampled loop's eigenvalues are drawn


@pytest.mark.slow
@pytest.mark.parametrize("design", __import__("usmc.synth.design.loader", fromlist=["x"]).builtin_designs())
def test_a_report_of_every_builtin_design_compiles(design, cache_home):
    from usmc.synth.design.loader import load_design

    r = run(load_design(design), t_end=1.0)
    files = report_files(r)
    reader = _reader(files["report.pdf"])
    assert len(reader.pages) >= 5
    assert len([e for e in reader.outline if not isinstance(e, list)]) == len(SECTIONS)


def test_legends_sit_outside_the_data(segbot):
    """Every key is placed above its axes (bbox anchored at the axes' top or higher)."""
    from matplotlib.figure import Figure

    s = segbot[1].simulation
    fig = Figure(layout="constrained")
    ax = fig.add_subplot()
    figures.plot_compare([("usmc", s.t, s.q[:, 0]), ("linear", s.t, s.q[:, 1])], "q", ax=ax)
    fig.canvas.draw()
    legend = ax.get_legend().get_window_extent()
    assert legend.y0 >= ax.get_window_extent().y1 - 0.5


def test_reports_package_is_at_most_2500_lines():
    lines = sum(len(p.read_text().splitlines()) for p in REPORTS.glob("*") if p.suffix in (".py", ".typ"))
    assert lines <= 2500, lines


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


def test_symbol_names():
    assert symbol_typst("theta") == "theta"
    assert symbol_typst("psi_r_dot") == "dot(psi)_r"
    assert symbol_typst("m_p") == "m_p"
    assert symbol_typst("I1") == "I_1"
    assert symbol_typst("I_theta") == "I_theta"
    assert symbol_typst("x_ddot") == "dot.double(x)"
    assert symbol_typst("Mm") == 'italic("Mm")'
    assert symbol_typst("l_cm") == 'l_("cm")'


def test_typst_printer_forms():
    x, y = sp.symbols("theta m_p", real=True)
    assert to_typst(sp.sin(x) ** 2) == "sin^2 (theta)"
    assert to_typst(y * sp.cos(x) / 2) == "frac(m_p cos(theta), 2)"
    assert to_typst(-x + y) in ("m_p - theta", "-theta + m_p")
    assert to_typst(sp.sqrt(x)) == "sqrt(theta)"
    assert to_typst(1 / (x + y)) == "frac(1, theta + m_p)" or to_typst(1 / (x + y)) == "frac(1, m_p + theta)"
    assert to_typst(sp.atan2(x, y)) == 'op("atan2")(theta, m_p)'


def test_every_typeset_entry_compiles_and_reads_as_its_value(segbot):
    """Each entry of M, C, G, B as Typst compiles, and the PDF's text of an entry holds its symbols."""
    _, data, _ = segbot
    parts = []
    for mat in list(data.matrices.values()) + [data.coriolis]:
        for row in mat.entries:
            for e in row:
                parts.append(f"$ {e.typst} $")
    parts += [f"${v}$" for v in data.symbols.values()]
    pdf = compile_pdf("\n\n".join(p for p in parts if p), {})
    text = " ".join(_pdf_pages(pdf))
    assert "cos" in text and "sin" in text and "𝜃" in text


def test_long_sums_are_truncated_with_a_count():
    xs = sp.symbols("a0:60", real=True)
    e = expression_typst(sp.Add(*xs))
    kept = sp.Add(*xs).as_ordered_terms()[: 60 - e.omitted]
    assert e.omitted > 0 and e.typst == " + ".join(map(to_typst, kept)) + f' + dots.h "({e.omitted} more terms)"'
    assert e.latex == ""  # not complete


def test_expression_cache_is_keyed_by_the_model(cache_home, segbot):
    from usmc import cache

    model = get_model("segbot")
    key = dyn.model_key(model)
    path = cache.entry("expressions", f"{key}.json")
    assert path.is_file()  # written by the fixture's report
    again = dyn.readable_dynamics(model)
    assert again == dyn.readable_dynamics(model, use_cache=False)  # the cached form is the computed one
    heavier = model.with_parameters({"m_p": 2.0})
    assert dyn.model_key(heavier) == key  # parameters stay symbolic: same equations, same key
    assert dyn.model_key(get_model("rolling-wheel")) != key
    path.write_text("{not json")
    assert dyn.readable_dynamics(model) == again  # a damaged cache file is recomputed and replaced
    assert json.loads(path.read_text())["key"] == key


def test_adaptive_design_plots_the_adaptive_run(cache_home):
    r = run("cart-pole-adaptive", controllers=["usmc", "adaptive"], t_end=2.0)
    data = collect(r)
    assert list(data.series) == ["usmc", "adaptive"]
    assert data.series["adaptive"].controller == "adaptive"
    assert not np.allclose(data.series["adaptive"].q, data.series["usmc"].q)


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
