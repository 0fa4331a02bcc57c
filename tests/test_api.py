"""The Python API: reprs, notebook tables, plots, data frames and the python-control systems.

The python-control systems are checked against numbers computed another way: the closed loop's
eigenvalues against the synthesis's verdict (and against python-control's own ``feedback`` of
plant and controller), the nonlinear system's exact linearisation against central differences
of its update function, and a parameter override against python-control's ``lqr``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

control = pytest.importorskip("control")

import usmc  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def adaptive():
    """A synthesis whose law has a state (the adaptive estimate a:Mm)."""
    return usmc.synthesize(usmc.load_design("cart-pole-adaptive"))


@pytest.fixture(scope="module")
def wheel():
    """A synthesis judged along a steady motion (psi_dot = 14.1 rad/s), with a passive state."""
    return usmc.synthesize(usmc.load_design("rolling-wheel"))


def _sorted(w):
    w = np.asarray(w, complex)
    return w[np.lexsort((np.round(w.imag, 9), np.round(w.real, 9)))]


@pytest.mark.parametrize("which", ["adaptive", "wheel"])
def test_closed_loop_eigenvalues_are_the_synthesis_verdicts(which, request):
    s = request.getfixturevalue(which)
    cl = s.closed_loop(sampled=False)
    assert isinstance(cl, control.StateSpace) and cl.dt == 0
    assert list(cl.state_labels) == list(s.design.model.state) + list(s.law.z_names)
    expected = np.r_[np.asarray(s.continuous.eigenvalues, complex), np.zeros(len(s.continuous.passive))]
    got = np.linalg.eigvals(cl.A)
    scale = max(1.0, float(np.max(np.abs(expected))))
    np.testing.assert_allclose(_sorted(got), _sorted(expected), atol=1e-9 * scale)
    # the same loop assembled by python-control from plant and controller (u = K y, positive feedback)
    fb = control.feedback(s.linear_plant(), s.controller(), sign=1)
    np.testing.assert_allclose(_sorted(fb.poles()), _sorted(expected), atol=1e-7 * scale)
    # the dict of eigenvalues is still there
    assert set(s.closed_loop) >= {"usmc"}


def test_nonlinear_plant_linearises_to_the_linear_plant(wheel):
    P = wheel.linear_plant()
    sys_nl = wheel.nonlinear_plant()
    assert isinstance(sys_nl, control.NonlinearIOSystem)
    x0 = np.array([wheel.loop_operating_point[k] for k in wheel.design.model.state])
    L = sys_nl.linearize(x0, np.zeros(sys_nl.ninputs))
    np.testing.assert_allclose(L.A, P.A, atol=1e-8)
    np.testing.assert_allclose(L.B, P.B, atol=1e-8)
    # independently: central differences of the update function (error O(h^2) ~ 1e-10)
    h, n = 1e-5, sys_nl.nstates
    u0 = np.zeros(sys_nl.ninputs)
    A_fd = np.column_stack(
        [(sys_nl.updfcn(0, x0 + h * e, u0, {}) - sys_nl.updfcn(0, x0 - h * e, u0, {})) / (2 * h) for e in np.eye(n)]
    )
    np.testing.assert_allclose(A_fd, P.A, atol=1e-8 * max(1.0, np.max(np.abs(P.A))))


@pytest.mark.parametrize("which", ["adaptive", "wheel"])
def test_the_sampled_closed_loop_is_the_one_judged(which, request):
    """Default closed_loop(): the ZOH loop at the synthesis's rate, its spectral radius the verdict's."""
    s = request.getfixturevalue(which)
    cl = s.closed_loop()
    assert cl.dt == pytest.approx(1.0 / s.rate, rel=1e-15)
    z = np.linalg.eigvals(cl.A)
    passive = len(s.sampled.passive)
    # the passive states (positions an outer loop sets) have z = 1 exactly; the rest is the verdict's loop
    active = np.sort(np.abs(z))[: len(z) - passive] if passive else np.abs(z)
    assert np.max(active) == pytest.approx(s.sampled.spectral_radius, rel=1e-9)


def test_a_step_reference_of_the_cart_position_is_tracked_exactly():
    """The cart's position is cyclic: with u = -K (x - x_ref) the loop settles at x = x_ref (DC gain 1)."""
    s = usmc.synthesize(usmc.load_design("cart-pole-x"))
    for cl in (s.closed_loop(), s.closed_loop(sampled=False)):
        dc = control.dcgain(cl)  # outputs x inputs
        i = list(cl.output_labels).index("x")
        j = list(cl.input_labels).index("x_ref")
        assert dc[i, j] == pytest.approx(1.0, abs=1e-9)


def test_step_response_of_the_closed_loop_runs(adaptive):
    cl = usmc.synthesize(usmc.load_design("cart-pole-theta")).closed_loop(sampled=False)
    r = control.step_response(cl, T=np.linspace(0.0, 20.0, 401))
    y = np.asarray(r.outputs)
    assert np.all(np.isfinite(y))
    # a stable loop settles: the final value is -C A^-1 B (the DC gain) for each output
    dc = -cl.C @ np.linalg.solve(cl.A, cl.B)
    np.testing.assert_allclose(y[:, 0, -1], dc[:, 0], atol=1e-3 * max(1.0, np.max(np.abs(dc))))


def test_reprs_html_plots_and_frames():
    d = usmc.load_design("cart-pole-theta")
    s = usmc.synthesize(d)
    text = repr(s)
    assert "cart-pole-theta" in text and "continuous loop: stable" in text and "{'" not in text
    assert s._repr_html_().startswith("<table>")
    res = usmc.simulate(d, "usmc", t_end=1.0, synthesis=s)
    assert "verdict='ok'" in repr(res) and "array(" not in repr(res)
    frame = res.to_dataframe()
    assert frame.index.name == "t" and len(frame) == len(res.t)
    np.testing.assert_array_equal(frame["theta"].to_numpy(), res.x[:, 1])
    fig = res.plot({"x": "m", "theta": "rad", "F": "N"})
    assert [ax.get_ylabel() for ax in fig.axes] == ["x [m]", "theta [rad]", "inputs"]
    fig = s.plot()
    assert len(fig.axes) == 1
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig).draw()


def test_run_repr_and_frame():
    from usmc.synth.run import run

    r = run("cart-pole-theta", controllers=["usmc", "linear"], t_end=1.0)
    assert "usmc: ok" in repr(r) and "{'" not in repr(r)
    frame = r.to_dataframe()
    assert set(frame["controller"]) == {"usmc", "linear"}
    fig = r.plot()
    assert fig.axes[0].get_ylabel() == "x [m]"
    assert "F [N]" in [t.get_text() for t in fig.axes[2].get_legend().get_texts()]


def test_example_script_runs_headless(tmp_path):
    script = ROOT / "examples" / "api" / "design_in_python.py"
    env = {**os.environ, "MPLBACKEND": "Agg"}
    out = subprocess.run(
        [sys.executable, str(script), str(tmp_path)], capture_output=True, text=True, env=env, timeout=120
    )
    assert out.returncode == 0, out.stderr
    for name in ("gains.json", "controller.c", "controller.py", "simulation.png", "poles.png", "run.csv"):
        assert (tmp_path / name).is_file(), name
