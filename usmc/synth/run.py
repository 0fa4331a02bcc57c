"""A Run: everything the pipeline produces for one design, computed once.

``run(design)`` verifies the model, linearises it and audits its controllability at the
design's operating point, synthesises the controller (or takes a given :class:`Synthesis`),
and simulates the USMC law with the baselines it is compared to (and the adaptive law of an
adaptive design).  With ``sweep=DIR`` it also reads a parameter sweep's output folder
(``DIR/summary.json`` and ``DIR/runs.csv``, see docs/).  The report and the CLI only render a
:class:`Run`; they compute nothing of their own.

>>> from usmc.synth.run import run            # doctest: +SKIP
>>> r = run("rolling-wheel")
>>> r.usmc.verdict, r.synthesis.continuous.verdict
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from usmc import progress
from usmc.errors import DesignError, InputError

#: Largest number of states for which the audit goes to depth 4 when depth 3 is not enough.
AUDIT_DEPTH4_MAX_STATES = 10
#: A baseline's run ends when a coordinate exceeds this many times the USMC run's largest value.
BASELINE_LIMIT_FACTOR = 10.0
#: Controllers every report compares, in this order (``adaptive`` is added for adaptive designs).
COMPARED = ("usmc", "linear", "pfl-collocated", "pfl-noncollocated")


@dataclass(frozen=True)
class SweepResults:
    """A parameter sweep's output folder, as read.

    Attributes
    ----------
    folder : str
    summary : dict
        ``summary.json`` as written by the sweep.
    columns : tuple of str
        Header of ``runs.csv``.
    rows : tuple of dict
        One dict per run: column -> float where the cell is a number, else the text.
    """

    folder: str
    summary: dict
    columns: tuple
    rows: tuple

    def column(self, name: str) -> np.ndarray:
        """A numeric column of ``runs.csv`` (nan where a cell is not a number)."""
        return np.array([r.get(name) if isinstance(r.get(name), float) else math.nan for r in self.rows], float)

    def grid(self) -> list[tuple[str, float, float, int]]:
        """The grid axes of the sweep, (name, lo, hi, n) from ``NAME=LO:HI:N`` in ``summary.json``."""
        out = []
        for text in (self.summary.get("sweep") or {}).get("grid", []):
            name, rng = str(text).split("=", 1)
            lo, hi, n = rng.split(":")
            out.append((name, float(lo), float(hi), int(n)))
        return out

    def survival(self, controller: str, names) -> tuple[list[tuple], list[float]]:
        """The grid points (values of ``names``, sorted) of one controller's runs and the fraction
        of the runs at each point that survived (verdict ``ok``)."""
        points: dict = {}
        for r in self.rows:
            if r.get("controller") == controller:
                points.setdefault(tuple(float(r[n]) for n in names), []).append(r.get("verdict") == "ok")
        keys = sorted(points)
        return keys, [float(np.mean(points[k])) for k in keys]

    def survival_map(self, controller: str, names) -> tuple[list[float], list[float], np.ndarray]:
        """One controller's survival over two grid axes: the values of each (sorted) and the
        (ny, nx) fraction of the runs at each point that survived (nan where none ran)."""
        keys, frac = self.survival(controller, names)
        xs, ys = sorted({k[0] for k in keys}), sorted({k[1] for k in keys})
        grid = np.full((len(ys), len(xs)), np.nan)
        for k, f in zip(keys, frac):
            grid[ys.index(k[1]), xs.index(k[0])] = f
        return xs, ys, grid


@dataclass(frozen=True)
class Run:
    """What the pipeline produced for a design (see the module docstring).

    Attributes
    ----------
    design : Design
    synthesis : Synthesis
        The synthesis of the design (gains, stability verdicts of the continuous and sampled loops).
    verification : VerifyReport
        The checks of the derived model (the same seeded samples as ``usmc verify``).
    linearisation : Linearization
        At the design's operating point (``[match] at``; at rest otherwise).
    audit : AuditResult
        Linear and Lie-bracket controllability at that point.
    operating_point : dict
    simulations : dict controller -> SimulationResult
        In the order simulated: ``usmc`` first, then the baselines, then ``adaptive``.
    skipped : dict controller -> str
        Controllers that do not apply to this model, with the reason.
    sweep : SweepResults or None
    timings : dict step -> seconds
        Wall time of each step (informative only; nothing depends on it).
    parameter_overrides : dict name -> float
        Plant parameters the design sets away from the built-in model's values: ``usmc verify
        MODEL --param`` with these shows the figures of :attr:`verification`.
    """

    design: object
    synthesis: object
    verification: object
    linearisation: object
    audit: object
    operating_point: dict
    simulations: dict
    skipped: dict = field(default_factory=dict)
    sweep: SweepResults | None = None
    timings: dict = field(default_factory=dict)
    parameter_overrides: dict = field(default_factory=dict)

    @property
    def usmc(self):
        """The USMC run (None when it was not simulated)."""
        return self.simulations.get("usmc")

    @property
    def adaptive(self):
        """The adaptive run of an adaptive design (None otherwise)."""
        return self.simulations.get("adaptive")

    @property
    def controllers(self) -> tuple:
        """Every controller asked for: simulated or skipped."""
        return tuple(self.simulations) + tuple(k for k in self.skipped if k not in self.simulations)

    def __repr__(self) -> str:
        from usmc.synth.api import run_repr

        return run_repr(self)

    def _repr_html_(self) -> str:
        from usmc.synth.api import run_html

        return run_html(self)

    def plot(self):
        """The USMC run with the compared controllers overlaid, in the model's units (a Figure)."""
        from usmc.synth.api import run_plot

        return run_plot(self)

    def to_dataframe(self):
        """Every simulated controller's time series in one frame with a ``controller`` column."""
        from usmc.synth.api import run_dataframe

        return run_dataframe(self)


def comparison_controllers(design) -> list[str]:
    """Controllers a report compares: usmc, linear, both PFLs, adaptive when the design has one."""
    out = list(COMPARED)
    if design.adaptive is not None:
        out.append("adaptive")
    return out


def baseline_limits(model, usmc_result) -> dict | None:
    """|coordinate| limits for the baselines.

    The simulator's |theta| < pi/2, and for every other coordinate 10 x (1 + max |q| of the
    USMC run), so that a blown-up baseline ends as "diverged" (and quickly) instead of
    integrating ever larger states.  None (the simulator's defaults) when the USMC run itself
    diverged.
    """
    if usmc_result.verdict != "ok":
        return None
    q = np.abs(np.asarray(usmc_result.x)[:, : model.n])
    limits = {c: BASELINE_LIMIT_FACTOR * (1.0 + float(np.max(q[:, i]))) for i, c in enumerate(model.coordinates)}
    if "theta" in limits:
        limits["theta"] = np.pi / 2
    return limits


def _cell(text: str):
    try:
        value = float(text)
    except ValueError:
        return text
    return value


def read_sweep(folder) -> SweepResults:
    """Read a sweep's output folder: ``summary.json`` and ``runs.csv``.

    Raises
    ------
    InputError
        When the folder or one of its two files is missing or unreadable.
    """
    root = Path(folder)
    summary_path, runs_path = root / "summary.json", root / "runs.csv"
    for p in (summary_path, runs_path):
        if not p.is_file():
            raise InputError(f"{p}: no such file (expected the output folder of a sweep)")
    try:
        summary = json.loads(summary_path.read_text())
    except json.JSONDecodeError as err:
        raise InputError(f"{summary_path}: line {err.lineno}: not JSON ({err.msg})") from None
    with runs_path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        columns = tuple(reader.fieldnames or ())
        rows = tuple({k: _cell(v) for k, v in row.items()} for row in reader)
    return SweepResults(str(root), summary if isinstance(summary, dict) else {"value": summary}, columns, rows)


def parameter_overrides(model) -> dict:
    """Parameters of ``model`` that differ from the built-in model of the same name ({} otherwise)."""
    from usmc.models import builtin_names, get_model

    if model.name not in builtin_names():
        return {}
    base = dict(zip(get_model(model.name).parameters, get_model(model.name).p_vector()))
    return {k: float(v) for k, v in zip(model.parameters, model.p_vector()) if k in base and base[k] != v}


def _simulate_all(design, synthesis, names, t_end):
    from usmc.synth.sim.runner import simulate

    simulations, skipped = {}, {}
    limits = None
    for name in sorted(names, key=lambda c: c != "usmc"):
        progress.stage(f"simulating {design.name} with the {name} controller")
        try:
            res = simulate(design, name, t_end=t_end, synthesis=synthesis, limits=limits if name != "usmc" else None)
        except DesignError as err:
            skipped[name] = str(err)
            continue
        simulations[name] = res
        if name == "usmc":
            limits = baseline_limits(design.model, res)
    return simulations, skipped


def simulate(design, controller: str = "usmc", synthesis=None, **options):
    """One closed-loop run of a design, of the synthesis ``usmc synthesize`` exports.

    ``synthesis`` defaults to :func:`usmc.synth.pipeline.synthesize` of the design (not strict: a
    run may start where the law is singular); the simulator itself never synthesises.  Other
    arguments as :func:`usmc.synth.sim.runner.simulate`.
    """
    from usmc.synth.pipeline import synthesize
    from usmc.synth.sim.runner import simulate as run_simulation

    if synthesis is None:
        synthesis = synthesize(design, strict=False)
    return run_simulation(design, controller, synthesis=synthesis, **options)


def run(design, synthesis=None, controllers=None, sweep=None, t_end: float | None = None) -> Run:
    """Compute everything a report shows for a design, once.

    Parameters
    ----------
    design : str or Design
        A built-in design name, a design TOML path, or a loaded design.
    synthesis : Synthesis, optional
        Reuse this synthesis (``usmc synthesize --report``); computed when absent.
    controllers : sequence of str, optional
        Controllers to simulate (default :func:`comparison_controllers`); those that do not
        apply to the model (PFL on a model that is not simply underactuated) are recorded in
        :attr:`Run.skipped` with the reason.  An empty sequence simulates nothing.
    sweep : str or Path, optional
        A sweep's output folder to read (:func:`read_sweep`).
    t_end : float, optional
        Simulated time; default the design's.

    Returns
    -------
    Run
    """
    from usmc.models.accessibility import audit
    from usmc.models.linearise import linearize
    from usmc.models.verify import verify
    from usmc.synth.design.loader import load_design
    from usmc.synth.pipeline import synthesize

    timings: dict = {}
    clock = time.monotonic()

    def lap(name):
        nonlocal clock
        now = time.monotonic()
        timings[name] = now - clock
        clock = now

    if isinstance(design, (str, Path)):
        design = load_design(str(design))
    model = design.model
    sweep_results = read_sweep(sweep) if sweep is not None else None
    verification = verify(model)
    lap("verify")
    at = dict(design.match.at) if design.match is not None else {}
    lin = linearize(model, at)
    aud = audit(model, at, depth=3, deepen_to=4 if 2 * model.n <= AUDIT_DEPTH4_MAX_STATES else None)
    lap("linearise and audit")
    if synthesis is None:
        synthesis = synthesize(design)
        lap("synthesize")
    base = synthesis.without_adaptation()
    names = comparison_controllers(design) if controllers is None else list(controllers)
    simulations, skipped = _simulate_all(design, base, names, t_end)
    lap("simulate")
    return Run(
        design=design,
        synthesis=synthesis,
        verification=verification,
        linearisation=lin,
        audit=aud,
        operating_point={k: float(v) for k, v in at.items()},
        simulations=simulations,
        skipped=skipped,
        sweep=sweep_results,
        timings=timings,
        parameter_overrides=parameter_overrides(model),
    )
