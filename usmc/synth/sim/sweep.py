"""Sweeps of closed-loop runs on Dask: regions of attraction (grids of initial values) and
robustness (Monte-Carlo over plant parameters), or both.

A sweep is planned in full before anything runs: every run has an index, a controller, its
grid values (initial values; absolute unless ``relative``, the design's ``[simulation]
initial`` giving the other coordinates) and its plant parameters (drawn once from
``numpy.random.default_rng(seed)``, the same draws for every grid point and controller, so
that controllers are compared on common random numbers).  The controller keeps the design's
parameters; only the plant varies.

With ``sobol``, the runs are instead quasi-random points over the grid ranges and the varied
distributions (:func:`sobol_points`).

Runs go to Dask in chunks (:func:`run_chunk`, up to :data:`CHUNK_RUNS` runs each, simulated by
batched calls of the compiled loop): a ``distributed.LocalCluster`` started in this process
(``workers`` processes), or an existing scheduler (``scheduler="tcp://host:8786"``), by the
same code path; ``workers=0`` (and, by default, a small sweep) runs the chunks in this process
without Dask.  Each worker builds the compiled runner of the design
once (:class:`usmc.synth.sim.compiled.CompiledRunner`; the on-disk cache makes that a load
on a machine that compiled it before).

Output folder: ``runs.csv`` gets each chunk's rows appended as the chunk finishes, so an
interrupted sweep resumes (``resume=True``) with the finished runs skipped; when all runs are
done it is rewritten sorted by run index (so a resumed sweep gives the same file as an
unbroken one).  ``summary.json`` and ``roa.png`` are written atomically at the end
(:mod:`usmc.synth.sim.sweep_summary`).
"""

from __future__ import annotations

import csv
import io
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from usmc.errors import InputError

CHUNK_RUNS = 192
#: Independent scrambled Sobol' sequences of a quasi-random sweep (their spread: the standard error).
SOBOL_BLOCKS = 8
FIXED_COLUMNS = ("run", "controller")
RESULT_COLUMNS = ("verdict", "t_diverged", "reason")


@dataclass(frozen=True)
class Axis:
    """A grid axis ``name=a:b:n``: n values from a to b (``numpy.linspace``)."""

    name: str
    lo: float
    hi: float
    n: int

    def values(self) -> np.ndarray:
        return np.linspace(self.lo, self.hi, self.n)

    @classmethod
    def parse(cls, text: str) -> "Axis":
        """``NAME=a:b:n``, or ``NAME=a:b`` (a range only, n = 0: quasi-random samples)."""
        name, _, rng = text.partition("=")
        parts = rng.split(":")
        try:
            if not name or len(parts) not in (2, 3):
                raise ValueError
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2]) if len(parts) == 3 else 0
        except ValueError:
            raise InputError(f"grid {text!r}: expected NAME=a:b:n (two numbers and a count)") from None
        if len(parts) == 3 and n < 1 or not (math.isfinite(lo) and math.isfinite(hi)) or (n != 1 and hi <= lo):
            raise InputError(f"grid {text!r}: expected finite a < b and n >= 1")
        return cls(name.strip(), lo, hi, n)


@dataclass(frozen=True)
class Vary:
    """A varied plant parameter ``name=uniform:a:b`` or ``name=normal:mu:sd``."""

    name: str
    kind: str
    a: float
    b: float

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return rng.uniform(self.a, self.b, n) if self.kind == "uniform" else rng.normal(self.a, self.b, n)

    def quantile(self, u: np.ndarray) -> np.ndarray:
        """The distribution's quantile function at u in (0, 1) (a point of a quasi-random sample)."""
        if self.kind == "uniform":
            return self.a + u * (self.b - self.a)
        from scipy.stats import norm

        return norm.ppf(u, loc=self.a, scale=self.b)

    @classmethod
    def parse(cls, text: str) -> "Vary":
        name, _, dist = text.partition("=")
        parts = dist.split(":")
        try:
            if not name or len(parts) != 3 or parts[0] not in ("uniform", "normal"):
                raise ValueError
            a, b = float(parts[1]), float(parts[2])
        except ValueError:
            raise InputError(f"vary {text!r}: expected NAME=uniform:a:b or NAME=normal:mu:sd") from None
        if parts[0] == "uniform" and not b > a or parts[0] == "normal" and not b >= 0:
            raise InputError(f"vary {text!r}: expected a < b (uniform) or sd >= 0 (normal)")
        return cls(name.strip(), parts[0], a, b)


@dataclass(frozen=True)
class SweepSpec:
    """What to sweep (see module docstring).

    Attributes
    ----------
    design : built-in design name or path of a design file (workers load it themselves)
    grid : axes over initial values; vary : distributions of plant parameters
    samples : Monte-Carlo draws per grid point (0 without ``vary``)
    controllers : controller kinds, each swept over the same runs
    t_end : horizon [s] (default: the design's); relative : grid values are offsets
    method : "compiled" (fixed-step RK4 in C) or "cvodes"
    parameters : fixed overrides of the plant's parameters (``--param``; the controller follows)
    gains : the synthesis's Lambda and Kd (lists), set once by the driver so that every worker
        runs the gains ``usmc synthesize`` exports (no match on a worker)
    sobol : ``samples`` quasi-random points over the box of the grid ranges and the varied
        distributions instead of a grid (:func:`sobol_points`)
    refine : bisection tolerance of the survival boundary along each grid line, or None
        (:mod:`usmc.synth.sim.sweep_refine`)
    """

    design: str
    grid: tuple = ()
    vary: tuple = ()
    samples: int = 0
    controllers: tuple = ("usmc",)
    t_end: float | None = None
    relative: bool = False
    seed: int = 0
    method: str = "compiled"
    options: dict = field(default_factory=dict)
    parameters: dict = field(default_factory=dict)
    gains: dict | None = None
    sobol: bool = False
    refine: float | None = None

    def to_dict(self) -> dict:
        return {
            "design": self.design,
            "grid": [f"{a.name}={a.lo!r}:{a.hi!r}:{a.n}" for a in self.grid],
            "vary": [f"{v.name}={v.kind}:{v.a!r}:{v.b!r}" for v in self.vary],
            "samples": self.samples,
            "controllers": list(self.controllers),
            "t_end": self.t_end,
            "relative": self.relative,
            "seed": self.seed,
            "method": self.method,
            "parameters": dict(self.parameters),
            "sobol": self.sobol,
            "refine": self.refine,
        }


def validate(spec: SweepSpec, design) -> None:
    """Names and sizes of a sweep against its design (one-line errors naming the entry)."""
    from usmc.synth.law.controller import KINDS

    model = design.model
    names = list(model.state) + list(model.eliminated)
    for a in spec.grid:
        if a.name not in names:
            expected = ", ".join(names)
            raise InputError(f"grid {a.name!r}: not a state of model {model.name!r} (expected one of {expected})")
    for v in spec.vary:
        if v.name not in model.parameters:
            expected = ", ".join(model.parameters)
            raise InputError(f"vary {v.name!r}: not a parameter of model {model.name!r} (expected one of {expected})")
    if spec.sobol:
        if spec.samples < SOBOL_BLOCKS or spec.samples % SOBOL_BLOCKS:
            raise InputError(f"samples: {spec.samples} quasi-random points (expected a multiple of {SOBOL_BLOCKS})")
        if spec.refine is not None:
            raise InputError("refine: needs a grid (expected no quasi-random samples)")
    else:
        for a in spec.grid:
            if a.n < 1:
                raise InputError(f"grid {a.name!r}: a range without a count is for quasi-random samples only")
    if spec.refine is not None:
        if not spec.refine > 0:
            raise InputError(f"refine: tolerance {spec.refine} (expected a positive number)")
        if spec.vary or not spec.grid:
            raise InputError("refine: bisects along grid lines (expected a grid and no varied parameters)")
    if spec.vary and spec.samples < 1:
        raise InputError("samples: varied parameters need samples >= 1")
    if not spec.grid and not spec.vary:
        raise InputError("sweep: nothing to sweep (expected a grid axis or a varied parameter)")
    for c in spec.controllers:
        if c not in KINDS:
            raise InputError(f"controller {c!r}: unknown (expected one of {', '.join(KINDS)})")
    if spec.method not in ("compiled", "cvodes"):
        raise InputError(f"method {spec.method!r}: expected compiled or cvodes")


def nominal_initial(design) -> dict:
    """The design's initial values of every state and eliminated coordinate."""
    from usmc.synth.sim.setup import sim_option

    init = dict(sim_option(design.simulation, "initial", {}))
    return {k: float(init.get(k, 0.0)) for k in list(design.model.state) + list(design.model.eliminated)}


def sobol_points(spec: SweepSpec) -> np.ndarray:
    """(samples, d) quasi-random points over the grid ranges and the varied distributions.

    :data:`SOBOL_BLOCKS` independent Owen-scrambled Sobol' sequences (``scipy.stats.qmc``,
    seeds spawned from ``seed``) of samples / SOBOL_BLOCKS points each, one after another: the
    spread of the blocks' estimates is the standard error of randomised QMC.
    """
    import warnings

    from scipy.stats import qmc

    d = len(spec.grid) + len(spec.vary)
    per = spec.samples // SOBOL_BLOCKS
    blocks = []
    for child in np.random.SeedSequence(spec.seed).spawn(SOBOL_BLOCKS):
        sampler = qmc.Sobol(d, scramble=True, seed=np.random.default_rng(child))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # balance properties need 2^m points
            blocks.append(sampler.random(per))
    u = np.vstack(blocks)
    cols = [a.lo + u[:, i] * (a.hi - a.lo) for i, a in enumerate(spec.grid)]
    cols += [v.quantile(u[:, len(spec.grid) + j]) for j, v in enumerate(spec.vary)]
    return np.column_stack(cols)


def plan(spec: SweepSpec, design) -> list[dict]:
    """Every run of the sweep, in index order: run, controller, grid values, varied parameters."""
    validate(spec, design)
    if spec.sobol:
        pts = sobol_points(spec)
        names = [a.name for a in spec.grid] + [v.name for v in spec.vary]
        out: list[dict] = []
        for c in spec.controllers:
            for p in pts:
                out.append({"run": len(out), "controller": c, **{nm: float(x) for nm, x in zip(names, p)}})
        return out
    rng = np.random.default_rng(spec.seed)
    n_samples = spec.samples if spec.vary else 1
    draws = {v.name: v.draw(rng, n_samples) for v in spec.vary}
    points = list(itertools.product(*(a.values() for a in spec.grid))) if spec.grid else [()]
    runs, i = [], 0
    for c in spec.controllers:
        for point in points:
            for k in range(n_samples):
                row: dict[str, Any] = {"run": i, "controller": c}
                row.update({a.name: float(v) for a, v in zip(spec.grid, point)})
                row.update({name: float(d[k]) for name, d in draws.items()})
                runs.append(row)
                i += 1
    return runs


# --- one process's simulators (a Dask worker keeps them between chunks) ---------------------

_SIMULATORS: dict = {}


class Simulator:
    """One design and controller, ready for many runs (compiled runner or CVODES)."""

    def __init__(self, design_ref: str, controller: str, method: str = "compiled", parameters: tuple = (), gains=None):
        from usmc.synth.design.loader import load_design
        from usmc.synth.pipeline import synthesis_with_gains

        self.design = load_design(design_ref).with_plant_parameters(dict(parameters))
        self.kind, self.method = controller, method
        if gains is None and self.design.match is not None:
            raise ValueError(f"design {design_ref!r} is matched: a sweep runs the gains of its synthesis (spec.gains)")
        lam, kd = (gains["Lambda"], gains["Kd"]) if gains else (self.design.Lambda, self.design.Kd)
        self.syn = synthesis_with_gains(self.design, lam, kd)  # the driver's gains: nothing matched here
        self.nominal = nominal_initial(self.design)
        self.runner = None
        if method == "compiled":
            from usmc.synth.sim.compiled import CompiledRunner

            rate = self.design.rate
            self.runner = CompiledRunner.build(
                self.design, controller, rate=rate, continuous=rate is None, synthesis=self.syn
            )

    def initial(self, values: dict, relative: bool) -> dict:
        return {k: (self.nominal[k] + v if relative else v) for k, v in values.items()}

    def run(self, values: dict, parameters: dict, t_end: float | None, relative: bool):
        """One run: ``values`` initial values (offsets if relative), ``parameters`` of the plant."""
        initial = self.initial(values, relative)
        if self.runner is not None:
            return self.runner.run(initial=initial, parameters=parameters, t_end=t_end)
        from usmc.synth.sim.runner import simulate

        opts: dict[str, Any] = {"t_end": t_end, "initial": initial, "synthesis": self.syn, "parameters": parameters}
        return simulate(self.design, self.kind, method="cvodes", **opts)

    def run_many(self, cases: list[tuple[dict, dict]], t_end: float | None, relative: bool) -> list:
        """The runs of ``cases`` (values, parameters): batched calls of the compiled loop
        (:meth:`usmc.synth.sim.compiled.CompiledRunner.run_many`), or one by one with CVODES."""
        if self.runner is None:
            return [self.run(v, p, t_end, relative) for v, p in cases]
        runner = self.runner
        setups = [runner.setup(initial=self.initial(v, relative), parameters=p, t_end=t_end) for v, p in cases]
        return runner.run_many(setups)


def simulator(
    design_ref: str, controller: str, method: str = "compiled", parameters: tuple = (), gains: dict | None = None
) -> Simulator:
    key = (design_ref, controller, method, parameters, repr(gains))
    if key not in _SIMULATORS:
        _SIMULATORS[key] = Simulator(design_ref, controller, method, parameters, gains)
    return _SIMULATORS[key]


def spec_simulator(spec: SweepSpec, controller: str) -> Simulator:
    """The simulator of one controller of a sweep (its method and fixed parameter overrides)."""
    return simulator(spec.design, controller, spec.method, tuple(sorted(spec.parameters.items())), spec.gains)


def _case(spec: SweepSpec, run: dict) -> tuple[dict, dict]:
    """A planned run's initial values (grid axes) and plant parameters (varied names)."""
    return {a.name: run[a.name] for a in spec.grid}, {v.name: run[v.name] for v in spec.vary}


def _row(run: dict, res) -> dict:
    from usmc.synth.sim.compiled import flatten

    row = dict(run)
    row.update(verdict=res.verdict, t_diverged=res.t_diverged, reason=res.reason)
    row.update({f"metric.{k}": v for k, v in flatten(res.metrics).items()})
    return row


def run_one(spec: SweepSpec, run: dict) -> dict:
    """The result row of one planned run (the planned columns, verdict, t_diverged, reason, metrics)."""
    values, params = _case(spec, run)
    return _row(run, spec_simulator(spec, run["controller"]).run(values, params, spec.t_end, spec.relative))


def run_chunk(spec: SweepSpec, runs: list[dict]) -> list[dict]:
    """Rows of a chunk of runs (the Dask task): each controller's runs in batched calls of its
    compiled loop (the same rows as :func:`run_one` of each, bit for bit)."""
    rows: dict[int, dict] = {}
    for c in dict.fromkeys(r["controller"] for r in runs):
        mine = [r for r in runs if r["controller"] == c]
        results = spec_simulator(spec, c).run_many([_case(spec, r) for r in mine], spec.t_end, spec.relative)
        rows.update({r["run"]: _row(r, res) for r, res in zip(mine, results)})
    return [rows[r["run"]] for r in runs]


# --- runs.csv ---------------------------------------------------------------------------------


def columns(spec: SweepSpec, metric_names: list[str]) -> list[str]:
    return [*FIXED_COLUMNS, *(a.name for a in spec.grid), *(v.name for v in spec.vary), *RESULT_COLUMNS, *metric_names]


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)


def csv_lines(cols: list[str], rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in cols])
    return buf.getvalue()


def read_runs(path: Path) -> tuple[list[str], list[dict]]:
    """Header and rows (strings) of a runs.csv; a last line without its newline (an append cut
    short by a killed process) is not a row."""
    text = Path(path).read_text()
    reader = csv.reader(io.StringIO(text[: text.rfind("\n") + 1]))
    header = next(reader, [])
    rows = [dict(zip(header, r)) for r in reader if len(r) == len(header)]
    return header, rows


# --- the driver -------------------------------------------------------------------------------
