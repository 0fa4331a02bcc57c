"""Sweeps at scale: batched compiled runs, bisected boundaries, quasi-random samples, volume
fractions, and the in-process path of small sweeps."""

from __future__ import annotations

import math
import shutil
from dataclasses import replace

import numpy as np
import pytest

from usmc import jsonio
from usmc.synth.design.loader import load_design
from usmc.synth.pipeline import synthesize
from usmc.synth.run import simulate
from usmc.synth.sim.compiled import BATCH
from usmc.synth.sim.sweep import Axis, SweepSpec, Vary, columns, csv_lines, plan, read_runs, run_one, sobol_points
from usmc.synth.sim.sweep_refine import rounds
from usmc.synth.sim.sweep_run import IN_PROCESS_RUNS, execute
from usmc.synth.sim.sweep_summary import nominal_metric_names

pytestmark = [pytest.mark.compiler, pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")]


def _with_gains(spec: SweepSpec) -> SweepSpec:
    syn = synthesize(load_design(spec.design).with_plant_parameters(dict(spec.parameters)), strict=False)
    return replace(spec, gains={"Lambda": syn.Lambda.tolist(), "Kd": syn.Kd.tolist()})


@pytest.mark.parametrize(
    "spec",
    [
        # two controllers, runs that diverge at different instants, more runs than one batch
        SweepSpec(
            "segbot-holonomic",
            grid=(Axis("theta", -1.5, 1.5, 9), Axis("theta_dot", -4.0, 4.0, 5)),
            controllers=("usmc", "linear"),
            t_end=2.0,
        ),
        # plant parameters drawn per run, the adaptive law's own state
        SweepSpec(
            "cart-pole-adaptive",
            vary=(Vary("Mm", "uniform", 5.0, 28.0),),
            samples=6,
            controllers=("adaptive",),
            t_end=3.0,
        ),
    ],
    ids=["segbot-grid", "cart-pole-vary"],
)
def test_chunked_rows_equal_unchunked_rows_bit_for_bit(tmp_path, spec):
    """runs.csv of a sweep (batched calls of the compiled loop, several chunks) is the file of
    the same runs simulated one by one by the single-run compiled loop, to the last digit."""
    execute(spec, tmp_path / "chunked", workers=0, chunk_runs=BATCH + 7)
    text = (tmp_path / "chunked" / "runs.csv").read_text()
    full = _with_gains(spec)
    runs = plan(full, load_design(spec.design))
    rows = [run_one(full, r) for r in runs]
    cols = columns(full, nominal_metric_names(full))
    assert text == csv_lines(cols, [dict(zip(cols, cols)), *rows])
    verdicts = {r["verdict"] for r in rows}
    assert "ok" in verdicts and len(verdicts) > 1  # both kinds of run inside the batches


def test_refine_brackets_are_bisected_to_the_tolerance_with_the_stated_run_count(tmp_path):
    """Each bracket ends no wider than the tolerance with its inside run surviving and its
    outside run failing (checked by single compiled runs), after ceil(log2(step / tol)) runs."""
    spec = SweepSpec("segbot-holonomic", grid=(Axis("theta", -1.5, 1.5, 13),), t_end=5.0, refine=0.01)
    s = execute(spec, tmp_path / "r", workers=0)
    ref = s["refined"]
    assert len(ref["points"]) == 2
    assert ref["runs"] == 2 * rounds(0.25, 0.01) == 10
    full = _with_gains(spec)
    for p in ref["points"]:
        inside, outside = p["bracket"]
        assert abs(outside - inside) <= 0.01
        assert p["boundary"] == pytest.approx(0.5 * (inside + outside), abs=0)
        one = lambda v: run_one(full, {"run": 0, "controller": "usmc", "theta": v})["verdict"]
        assert (one(inside), one(outside)) == ("ok", "diverged")
    saved = jsonio.loads_strict((tmp_path / "r" / "summary.json").read_text())
    assert saved["refined"]["points"] == ref["points"]


@pytest.mark.slow
def test_refine_agrees_with_a_fine_grid_with_ten_times_fewer_runs(tmp_path):
    """segbot-holonomic's lean boundary: --refine 1e-3 on a 13-point grid against a 3001-point
    grid (step 1e-3 rad): each refined boundary lies in the fine grid's bracket widened by one
    step, with >= 10x fewer runs (measured: 13 + 16 = 29 runs against 3001)."""
    coarse = SweepSpec("segbot-holonomic", grid=(Axis("theta", -1.5, 1.5, 13),), t_end=5.0, refine=1e-3)
    s = execute(coarse, tmp_path / "coarse", workers=0)
    fine = SweepSpec("segbot-holonomic", grid=(Axis("theta", -1.5, 1.5, 3001),), t_end=5.0)
    execute(fine, tmp_path / "fine", workers=0)
    _, rows = read_runs(tmp_path / "fine" / "runs.csv")
    theta = np.array([float(r["theta"]) for r in rows])
    ok = np.array([r["verdict"] == "ok" for r in rows])
    change = np.flatnonzero(ok[1:] != ok[:-1])
    assert len(change) == 2  # one interval of survival
    step = 1e-3
    pts = sorted(p["boundary"] for p in s["refined"]["points"])
    for b, k in zip(pts, change):
        lo, hi = theta[k], theta[k + 1]
        assert lo - step <= b <= hi + step, (b, lo, hi)
    n_refine = s["refined"]["grid_runs"] + s["refined"]["runs"]
    assert n_refine == 13 + 2 * rounds(0.25, 1e-3) == 29
    assert 10 * n_refine <= len(rows)


def test_sobol_volume_fraction_agrees_with_the_bisected_interval(tmp_path):
    """A 1-D quasi-random sweep of the lean: the survival interval's length over the range, from
    the bisected boundary (to 1e-4 rad), lies within 4 standard errors of the randomised-QMC
    estimate; the standard error is that of the 8 block means."""
    refine = SweepSpec("segbot-holonomic", grid=(Axis("theta", -1.5, 1.5, 13),), t_end=5.0, refine=1e-4)
    pts = sorted(p["boundary"] for p in execute(refine, tmp_path / "r", workers=0)["refined"]["points"])
    exact = (pts[1] - pts[0]) / 3.0
    spec = SweepSpec("segbot-holonomic", grid=(Axis("theta", -1.5, 1.5, 0),), samples=256, sobol=True, t_end=5.0)
    s = execute(spec, tmp_path / "q", workers=0)
    vf = s["volume_fraction"]
    _, rows = read_runs(tmp_path / "q" / "runs.csv")
    blocks = np.array([r["verdict"] == "ok" for r in rows], dtype=float).reshape(8, 32).mean(axis=1)
    assert vf["estimate"] == pytest.approx(blocks.mean(), abs=1e-15)
    assert vf["standard_error"] == pytest.approx(blocks.std(ddof=1) / math.sqrt(8), rel=1e-12)
    assert 0 < vf["standard_error"] < 0.02
    assert abs(vf["estimate"] - exact) <= 4 * vf["standard_error"]
    assert "QMC" in vf["method"]
    assert (tmp_path / "q" / "roa.png").read_bytes()[:4] == b"\x89PNG"


def test_sobol_points_cover_the_box_and_parameters_by_their_quantiles():
    spec = SweepSpec(
        "segbot-holonomic",
        grid=(Axis("theta", -1.0, 1.0, 0), Axis("theta_dot", -2.0, 2.0, 0)),
        vary=(Vary("m_p", "normal", 1.0, 0.1),),
        samples=64,
        sobol=True,
        seed=3,
    )
    p = sobol_points(spec)
    assert p.shape == (64, 3)
    assert np.all(np.abs(p[:, 0]) <= 1.0) and np.all(np.abs(p[:, 1]) <= 2.0)
    # a scrambled Sobol' block in [0, 1)^d has exactly one point per 1/8 strip in each axis
    for b in range(8):
        u = (p[b * 8 : (b + 1) * 8, 0] + 1.0) / 2.0
        assert sorted(np.floor(u * 8).astype(int)) == list(range(8))
    assert np.mean(p[:, 2]) == pytest.approx(1.0, abs=0.01)
    assert np.std(p[:, 2]) == pytest.approx(0.1, rel=0.1)
    assert np.array_equal(p, sobol_points(spec))  # deterministic in the seed
    assert not np.array_equal(p, sobol_points(replace(spec, seed=4)))


def test_grid_volume_fraction_bounds_contain_the_interval_share(tmp_path):
    """A 1-D grid: the fraction of cells wholly inside <= the share of the bisected survival
    interval <= the fraction of cells touching it."""
    spec = SweepSpec("segbot-holonomic", grid=(Axis("theta", -1.5, 1.5, 13),), t_end=5.0, refine=1e-3)
    s = execute(spec, tmp_path / "g", workers=0)
    pts = sorted(p["boundary"] for p in s["refined"]["points"])
    share = (pts[1] - pts[0]) / 3.0
    vf = s["volume_fraction"]
    assert vf["cells_inside"] == pytest.approx(9 / 12) and vf["cells_touching"] == pytest.approx(11 / 12)
    assert vf["cells_inside"] <= share <= vf["cells_touching"]
    assert vf["estimate"] == pytest.approx(10 / 13)


def test_four_dimensional_grid_summary_and_projections(tmp_path):
    spec = SweepSpec(
        "segbot-holonomic",
        grid=(
            Axis("theta", -1.5, 1.5, 4),
            Axis("theta_dot", -2.0, 2.0, 3),
            Axis("psi", -0.5, 0.5, 2),
            Axis("psi_dot", -1.0, 1.0, 2),
        ),
        t_end=1.0,
    )
    s = execute(spec, tmp_path / "g4", workers=0)
    _, rows = read_runs(tmp_path / "g4" / "runs.csv")
    assert len(rows) == 48 == s["runs"]
    ok = sum(r["verdict"] == "ok" for r in rows)
    assert s["volume_fraction"]["estimate"] == pytest.approx(ok / 48)
    assert (tmp_path / "g4" / "roa.png").read_bytes()[:4] == b"\x89PNG"


def test_small_sweeps_run_in_process(tmp_path):
    """A 30-run sweep with no workers or scheduler given starts no cluster."""
    spec = SweepSpec("segbot-holonomic", grid=(Axis("theta", -1.0, 1.0, 30),), t_end=2.0)
    s = execute(spec, tmp_path / "small")
    assert s["execution"]["where"] == "in process" and 30 <= IN_PROCESS_RUNS
    assert s["execution"]["runs_computed"] == 30 and s["execution"]["runs_kept"] == 0
    # the nominal run of the sweep is the run ``usmc simulate --method compiled`` gives
    d = load_design("segbot-holonomic")
    alone = simulate(d, "usmc", t_end=2.0, initial={"theta": -1.0}, method="compiled")
    _, rows = read_runs(tmp_path / "small" / "runs.csv")
    assert rows[0]["verdict"] == alone.verdict
    assert float(rows[0]["metric.max_abs.psi"]) == alone.metrics["max_abs"]["psi"]


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--grid", "theta=-1:1:5", "--refine", "0.01", "--vary", "m_p=uniform:1:2", "--samples", "2"], "refine"),
        (["--grid", "theta=-1:1", "--samples", "100", "--sobol"], "multiple of 8"),
        (["--grid", "theta=-1:1"], "quasi-random"),
        (["--grid", "theta=-1:1:5", "--refine", "-1"], "positive"),
    ],
)
def test_bad_sweep_options_exit_2_with_one_line(tmp_path, args, fragment):
    from typer.testing import CliRunner

    from usmc.cli import app

    res = CliRunner().invoke(app, ["sweep", "segbot-holonomic", *args, "--out", str(tmp_path / "x")])
    assert res.exit_code == 2, res.output
    msg = res.output.strip()
    assert fragment in msg and len(msg.splitlines()) == 1 and "Traceback" not in msg
    assert not (tmp_path / "x").exists()
