"""The Python face of the results: readable reprs, notebook tables, plots, data frames, python-control.

:class:`~usmc.synth.pipeline.Synthesis`, :class:`~usmc.synth.run.Run` and
:class:`~usmc.synth.sim.result.SimulationResult` delegate their ``__repr__``, ``_repr_html_``,
``plot()`` and ``to_dataframe()`` here, in the manner of python-control's response objects: a
repr of a few lines (design, model, verdicts, key numbers), a small HTML table for notebooks,
``plot()`` returning a :class:`matplotlib.figure.Figure` built without pyplot (safe under the
Agg backend and in scripts), ``to_dataframe()`` returning the time series as a
:class:`pandas.DataFrame` (pandas is optional: a clear ImportError says how to get it).

The linearised plant x_dot = A x + B u (thesis eq 78-79, 96) and the closed loop with the
linearised controller, d/dt [x; z] = [[A - B K_x, -B K_z], [Z_x, Z_z]] [x; z], are returned as
``control.StateSpace`` with state, input and output names; the nonlinear plant as a
``control.NonlinearIOSystem`` whose update function is the model's forward dynamics Function
``f(x, u, p) -> x_dot``, so that one can go on with python-control (bode, step, margins)::

    import control
    s = usmc.synthesize(usmc.load_design("segbot-matched"))
    control.step_response(s.closed_loop())
    control.poles(s.linear_plant())
"""

from __future__ import annotations

import html
from typing import Any

import numpy as np

from usmc.models.units import units_of

#: The message when pandas is missing.
PANDAS_HINT = "to_dataframe() needs pandas (pip install pandas, or pip install 'usmc[pandas]')"


# --------------------------------------------------------------------------- shared helpers


def _pandas():
    try:
        import pandas as pd
    except ImportError as err:  # pragma: no cover - pandas is installed in the test environment
        raise ImportError(PANDAS_HINT) from err
    return pd


def _figure(rows: int, cols: int = 1, height: float = 2.4, width: float = 7.0):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height * rows), layout="constrained")
    axes = [fig.add_subplot(rows, cols, i + 1) for i in range(rows * cols)]
    return fig, axes


def figure_png(fig, dpi: int = 110) -> bytes:
    """A Figure rendered to PNG bytes with the Agg canvas (no pyplot state)."""
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def _g(value: Any, digits: int = 4) -> str:
    """A number rounded for people: 4 significant digits, None as an em dash."""
    if value is None:
        return "—"
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    return f"{v:.{digits}g}"


def _html_table(title: str, rows: list[tuple[str, str]]) -> str:
    body = "".join(
        f"<tr><th style='text-align:left'>{html.escape(k)}</th><td style='text-align:left'>{html.escape(v)}</td></tr>"
        for k, v in rows
    )
    return f"<table><caption style='text-align:left'><b>{html.escape(title)}</b></caption>{body}</table>"


def state_units(model) -> dict:
    """Unit of every state and input of a model (:func:`usmc.models.units.units_of`)."""
    return units_of(model)


def _label(name: str, units: dict) -> str:
    unit = units.get(name)
    return f"{name} [{unit}]" if unit else name


# --------------------------------------------------------------------------- SimulationResult


def simulation_rows(res) -> list[tuple[str, str]]:
    """(label, text) rows of a run: verdict and its key numbers."""
    m = res.metrics or {}
    rows = [
        ("design", str(res.design)),
        ("controller", str(res.controller)),
        ("verdict", res.outcome),
        ("samples", f"{len(res.t)} over t = 0 .. {_g(res.t[-1] if len(res.t) else 0.0)} s"),
    ]
    for key in ("rms_error", "max_abs", "peak_input"):
        values = m.get(key) or {}
        if isinstance(values, dict) and values:
            rows.append((key.replace("_", " "), ", ".join(f"{k} {_g(v)}" for k, v in values.items())))
    return rows


def simulation_repr(res) -> str:
    rows = simulation_rows(res)
    head = f"SimulationResult(design={res.design!r}, controller={res.controller!r}, verdict={res.verdict!r})"
    return head + "".join(f"\n  {k}: {v}" for k, v in rows[3:])


def simulation_html(res) -> str:
    return _html_table("SimulationResult", simulation_rows(res))


def simulation_columns(res) -> dict:
    """Named columns of a run's time series (the columns of its CSV, without ``t``)."""
    return res.columns()


def simulation_dataframe(res):
    """The time series as a DataFrame indexed by ``t`` [s], one column per signal."""
    pd = _pandas()
    frame = pd.DataFrame(simulation_columns(res), index=pd.Index(np.asarray(res.t, float), name="t"))
    frame.attrs.update(design=res.design, controller=res.controller, verdict=res.verdict)
    return frame


def simulation_plot(res, units: dict | None = None):
    """Each coordinate against its desired value, then the inputs; the XY path of planar runs.

    Parameters
    ----------
    res : SimulationResult
    units : mapping name -> unit, optional
        Axis units (:func:`state_units` of the model); without it the axes carry names only.

    Returns
    -------
    matplotlib.figure.Figure
    """
    units = dict(units or {})
    n = len(res.state) // 2
    planar = res.path.size > 0
    fig, axes = _figure(n + 1 + planar)
    for i in range(n):
        ax, name = axes[i], res.state[i]
        ax.plot(res.t, res.x[:, i], label=name)
        if i < res.desired.shape[1]:
            ax.plot(res.t, res.desired[:, i], "--", label=f"{name} desired")
        ax.set_ylabel(_label(name, units))
        ax.legend(fontsize=7, loc="best")
    ax = axes[n]
    for j, name in enumerate(res.inputs):
        ax.plot(res.t, res.u[:, j], label=_label(name, units))
    ax.set_ylabel("inputs")
    ax.legend(fontsize=7, loc="best")
    ax.set_xlabel("t [s]")
    if planar:
        ax = axes[n + 1]
        ax.plot(res.qe[:, 0], res.qe[:, 1], label="actual")
        ax.plot(res.path[:, 0], res.path[:, 1], "--", label="desired")
        ax.set_xlabel(_label("X", units))
        ax.set_ylabel(_label("Y", units))
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=7, loc="best")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(f"{res.design}: {res.controller}, {res.verdict}")
    return fig


# --------------------------------------------------------------------------- Synthesis


def _loop_text(loop) -> str:
    if loop is None:
        return "—"
    if loop.rate is not None:
        return f"{loop.verdict.value} at {_g(loop.rate)} Hz (spectral radius {_g(loop.spectral_radius, 6)})"
    worst = float(np.max(np.real(loop.eigenvalues))) if len(loop.eigenvalues) else float("nan")
    return f"{loop.verdict.value} (largest real part {_g(worst)} 1/s)"


def synthesis_rows(s) -> list[tuple[str, str]]:
    d, model = s.design, s.design.model
    if s.K_lqr is None:
        gains = "explicit"
    else:
        gains = f"matched to LQR ({'exact' if s.exact else 'best fit'}, residual {_g(s.residual, 3)})"
    rows = [
        ("design", str(d.name)),
        ("model", f"{model.name}: state {', '.join(model.state)}; inputs {', '.join(model.inputs)}"),
        ("tracked / free", f"{', '.join(d.tracked)} / {', '.join(d.free)}"),
        ("gains", gains),
        ("Lambda", ", ".join(_g(v) for v in np.ravel(s.Lambda))),
        ("eig sym(Kd)", ", ".join(_g(v) for v in s.sym_Kd_eigenvalues)),
        ("continuous loop", _loop_text(s.continuous)),
        ("sampled loop", _loop_text(s.sampled)),
    ]
    for w in list(s.warnings) + s.stability_warnings():
        rows.append(("warning", str(w)))
    return rows


def synthesis_repr(s) -> str:
    rows = synthesis_rows(s)
    return f"Synthesis(design={s.design.name!r}, model={s.design.model.name!r})" + "".join(
        f"\n  {k}: {v}" for k, v in rows[2:]
    )


def synthesis_html(s) -> str:
    return _html_table("Synthesis", synthesis_rows(s))


def synthesis_plot(s):
    """The closed-loop eigenvalues in the complex plane: USMC linearised, LQR target, full loop."""
    fig, (ax,) = _figure(1, height=4.0, width=5.5)
    sets = {f"USMC, {k}" if k != "usmc" else "USMC (u = -K_lin x)": v for k, v in s.closed_loop.items()}
    if s.continuous is not None:
        sets["closed loop with controller state"] = s.continuous.eigenvalues
    markers = iter("ox+^sd")
    for label, values in sets.items():
        w = np.asarray(values, complex)
        ax.plot(w.real, w.imag, next(markers, "."), fillstyle="none", label=label)
    ax.axvline(0.0, color="k", lw=0.6)
    ax.set_xlabel("Re [1/s]")
    ax.set_ylabel("Im [1/s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    ax.set_title(f"{s.design.name}: closed-loop eigenvalues")
    return fig


def _loop_pieces(s):
    """(plant Linearization, ControllerLinearization) where the synthesis judged its loops.

    The point is ``s.loop_operating_point``; the controller feeds back the matched columns
    except the tracked coordinates an enabled navigational loop sets (as
    :func:`usmc.synth.pipeline.loop_columns`; not imported from there, which imports this module).
    """
    from usmc.models.linearise import linearize
    from usmc.synth.gains.stability import linearize_law

    design = s.design
    columns = tuple(design.match.columns) if design.match else tuple(design.controller_model().state)
    nav = design.navigation
    enabled = nav.get("enabled", True) if isinstance(nav, dict) else getattr(nav, "enabled", True)
    if nav is not None and bool(enabled):
        columns = tuple(c for c in columns if c not in design.tracked)
    plant = linearize(design.model, dict(s.loop_operating_point))
    z_loop = s.law.initial_state(plant.x0, s.p, design.free_value)
    ctrl = linearize_law(s.law, plant.x0, z_loop, s.p, s.k, columns)
    return plant, ctrl


def linear_plant(s):
    """The plant linearised where the loops are judged, as ``control.StateSpace``.

    x_dot = A x + B u, y = x (deviations from the operating point), with the model's state and
    input names (thesis eq 78-79, 96).
    """
    import control

    plant, _ = _loop_pieces(s)
    n = len(plant.state)
    return control.ss(
        plant.A,
        plant.B,
        np.eye(n),
        np.zeros((n, len(plant.inputs))),
        states=list(plant.state),
        inputs=list(plant.inputs),
        outputs=list(plant.state),
        name=f"{s.design.model.name}_linear",
    )


def controller(s):
    """The linearised controller as ``control.StateSpace``: input x, state z, output u.

    z_dot = Z_x x + Z_z z, u = -K_x x - K_z z (a static gain when the law has no state).
    """
    import control

    plant, ctrl = _loop_pieces(s)
    nx, nz, m = len(plant.state), ctrl.Z_z.shape[0], len(plant.inputs)
    if nz == 0:
        return control.ss(
            [],
            [],
            [],
            -ctrl.K_x,
            inputs=list(plant.state),
            outputs=list(plant.inputs),
            name=f"{s.design.name}_controller",
        )
    return control.ss(
        ctrl.Z_z,
        ctrl.Z_x.reshape(nz, nx),
        -ctrl.K_z.reshape(m, nz),
        -ctrl.K_x,
        states=list(ctrl.z_names),
        inputs=list(plant.state),
        outputs=list(plant.inputs),
        name=f"{s.design.name}_controller",
    )


def closed_loop(s, sampled: bool = True):
    """The closed loop the synthesis judged, as ``control.StateSpace``: inputs (x_ref, d), outputs x.

    Sampled (default): the ZOH loop at ``s.rate`` (``dt`` set), through the design's motors and
    computation delay, as :func:`usmc.synth.gains.stability.sampled_closed_loop`; its spectral
    radius is the sampled verdict's.  ``sampled=False``: the continuous loop
    d/dt [x; z] = [[A - B K_x, -B K_z], [Z_x, Z_z]] [x; z] + [[B K_x, B], [-Z_x, 0]] [x_ref; d].

    Inputs: ``{state}_ref``, the desired state (u = -K_x (x - x_ref) - K_z z, deviations from the
    operating point), then ``d_{input}``, a disturbance added to each plant input (force or
    torque), so ``control.step_response`` shows tracking of a step reference and rejection of a
    step load.  The eigenvalues include 0 (continuous) or 1 (sampled) for each state the loop
    leaves to an outer loop (``synthesis.continuous.passive``).
    """
    import control

    from usmc.synth.gains.lqr import motor_loop
    from usmc.synth.gains.stability import sampled_closed_loop, zoh

    plant, ctrl = _loop_pieces(s)
    A, B = plant.A, plant.B
    nx, nz, m = A.shape[0], ctrl.Z_z.shape[0], B.shape[1]
    Kz = ctrl.K_z.reshape(m, nz)
    Zx = ctrl.Z_x.reshape(nz, nx)
    names = list(plant.state) + list(ctrl.z_names)
    inputs = [f"{x}_ref" for x in plant.state] + [f"d_{u}" for u in plant.inputs]
    if not sampled or s.rate is None:
        A_cl = np.block([[A - B @ ctrl.K_x, -B @ Kz], [Zx, ctrl.Z_z]])
        B_cl = np.block([[B @ ctrl.K_x, B], [-Zx, np.zeros((nz, m))]])
        dt = 0.0
    else:
        dt = 1.0 / float(s.rate)
        design = s.design
        delay = int(getattr(design.match, "delay", 0) or 0) if design.match is not None else 0
        motor = motor_loop(design, plant.x0)
        A_cl = sampled_closed_loop(A, B, ctrl, dt, delay, motor)  # type: ignore[arg-type]
        _, Gam = zoh(motor.plant(A, B)[0] if motor is not None else A, B, dt)
        ref = np.vstack([Gam @ ctrl.K_x, -dt * Zx])
        load = np.vstack([Gam, np.zeros((nz, m))])
        if delay:
            ref = np.vstack([np.zeros((nx, nx)), -dt * Zx, ctrl.K_x])
            load = np.vstack([Gam, np.zeros((nz + m, m))])
            names += [f"{u}_prev" for u in plant.inputs]
        B_cl = np.hstack([ref, load])
    C_cl = np.hstack([np.eye(nx), np.zeros((nx, A_cl.shape[0] - nx))])
    return control.ss(
        A_cl,
        B_cl,
        C_cl,
        np.zeros((nx, nx + m)),
        dt,
        states=names,
        inputs=inputs,
        outputs=list(plant.state),
        name=f"{s.design.name}_closed_loop",
    )


class ClosedLoop(dict):
    """``Synthesis.closed_loop``: the closed-loop eigenvalues by design (a dict, as in ``gains.json``),
    and, called, the closed loop as ``control.StateSpace`` (:func:`closed_loop`)."""

    def __init__(self, eigenvalues, synthesis):
        super().__init__(eigenvalues)
        self._synthesis = synthesis

    def __call__(self, sampled: bool = True):
        return closed_loop(self._synthesis, sampled)


def nonlinear_plant(model_or_synthesis, parameters: dict | None = None):
    """The plant x_dot = f(x, u, p) as a ``control.NonlinearIOSystem`` (outputs: the state).

    Parameters
    ----------
    model_or_synthesis : Model or Synthesis
        A synthesis gives its design's plant model.
    parameters : mapping, optional
        Parameter values; python-control's ``params`` override them per call.
    """
    model = getattr(getattr(model_or_synthesis, "design", None), "model", model_or_synthesis)
    return _nonlinear_class()(model, parameters)


_NONLINEAR: list = []


def _nonlinear_class():
    """:class:`ModelIOSystem`, defined on first use so that importing this module needs no python-control."""
    if _NONLINEAR:
        return _NONLINEAR[0]
    import control

    from usmc.models.linearise import jacobians

    class ModelIOSystem(control.NonlinearIOSystem):
        """A model's forward dynamics as a python-control system; ``linearize`` is exact (AD)."""

        def __init__(self, model, parameters=None):
            self.model = model
            self._f = model.dynamics.functions["f"]
            self._jac = jacobians(model)
            params = {**model.defaults, **dict(parameters or {})}
            super().__init__(
                self._update,
                None,
                states=list(model.state),
                inputs=list(model.inputs),
                outputs=list(model.state),
                params=params,
                name=model.name,
            )

        def _update(self, t, x, u, params):
            p = self.model.p_vector(params)
            return np.asarray(self._f(x=np.asarray(x, float), u=np.atleast_1d(u), p=p)["x_dot"], float).ravel()

        def linearize(self, x0, u0=None, t=0, params=None, eps=None, copy_names=False, **kwargs):
            """A, B by algorithmic differentiation of f at (x0, u0); C = I, D = 0."""
            if isinstance(x0, control.OperatingPoint):
                x0, u0 = x0.states, x0.inputs if u0 is None else u0
            n, m = len(self.model.state), len(self.model.inputs)
            x = np.broadcast_to(np.asarray(x0, float), (n,)).copy()
            u = np.broadcast_to(np.asarray(0.0 if u0 is None else u0, float), (m,)).copy()
            p = self.model.p_vector({**self.params, **dict(params or {})})
            out = self._jac(x=x, u=u, p=p)
            A = np.array(out["A"], float).reshape(n, n)
            B = np.array(out["B"], float).reshape(n, m)
            names = dict(states=list(self.model.state), inputs=list(self.model.inputs), outputs=list(self.model.state))
            names.update(kwargs)
            return control.ss(A, B, np.eye(n), np.zeros((n, m)), name=f"{self.name}_linearized", **names)

    _NONLINEAR.append(ModelIOSystem)
    return ModelIOSystem


# --------------------------------------------------------------------------- Run


def run_rows(r) -> list[tuple[str, str]]:
    rows = [
        ("design", str(r.design.name)),
        ("model", str(r.design.model.name)),
        ("checks", "all passed" if r.verification.passed else "some FAILED"),
        ("continuous loop", _loop_text(r.synthesis.continuous)),
        ("sampled loop", _loop_text(r.synthesis.sampled)),
    ]
    for name, res in r.simulations.items():
        rms = (res.metrics or {}).get("rms_error") or {}
        tail = ("; rms error " + ", ".join(f"{k} {_g(v)}" for k, v in rms.items())) if isinstance(rms, dict) else ""
        at = f" at t = {res.t_diverged:.3g} s" if res.t_diverged is not None else ""
        rows.append((name, f"{res.verdict}{at}{tail}"))
    for name, why in r.skipped.items():
        rows.append((name, f"skipped: {why}"))
    return rows


def run_repr(r) -> str:
    rows = run_rows(r)
    return f"Run(design={r.design.name!r}, model={r.design.model.name!r})" + "".join(
        f"\n  {k}: {v}" for k, v in rows[2:]
    )


def run_html(r) -> str:
    return _html_table("Run", run_rows(r))


def run_dataframe(r):
    """Every simulated controller's time series in one long frame (a ``controller`` column)."""
    pd = _pandas()
    frames = []
    for name, res in r.simulations.items():
        f = simulation_dataframe(res).reset_index()
        f.insert(0, "controller", name)
        frames.append(f)
    if not frames:
        return pd.DataFrame(columns=["controller", "t"])
    return pd.concat(frames, ignore_index=True)


def run_plot(r):
    """The USMC run (:func:`simulation_plot`) with the model's units; the compared runs overlaid."""
    units = state_units(r.design.model)
    main = r.usmc if r.usmc is not None else next(iter(r.simulations.values()), None)
    if main is None:
        fig, (ax,) = _figure(1)
        ax.set_title(f"{r.design.name}: nothing simulated")
        return fig
    fig = simulation_plot(main, units)
    axes = fig.axes
    n = len(main.state) // 2
    for name, res in r.simulations.items():
        if res is main:
            continue
        for i in range(n):
            axes[i].plot(res.t, res.x[:, i], lw=0.8, alpha=0.8, label=name)
            axes[i].legend(fontsize=7, loc="best")
    return fig
