"""Sweeps: Dask against one-by-one runs, resume, regions of attraction, Monte-Carlo robustness."""

from __future__ import annotations

import shutil

import pytest

from usmc import jsonio
from usmc.synth.design.loader import load_design
from usmc.synth.run import simulate
from usmc.synth.sim.sweep import Axis, SweepSpec, Vary, read_runs, run_one
from usmc.synth.sim.sweep_run import execute
from usmc.synth.sim.sweep_summary import wilson

pytestmark = [pytest.mark.compiler, pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")]

HOLO = SweepSpec("segbot-holonomic", grid=(Axis("theta", -1.5, 1.5, 13),), controllers=("usmc", "linear"), t_end=5.0)


def _metrics(row):
    return {k: row[k] for k in row if k.startswith("metric.")}


def test_local_cluster_equals_runs_one_by_one(tmp_path):
    spec = SweepSpec("segbot-holonomic", grid=(Axis("theta", -1.4, 1.4, 8),), controllers=("usmc",), t_end=2.0)
    execute(spec, tmp_path / "dask", workers=2, chunk_runs=3)
    _, rows = read_runs(tmp_path / "dask" / "runs.csv")
    assert [int(r["run"]) for r in rows] == list(range(8))
    for r in rows:
        planned = {"run": int(r["run"]), "controller": r["controller"], "theta": float(r["theta"])}
        one = run_one(spec, planned)
        assert one["verdict"] == r["verdict"]
        for k, v in _metrics(r).items():
            if v:
                assert float(v) == pytest.approx(one[k], abs=1e-9, rel=0)


def test_resume_gives_the_same_runs_csv(tmp_path):
    spec = SweepSpec(
        "cart-pole-adaptive", vary=(Vary("Mm", "uniform", 5.0, 28.0),), samples=8, controllers=("usmc",), t_end=4.0
    )
    execute(spec, tmp_path / "whole", workers=0, chunk_runs=2)

    def stop(n):
        if n == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        execute(spec, tmp_path / "cut", workers=0, chunk_runs=2, on_chunk=stop)
    _, partial = read_runs(tmp_path / "cut" / "runs.csv")
    assert len(partial) == 4
    execute(spec, tmp_path / "cut", workers=0, chunk_runs=2, resume=True)
    assert (tmp_path / "cut" / "runs.csv").read_text() == (tmp_path / "whole" / "runs.csv").read_text()


def test_holonomic_segbot_region_of_attraction_usmc_larger_than_linear(tmp_path):
    summary = execute(HOLO, tmp_path / "roa", workers=0)
    s = jsonio.loads_strict((tmp_path / "roa" / "summary.json").read_text())
    assert s["ci95_method"].startswith("Wilson")
    assert (tmp_path / "roa" / "roa.png").read_bytes()[:4] == b"\x89PNG"
    usmc, lin = (summary["controllers"][c]["boundaries"]["theta"] for c in ("usmc", "linear"))
    # measured: usmc survives initial leans in (-1.2448, 1.2518) rad, linear in (-1.0062, 1.0194)
    assert usmc["lower"] == pytest.approx(-1.2448, abs=2e-3)
    assert usmc["upper"] == pytest.approx(1.2518, abs=2e-3)
    assert lin["lower"] == pytest.approx(-1.0062, abs=2e-3)
    assert lin["upper"] == pytest.approx(1.0194, abs=2e-3)
    assert usmc["lower"] < lin["lower"] - 0.2 and usmc["upper"] > lin["upper"] + 0.2
    assert "centre" in lin  # the design's 70 degree lean is outside the linear law's region
    # single CVODES runs (usmc simulate --initial) on either side of the bisected boundary
    d = load_design("segbot-holonomic")
    for side, sign in (("lower", -1), ("upper", 1)):
        b = usmc[side]
        inside = simulate(d, "usmc", t_end=5.0, initial={"theta": b - sign * 0.01})
        outside = simulate(d, "usmc", t_end=5.0, initial={"theta": b + sign * 0.01})
        assert (inside.verdict, outside.verdict) == ("ok", "diverged")


def test_wilson_interval_reference_values():
    # Wilson (1927) score interval, z = 1.96: 0/10 -> [0, 0.2775]; 5/10 -> [0.2366, 0.7634]
    assert wilson(0, 10) == pytest.approx([0.0, 0.27754], abs=1e-5)
    assert wilson(5, 10) == pytest.approx([0.23659, 0.76341], abs=1e-5)


def test_cart_pole_adaptive_success_fraction_beats_the_plain_law(tmp_path):
    spec = SweepSpec(
        "cart-pole-adaptive",
        vary=(Vary("Mm", "uniform", 5.0, 28.0),),
        samples=40,
        controllers=("adaptive", "usmc"),
        seed=0,
    )
    s = execute(spec, tmp_path / "mc", workers=0)["controllers"]
    # measured over 60 s: adaptive 5/40 (Mm below about 6 kg), plain 0/40 (every Mm loses the pole)
    assert s["adaptive"]["successes"] == 5 and s["usmc"]["successes"] == 0
    assert s["adaptive"]["ci95"] == pytest.approx(wilson(5, 40))
    assert s["usmc"]["ci95"][1] < 0.1
    assert s["adaptive"]["ci95"][0] > 0.05


def test_fixed_parameter_overrides_reach_every_run():
    """``--param`` of a sweep: each run is the design with the plant (and controller) overridden,
    the same as a single simulation of ``design.with_plant_parameters``."""
    spec = SweepSpec("segbot-holonomic", grid=(Axis("theta", 0.9, 0.9, 1),), t_end=2.0, parameters={"m_p": 30.0})
    row = run_one(spec, {"run": 0, "controller": "usmc", "theta": 0.9})
    heavy = load_design("segbot-holonomic").with_plant_parameters({"m_p": 30.0})
    alone = simulate(heavy, "usmc", t_end=2.0, initial={"theta": 0.9}, method="compiled")
    nominal = run_one(
        SweepSpec("segbot-holonomic", grid=spec.grid, t_end=2.0), {"run": 0, "controller": "usmc", "theta": 0.9}
    )
    assert row["verdict"] == alone.verdict
    assert row["metric.max_abs.psi"] == pytest.approx(alone.metrics["max_abs"]["psi"], rel=1e-9)
    assert row["metric.max_abs.psi"] != pytest.approx(nominal["metric.max_abs.psi"], rel=1e-3)


def test_cvodes_sweep_equals_cvodes_runs_and_the_compiled_verdicts(tmp_path):
    """A sweep integrated by CVODES reproduces each run integrated alone by CVODES (1e-9), and has
    the verdicts of the compiled RK4 sweep with its tracking metrics within 5e-3 relative (the
    fixed 2.5 ms step against CVODES at 1e-8: measured 1.7e-3 on these runs, whose sliding law
    switches sharply)."""
    grid = (Axis("theta", -0.5, 0.5, 3),)
    specs = {
        m: SweepSpec("segbot-holonomic", grid=grid, controllers=("usmc",), t_end=2.0, method=m)
        for m in ("compiled", "cvodes")
    }
    runs = {}
    for method, spec in specs.items():
        execute(spec, tmp_path / method, workers=0)
        runs[method] = read_runs(tmp_path / method / "runs.csv")[1]
    assert len(runs["cvodes"]) == len(runs["compiled"]) == 3
    compared = 0
    for a, b in zip(runs["compiled"], runs["cvodes"]):
        one = run_one(
            specs["cvodes"], {"run": int(b["run"]), "controller": b["controller"], "theta": float(b["theta"])}
        )
        assert one["verdict"] == b["verdict"] == a["verdict"]
        for k, v in _metrics(b).items():
            if v:
                assert float(v) == pytest.approx(one[k], abs=1e-9, rel=0), k
        for k in ("metric.max_abs.psi", "metric.rms_error.psi", "metric.max_abs.theta"):
            assert float(b[k]) == pytest.approx(float(a[k]), rel=5e-3), k
            compared += 1
    assert compared == 9
