"""The CVODES runner of continuous runs: accuracy against a tight reference, chunks, row checks.

Reference: the same compiled closed loop integrated in one CVODES call over the whole run at
abstol = reltol = 1e-12 (:data:`usmc.models.integrator.REFERENCE`), no restarts.  The runner
(abstol 1e-9, reltol 1e-8, Newton iteration, chunks doubling from 0.5 s to 4 s) must agree
with it to 1e-6 relative on every state at every sample.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from usmc.models.integrator import REFERENCE, cvodes
from usmc.synth.design.loader import load_design
from usmc.synth.pipeline import synthesize
from usmc.synth.sim import runner
from usmc.synth.sim.setup import BLOW_UP, first_bad_row, prepare, state_check

pytestmark = [pytest.mark.compiler, pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")]


def _reference(setup) -> np.ndarray:
    loop = runner.compiled_loop(setup)
    grid = setup.time_grid()
    F = cvodes("ref", loop.dae, grid[1:], REFERENCE)
    X = F(x0=setup.w0(), p=runner._p(setup, 0.0, np.zeros(setup.model.m)))["xf"].full().T
    return np.vstack([setup.w0(), X])


@pytest.mark.parametrize("name,t_end", [("segbot", 9.0), ("cart-pole-theta", 10.0)])
def test_continuous_run_agrees_with_a_tight_reference(name, t_end):
    design = load_design(name)
    syn = synthesize(design)
    res = runner.simulate(design, synthesis=syn, t_end=t_end, method="cvodes")
    assert res.verdict == "ok"
    setup = prepare(design, "usmc", synthesis=syn, t_end=t_end)
    ref = _reference(setup)
    W = np.hstack([res.x, res.qe, res.z])
    assert W.shape == ref.shape  # one row per 0.01 s sample, t_end included
    np.testing.assert_allclose(res.t, setup.time_grid(), rtol=0, atol=1e-9)
    assert np.max(np.abs(W - ref) / (1.0 + np.abs(ref))) < 1e-6


def test_chunks_double_and_the_divergence_time_does_not_depend_on_them():
    """Linear law from a 1.4 rad lean: the same sample ends the run with 0.5 s and 0.02 s first chunks."""
    design = load_design("segbot-holonomic")
    syn = synthesize(design)
    a = runner.simulate(design, "linear", synthesis=syn, t_end=3.0, initial={"theta": 1.4}, method="cvodes")
    b = runner.simulate(design, "linear", synthesis=syn, t_end=3.0, initial={"theta": 1.4}, method="cvodes", chunk=0.02)
    assert a.verdict == b.verdict == "diverged"
    assert a.t_diverged == pytest.approx(b.t_diverged, abs=1e-9)
    assert a.reason == b.reason


def test_first_bad_row_is_the_first_row_state_check_rejects():
    design = load_design("segbot-holonomic")
    setup = prepare(design, "linear", t_end=0.1, synthesis=synthesize(design))
    n, nw = setup.model.n, setup.nw
    theta = setup.model.coordinates.index("theta")
    rows = np.zeros((6, nw))
    rows[2, theta] = 1.6  # beyond the default pi/2 lean limit
    rows[4, 0] = np.nan
    rows[5, n] = 2 * BLOW_UP
    for start in range(6):
        index, why = first_bad_row(setup, rows[start:])
        expected = next((i for i, r in enumerate(rows[start:]) if state_check(setup, r)), None)
        assert index == expected
        assert why == (state_check(setup, rows[start + index]) if index is not None else "")
    assert first_bad_row(setup, rows[:2]) == (None, "")
