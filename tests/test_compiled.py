"""The compiled fixed-step runner against the CVODES reference, its step check and its cache.

Reference: the CVODES runner (abstol 1e-9, reltol 1e-8) on the same loop.  The Segbot
hardware loop saturates its motors about 70 % of the time; its sampled duty decisions make the
metrics sensitive at the 1e-4 m level to any change of the integration (both integrators and
both substeps differ by that much), so the position metric is compared at 1 mm.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from usmc.synth.design.loader import load_design
from usmc.synth.pipeline import synthesize
from usmc.synth.run import simulate
from usmc.synth.sim import cbuild
from usmc.synth.sim.compiled import CompiledRunner, flatten, step_halving

pytestmark = [pytest.mark.compiler, pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")]

SHORT = {"t_end": 4.0, "window": (0.0, 4.0)}


@pytest.fixture(scope="module")
def hw():
    return load_design("segbot-hw-figure8")


def test_sampled_compiled_matches_cvodes(hw):
    ref = simulate(hw, method="cvodes", **SHORT)
    fast = simulate(hw, method="compiled", **SHORT)
    # the thesis's gains are unstable sampled at 100 Hz (spectral radius 1.14): bounded, not ok
    assert ref.verdict == fast.verdict == "unstable" and ref.t_diverged is fast.t_diverged is None
    assert len(ref.t) == len(fast.t) == 401
    np.testing.assert_allclose(fast.t, ref.t, atol=1e-12)
    a, b = ref.metrics, fast.metrics
    assert abs(a["mean_position_error"] - b["mean_position_error"]) < 1e-3
    assert abs(a["max_position_error"] - b["max_position_error"]) < 1e-3
    # the planar trajectory itself: within 1 mm at every sample
    assert np.max(np.abs(fast.qe - ref.qe)) < 1e-3
    assert abs(a["saturated_fraction"] - b["saturated_fraction"]) <= 0.01


def test_step_halving_changes_metrics_by_less_than_tolerance(hw):
    check = step_halving(hw, synthesize(hw), **SHORT)
    assert check["h"] == pytest.approx(2.5e-3)
    change = check["max_change"]
    assert change["mean_position_error"] < 1e-3
    assert change["max_position_error"] < 1e-3
    assert change["max_abs.theta"] < 1e-2


def test_continuous_compiled_matches_cvodes_and_divergence():
    d = load_design("segbot-holonomic")
    ref = simulate(d, "usmc", t_end=3.0, method="cvodes")
    fast = simulate(d, "usmc", t_end=3.0, method="compiled")
    assert ref.verdict == fast.verdict == "ok"
    # RK4 at 2.5 ms with the controller inside the step: 2e-4 relative on the tracking error
    assert fast.metrics["rms_error"]["psi"] == pytest.approx(ref.metrics["rms_error"]["psi"], rel=1e-3)
    assert np.max(np.abs(ref.x[:, 1] - fast.x[:, 1])) < 1e-2  # theta [rad]
    # from 1.4 rad the linear law loses the body within 0.1 s (torques of 1e7 N m): CVODES
    # gives up, the fixed step crosses the limit; both end the run within a few samples
    r1 = simulate(d, "linear", t_end=3.0, initial={"theta": 1.4}, method="cvodes")
    r2 = simulate(d, "linear", t_end=3.0, initial={"theta": 1.4}, method="compiled")
    assert r1.verdict == r2.verdict == "diverged"
    assert r2.reason == "|theta| exceeded 1.571"
    assert abs(r1.t_diverged - r2.t_diverged) <= 0.05 + 1e-9
    assert r2.t[-1] == pytest.approx(r2.t_diverged)


def test_cache_reuse_does_not_compile(tmp_path, monkeypatch):
    monkeypatch.setenv("USMC_CACHE_DIR", str(tmp_path))
    d = load_design("cart-pole-x")
    before = cbuild.COMPILER_CALLS["count"]
    r1 = CompiledRunner.build(d, "linear", continuous=True, nsub=3, synthesis=synthesize(d, strict=False))
    assert cbuild.COMPILER_CALLS["count"] == before + 1
    assert len(list((tmp_path / "compiled").glob("*.so"))) == 1
    r2 = CompiledRunner.build(d, "linear", continuous=True, nsub=3, synthesis=synthesize(d, strict=False))
    assert cbuild.COMPILER_CALLS["count"] == before + 1
    a, b = flatten(r1.run(t_end=1.0).metrics), flatten(r2.run(t_end=1.0).metrics)
    assert a == b


def test_plant_parameters_vary_controller_keeps_its_own():
    d = load_design("cart-pole-adaptive")
    runner = CompiledRunner.build(d, "usmc", continuous=True, synthesis=synthesize(d, strict=False))
    s = runner.setup(parameters={"Mm": 5.0})
    assert s.p_plant[d.model.parameters.index("Mm")] == 5.0
    assert s.p_ctrl[d.model.parameters.index("Mm")] == 28.0
    ref = simulate(d, "usmc", t_end=10.0, parameters={"Mm": 9.04}, method="cvodes")
    fast = runner.run(t_end=10.0, parameters={"Mm": 9.04})
    assert ref.verdict == fast.verdict == "diverged"
    assert abs(ref.t_diverged - fast.t_diverged) <= 0.02 + 1e-9


def test_cache_hit_needs_no_assembly_and_a_changed_law_misses(tmp_path, monkeypatch):
    """The key is taken from the loop's parts: a hit never assembles the chunk; new gains do."""
    from dataclasses import replace

    from usmc.synth.sim import compiled as compiled_module

    monkeypatch.setenv("USMC_CACHE_DIR", str(tmp_path))
    d = load_design("cart-pole-x")
    before = cbuild.COMPILER_CALLS["count"]
    r1 = CompiledRunner.build(d, "usmc", continuous=True, nsub=2, synthesis=synthesize(d, strict=False))
    assert cbuild.COMPILER_CALLS["count"] == before + 1

    def no_assembly(*args, **kwargs):
        raise AssertionError("the chunk was assembled on a cache hit")

    with monkeypatch.context() as m:
        m.setattr(compiled_module, "_body", no_assembly)
        r2 = CompiledRunner.build(d, "usmc", continuous=True, nsub=2, synthesis=synthesize(d, strict=False))
    assert flatten(r1.run(t_end=1.0).metrics) == flatten(r2.run(t_end=1.0).metrics)
    stiffer = replace(d, Lambda=2.0 * np.asarray(d.Lambda))
    r3 = CompiledRunner.build(stiffer, "usmc", continuous=True, nsub=2, synthesis=synthesize(stiffer, strict=False))
    assert cbuild.COMPILER_CALLS["count"] == before + 2
    assert len(list((tmp_path / "compiled").glob("*.so"))) == 2
    ref = simulate(stiffer, "usmc", t_end=1.0, method="cvodes")
    fast = r3.run(t_end=1.0)
    assert fast.metrics["rms_error"]["x"] == pytest.approx(ref.metrics["rms_error"]["x"], rel=1e-3)


def test_spectral_radius_of_a_run_is_the_synthesis_loop(hw):
    """At the synthesis' rate the run reports the synthesis' judged rho; at another rate its own ZOH."""
    from usmc.synth.gains.stability import loop_spectral_radius
    from usmc.synth.pipeline import synthesize
    from usmc.synth.ratescan import synthesis_loop
    from usmc.synth.sim.setup import prepare, sampled_metrics

    syn = synthesize(hw)
    A, B, ctrl, motor, delay = synthesis_loop(syn)
    for rate in (100.0, 40.0):
        extra = sampled_metrics(prepare(hw, "usmc", synthesis=syn, rate=rate, t_end=0.1))
        assert extra["rate"] == rate
        rho = loop_spectral_radius(A, B, ctrl, rate, delay, motor)
        assert extra["spectral_radius"] == pytest.approx(rho, abs=1e-12)
    assert syn.rate == 100.0  # the first rate is the one the synthesis judged
