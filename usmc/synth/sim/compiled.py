"""Compiled fixed-step closed-loop runs: one generated C function per design, looped in C.

One sample of the loop is a CasADi Function; ``Function.mapaccum`` repeats it over a chunk of
:data:`CHUNK` samples, and the chunk is generated as C, compiled with ``gcc -O2`` and cached on
disk by content hash (:mod:`usmc.synth.sim.cbuild`).  Python calls the chunk about once per
simulated second and sees only the result arrays.

Sampled runs (ZOH at ``rate``), per sample k at t_k:

* the controller step (:func:`usmc.synth.law.controller.step_function`) on the measured state
  x_k + e_k (e_k the measurement noise, drawn in Python as the CVODES runner draws it);
* with DC motors, the duty cycle D_k = sat((R_a tau / K_t + K_b omega_m) / V_s) (thesis eq
  110-113, the controller's constants), held over the sample;
* ``nsub`` classical RK4 substeps of h = dt / nsub of the plant with the held command (the
  motor's torque from D_k and the true motor speed at each stage).

Continuous runs integrate plant and controller together (the controller inside the RK4 right-
hand side) with ``nsub`` substeps per output sample.

Divergence: a sample whose controller status is not 0 ends the run at t_k with the state not
advanced; a state after integration that is not finite, beyond :data:`BLOW_UP` or beyond a
coordinate limit ends it at t_k+1 with that state kept.  Either freezes the accumulated state
inside the loop (the flag of every later sample is 3), and Python stops after that chunk.

Many runs: :meth:`CompiledRunner.run_many` calls the chunk mapped over :data:`BATCH` runs in
the generated C (``Function.map``; run b in the b-th block of columns of every input and
output), all runs advancing chunk by chunk until each has ended or finished; a run's samples
are those of its single run, bit for bit.

Step size: ``nsub = ceil(dt / h_max)``; :func:`step_halving` runs a design at h and h / 2 and
reports the change of every metric (the documented accuracy check, tests/test_compiled.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from usmc import progress
from usmc.synth.law.controller import step_function
from usmc.synth.sim.cbuild import compiled_by_key
from usmc.synth.sim.result import SimulationResult
from usmc.synth.sim.setup import (
    BLOW_UP,
    LOOP_ARGS,
    RunSetup,
    finish,
    loop_parameters,
    output_function,
    prepare,
    rhs_function,
    sampled_metrics,
    state_check,
)

#: Samples per compiled chunk (a divergence is noticed at the end of its chunk).
CHUNK = 100
#: Default largest RK4 substep [s] (the halving check of tests/test_compiled.py holds with it).
H_MAX = 2.5e-3
FLAG_OK, FLAG_STATUS, FLAG_STATE, FLAG_DEAD = 0, 1, 2, 3
CHUNK_NAME = "usmc_chunk"
#: Runs per call of the batched loop (:meth:`CompiledRunner.run_many`; a short batch is padded).
BATCH = 32
BATCH_NAME = "usmc_batch"


def _rk4(rhs: ca.Function, nw: int, m: int, npar: int, h: float) -> ca.Function:
    """One classical RK4 step of w_dot = rhs(t, w, hold, ...) over h (an SX Function)."""
    t, w, hold = ca.SX.sym("t"), ca.SX.sym("w", nw), ca.SX.sym("hold", m)
    pars = [ca.SX.sym(nm, k) for nm, k in zip(LOOP_ARGS[3:], (npar, npar, 4, 4))]
    f = lambda tt, ww: rhs(tt, ww, hold, *pars)
    k1 = f(t, w)
    k2 = f(t + h / 2, w + h / 2 * k1)
    k3 = f(t + h / 2, w + h / 2 * k2)
    k4 = f(t + h, w + h * k3)
    w_next = w + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("rk4", [t, w, hold, *pars], [w_next], LOOP_ARGS, ["w_next"])


def _check(setup: RunSetup) -> ca.Function:
    """``bad(w, lim)``: 1 iff the state is not finite, beyond BLOW_UP, or |q_i| > lim_i."""
    n = setup.model.n
    w, lim = ca.SX.sym("w", setup.nw), ca.SX.sym("lim", n)
    bad = ca.SX(0)
    for i in range(setup.nw):
        bad = ca.logic_or(bad, ca.logic_not(ca.fabs(w[i]) < np.inf))
    for i in range(2 * n):
        bad = ca.logic_or(bad, ca.fabs(w[i]) > BLOW_UP)
    for i in range(n):
        bad = ca.logic_or(bad, ca.fabs(w[i]) > lim[i])
    return ca.Function("check", [w, lim], [bad], ["w", "lim"], ["bad"])


@dataclass(frozen=True)
class _Parts:
    """The SX Functions one sample of the loop is assembled from (see :func:`_body`).

    rhs, outputs: :func:`usmc.synth.sim.setup.rhs_function` and ``output_function``; step: the
    controller step (sampled runs); duty: the controller's duty map of its motors, or None;
    check: :func:`_check`.
    """

    rhs: ca.Function
    outputs: ca.Function
    check: ca.Function
    step: ca.Function | None
    duty: ca.Function | None

    @classmethod
    def of(cls, setup: RunSetup) -> "_Parts":
        step = duty = None
        if setup.rate is not None:
            step = step_function(
                setup.syn, setup.dt, setup.kind, setup.navigation, setup.adaptive_law, controller=setup.ctrl
            )
            if setup.act_ctrl is not None:
                n, m = setup.model.n, setup.model.m
                xs, ua, acs = ca.SX.sym("x", 2 * n), ca.SX.sym("u", m), ca.SX.sym("a", 4)
                act = setup.act_ctrl.with_constants(acs)
                duty = ca.Function("duty", [xs, ua, acs], [act.duty_cycle(ua, setup.act_ctrl.speed(xs))])
        return cls(rhs_function(setup), output_function(setup), _check(setup), step, duty)

    def key(self, setup: RunSetup, nsub: int) -> list[str | bytes]:
        """What fixes the generated chunk: the parts, the step sizes and this module's assembly code."""
        fns = [self.rhs, self.outputs, self.check, self.step, self.duty]
        sizes = (setup.model.n, setup.model.m, len(setup.model.eliminated), setup.nw, len(setup.model.parameters))
        numbers = f"nsub={nsub} dt={setup.dt!r} sampled={setup.rate is not None} sizes={sizes} chunk={CHUNK}"
        return [_ASSEMBLY, numbers, *(fn.serialize() if fn is not None else "-" for fn in fns)]


#: The source of this module: how the parts are assembled into a chunk is part of every cache key.
_ASSEMBLY = Path(__file__).read_bytes()


def _body(setup: RunSetup, nsub: int, parts: _Parts) -> ca.Function:
    """One sample of the loop on acc = (w, t, dead) (see module docstring)."""
    model = setup.model
    n, m, ne, nw, npar = model.n, model.m, len(model.eliminated), setup.nw, len(model.parameters)
    dt, h = setup.dt, setup.dt / nsub
    sampled = setup.rate is not None
    rk4 = _rk4(parts.rhs, nw, m, npar, h)
    acc = ca.MX.sym("acc", nw + 2)
    e = ca.MX.sym("e", 2 * n if sampled else 0)
    pars = [ca.MX.sym(nm, k) for nm, k in zip(LOOP_ARGS[3:], (npar, npar, 4, 4))]
    pp, pc, ac, _ = pars
    lim = ca.MX.sym("lim", n)
    w, t, dead = acc[:nw], acc[nw], acc[nw + 1]
    x, qe = w[: 2 * n], w[2 * n : 2 * n + ne]
    if parts.step is not None:
        xm = x + e
        res = parts.step(t=t, x=xm, qe=qe, z=w[2 * n + ne :], p=pc)
        status = res["status"]
        hold = res["u"] if parts.duty is None else parts.duty(xm, res["u"], ac)
        w_start = ca.vertcat(x, qe, res["z_next"])
    else:
        status = ca.MX(0)
        hold = ca.MX.zeros(m)
        w_start = w
    w_new = w_start
    for j in range(nsub):
        w_new = rk4(t + j * h, w_new, hold, *pars)
    bad = parts.check(w_new, lim)
    ok_ctrl = status == 0
    flag = ca.if_else(dead, FLAG_DEAD, ca.if_else(ok_ctrl, ca.if_else(bad, FLAG_STATE, FLAG_OK), FLAG_STATUS))
    advance = ca.logic_and(ca.logic_not(dead), ok_ctrl)
    acc_next = ca.if_else(advance, ca.vertcat(w_new, t + dt, bad), ca.vertcat(w, t, 1))
    row = ca.densify(ca.vertcat(*parts.outputs(t, w, hold, *pars), status, flag))  # dense: fixed offsets per row
    return ca.Function(
        "sample", [acc, e, *pars, lim], [acc_next, row], ["acc", "e", *LOOP_ARGS[3:], "lim"], ["acc_next", "row"]
    )


def _chunk(setup: RunSetup, nsub: int, parts: _Parts) -> ca.Function:
    """The compiled chunk of :data:`CHUNK` samples; assembled and compiled only when not cached."""

    def make() -> list[ca.Function]:
        inner = _body(setup, nsub, parts).mapaccum(CHUNK_NAME, CHUNK, [0], [0])  # CasADi names it sample_acc...
        args = inner.mx_in()
        return [ca.Function(CHUNK_NAME, args, inner.call(args), inner.name_in(), inner.name_out())]

    what = f"the sampled loop with the {setup.kind} controller"
    return compiled_by_key(parts.key(setup, nsub), make, [CHUNK_NAME], CHUNK_NAME, what=what)[CHUNK_NAME]


def _batch(setup: RunSetup, nsub: int, parts: _Parts) -> ca.Function:
    """:data:`BATCH` independent runs of one chunk each in one call: the chunk mapped in the
    generated C (``Function.map``), run b's inputs and outputs in the b-th block of columns."""

    def make() -> list[ca.Function]:
        inner = _body(setup, nsub, parts).mapaccum(CHUNK_NAME, CHUNK, [0], [0]).map(BATCH)
        args = inner.mx_in()
        return [ca.Function(BATCH_NAME, args, inner.call(args), inner.name_in(), inner.name_out())]

    return compiled_by_key([*parts.key(setup, nsub), f"batch={BATCH}"], make, [BATCH_NAME], BATCH_NAME)[BATCH_NAME]


def _row_layout(setup: RunSetup) -> dict[str, slice]:
    """Where u, duty, V, q_des, p_des, status and flag sit in a row of the chunk's ``row`` output."""
    sizes = {"u": setup.model.m, "duty": setup.model.m, "V": 1, "q_des": setup.model.n}
    sizes["p_des"] = 2 if setup.ctrl.path is not None else 0
    sizes["v_des"] = setup.model.n
    sizes.update(status=1, flag=1)
    out, i = {}, 0
    for k, size in sizes.items():
        out[k] = slice(i, i + size)
        i += size
    return out


@dataclass(frozen=True)
class CompiledRunner:
    """A design's closed loop compiled for repeated runs (see module docstring).

    Build once with :meth:`build`; :meth:`run` simulates from any initial values and plant
    parameters (the controller keeps the design's).  ``chunk`` is the compiled Function.
    """

    design: Any
    kind: str
    navigation: bool | None
    rate: float | None
    nsub: int
    base: RunSetup = field(repr=False)
    chunk: ca.Function = field(repr=False)
    final: ca.Function = field(repr=False)

    @classmethod
    def build(
        cls,
        design,
        controller: str = "usmc",
        navigation: bool | None = None,
        rate: float | None = None,
        continuous: bool = False,
        synthesis=None,
        h_max: float = H_MAX,
        nsub: int | None = None,
        dt: float = 0.01,
    ) -> "CompiledRunner":
        """Generate, compile (or find in the cache) and load the loop of a design.

        Parameters
        ----------
        rate : float, optional
            Sample rate [Hz] (default: the design's ``simulation.rate``; continuous if neither
            or ``continuous``).
        h_max : float
            Largest RK4 substep [s]; ``nsub`` (substeps per sample) overrides it.
        dt : float
            Output period of continuous runs [s].
        """
        base = prepare(
            design, controller, synthesis=synthesis, navigation=navigation, rate=rate, continuous=continuous, dt=dt
        )
        return cls.from_setup(base, h_max=h_max, nsub=nsub)

    @classmethod
    def from_setup(cls, base: RunSetup, h_max: float = H_MAX, nsub: int | None = None) -> "CompiledRunner":
        """The runner of a resolved run's loop (its design, controller, rate and step; the run's own
        initial values, parameters and span do not enter the compiled loop)."""
        nsub = int(nsub) if nsub else max(1, math.ceil(base.dt / h_max - 1e-9))
        parts = _Parts.of(base)
        chunk = _chunk(base, nsub, parts)
        return cls(base.design, base.kind, base.navigation, base.rate, nsub, base, chunk, parts.outputs)

    @property
    def h(self) -> float:
        """The RK4 substep [s]."""
        return self.base.dt / self.nsub

    def setup(self, **options) -> RunSetup:
        """A run's set-up over this runner's controller (options of :func:`prepare`)."""
        return prepare(
            self.design,
            self.kind,
            synthesis=self.base.syn,
            navigation=self.navigation,
            rate=self.rate,
            continuous=self.rate is None,
            dt=self.base.dt,
            base=self.base,
            **options,
        )

    def run(self, **options) -> SimulationResult:
        """Simulate one run (options of :func:`prepare`: initial, parameters, t_end, noise, seed, ...)."""
        return self.run_setup(self.setup(**options))

    def run_setup(self, s: RunSetup) -> SimulationResult:
        T = s.time_grid()
        N = len(T) - 1
        noise = s.noise() if s.rate is not None else np.zeros((N, 0))
        pars = loop_parameters(s)
        lim = s.limit_vector()
        layout = _row_layout(s)
        flag_row = layout["flag"].start
        # Inputs and outputs as numpy buffers (column-major (rows, CHUNK) = C-order (CHUNK, rows)).
        acc = np.r_[s.w0(), 0.0, 0.0]
        e = np.zeros((CHUNK, noise.shape[1]))
        ins = [acc, e] + [np.ascontiguousarray(np.tile(pars[k], (CHUNK, 1))) for k in LOOP_ARGS[3:]]
        ins.append(np.ascontiguousarray(np.tile(lim, (CHUNK, 1))))
        buf, evaluate = self.chunk.buffer()
        for i, arr in enumerate(ins):
            buf.set_arg(i, memoryview(arr))  # type: ignore[call-arg, arg-type]
        states, rows = [], []
        done, first = 0, None
        while done < N and first is None:
            take = min(CHUNK, N - done)
            e[:take] = noise[done : done + take]
            A, R = np.empty((CHUNK, s.nw + 2)), np.empty((CHUNK, flag_row + 1))
            buf.set_res(0, memoryview(A))  # type: ignore[call-arg, arg-type]
            buf.set_res(1, memoryview(R))  # type: ignore[call-arg, arg-type]
            evaluate()
            states.append(A[:take])
            rows.append(R[:take])
            bad = np.flatnonzero(R[:take, flag_row] != FLAG_OK)
            if bad.size:
                first = done + int(bad[0])
            acc[:] = A[-1]
            done += take
            progress.advance("simulating", done * s.dt, N * s.dt, "s")
        S = np.vstack(states) if states else np.zeros((0, s.nw + 2))
        D = np.vstack(rows) if rows else np.zeros((0, flag_row + 1))
        data = {k: D[:, sl] for k, sl in layout.items()}
        return self._assemble(s, T, S[:, : s.nw], data, first)

    def run_many(self, setups: list[RunSetup]) -> list[SimulationResult]:
        """The runs of ``setups`` (each from :meth:`setup`), :data:`BATCH` at a time in one call
        of the batched loop; each result equals :meth:`run_setup` of its set-up bit for bit (the
        same generated sample, the same inputs; runs that ended or finished early are carried
        along frozen, their extra samples dropped)."""
        fn = self.__dict__.setdefault("_batch_cache", {})
        if "fn" not in fn:
            fn["fn"] = _batch(self.base, self.nsub, _Parts.of(self.base))
        out: list[SimulationResult] = []
        for i in range(0, len(setups), BATCH):
            out.extend(self._run_batch(fn["fn"], setups[i : i + BATCH]))
        return out

    def _run_batch(self, batch: ca.Function, group: list[RunSetup]) -> list[SimulationResult]:
        s0 = group[0]
        padded = group + [s0] * (BATCH - len(group))
        grids = [s.time_grid() for s in group]
        Ns = [len(T) - 1 for T in grids]
        noises = [s.noise() if s.rate is not None else np.zeros((N, 0)) for s, N in zip(group, Ns)]
        layout = _row_layout(s0)
        flag_row = layout["flag"].start
        # Column-major (rows, CHUNK * BATCH) blocks = C-order (BATCH, CHUNK, rows).
        acc = np.ascontiguousarray([np.r_[s.w0(), 0.0, 0.0] for s in padded])
        e = np.zeros((BATCH, CHUNK, noises[0].shape[1]))
        pars = [loop_parameters(s) for s in padded]
        ins = [acc, e]
        for k in LOOP_ARGS[3:]:
            ins.append(np.ascontiguousarray([np.tile(p[k], (CHUNK, 1)) for p in pars]))
        ins.append(np.ascontiguousarray([np.tile(s.limit_vector(), (CHUNK, 1)) for s in padded]))
        buf, evaluate = batch.buffer()
        for i, arr in enumerate(ins):
            buf.set_arg(i, memoryview(arr))  # type: ignore[call-arg, arg-type]
        nb = len(group)
        states: list[list] = [[] for _ in group]
        rows: list[list] = [[] for _ in group]
        first: list[int | None] = [None] * nb
        active = [True] * nb
        done = 0
        while any(active):
            for b in range(nb):
                if active[b]:
                    take = min(CHUNK, Ns[b] - done)
                    e[b, :take] = noises[b][done : done + take]
            A, R = np.empty((BATCH, CHUNK, s0.nw + 2)), np.empty((BATCH, CHUNK, flag_row + 1))
            buf.set_res(0, memoryview(A))  # type: ignore[call-arg, arg-type]
            buf.set_res(1, memoryview(R))  # type: ignore[call-arg, arg-type]
            evaluate()
            for b in range(nb):
                if not active[b]:
                    continue
                take = min(CHUNK, Ns[b] - done)
                states[b].append(A[b, :take])
                rows[b].append(R[b, :take])
                bad = np.flatnonzero(R[b, :take, flag_row] != FLAG_OK)
                if bad.size:
                    first[b] = done + int(bad[0])
                active[b] = first[b] is None and done + take < Ns[b]
            acc[:] = A[:, -1]
            done += CHUNK
        results = []
        for b, s in enumerate(group):
            S = np.vstack(states[b]) if states[b] else np.zeros((0, s.nw + 2))
            D = np.vstack(rows[b]) if rows[b] else np.zeros((0, flag_row + 1))
            data = {k: D[:, sl] for k, sl in layout.items()}
            results.append(self._assemble(s, grids[b], S[:, : s.nw], data, first[b]))
        return results

    def _assemble(self, s: RunSetup, T: np.ndarray, states, data: dict, first: int | None) -> SimulationResult:
        verdict, t_div, reason = "ok", None, ""
        if first is None:
            k_end = len(T) - 1  # samples run
        elif int(data["flag"][first, 0]) == FLAG_STATUS:
            k_end = first
            verdict, t_div, reason = "diverged", float(T[first]), f"controller status {int(data['status'][first, 0])}"
        else:
            k_end = first + 1
        W = np.vstack([s.w0(), states[:k_end]])
        if first is not None and k_end == first + 1:
            verdict, t_div, reason = "diverged", float(T[first + 1]), state_check(s, W[-1])
        T = T[: len(W)]
        m = s.model.m
        holds = data["duty"][:k_end] if s.rate is not None else np.zeros((k_end, m))
        last_hold = holds[-1] if len(holds) else np.zeros(m)
        fin = self._final(T[-1], W[-1], last_hold, loop_parameters(s))
        keys = ("u", "duty", "V", "q_des", "p_des", "v_des")
        out = {k: np.vstack([data[k][:k_end], fin[k].reshape(1, -1)]) for k in keys}
        holds = np.vstack([holds, last_hold.reshape(1, m)])
        return finish(s, T, W, holds, verdict, t_div, reason, out, self._sampled_metrics(s))

    def _final(self, t: float, w: np.ndarray, hold: np.ndarray, pars: dict) -> dict:
        """The outputs at the last instant (``final`` by name, through numpy buffers)."""
        fn = self.final
        args = {"t": np.array([t], dtype=float), "w": w, "hold": hold, **pars}
        buf, evaluate = fn.buffer()
        keep = []
        for i, name in enumerate(fn.name_in()):
            a = np.ascontiguousarray(args[name], dtype=float)
            keep.append(a)
            buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        out = {name: np.zeros(fn.nnz_out(i)) for i, name in enumerate(fn.name_out())}
        for i, name in enumerate(fn.name_out()):
            buf.set_res(i, memoryview(out[name]))  # type: ignore[call-arg, arg-type]
        evaluate()
        return {name: self._dense(i, v) for i, (name, v) in enumerate(out.items())}

    def _dense(self, i: int, nz: np.ndarray) -> np.ndarray:
        """Output i of ``final`` as a dense vector from its nonzeros."""
        sp = self.final.sparsity_out(i)
        if sp.is_dense():
            return nz
        return np.asarray(ca.DM(sp, nz).full()).ravel()

    def _sampled_metrics(self, s: RunSetup) -> dict:
        """Spectral radius and rate of a sampled run (the design's, computed once per runner)."""
        if s.rate is None:
            return {}
        cache = self.__dict__.setdefault("_extra_cache", {})
        if "extra" not in cache:
            cache["extra"] = sampled_metrics(s)
        return cache["extra"]


def step_halving(design, synthesis, controller: str = "usmc", nsub: int | None = None, **options) -> dict:
    """Metrics at the runner's substep h and at h / 2, and their largest absolute change.

    Returns ``{"h": h, "metrics_h": ..., "metrics_h2": ..., "max_change": {metric: |diff|}}``
    over the scalar metrics (nested tables flattened with dots).
    """
    r1 = CompiledRunner.build(design, controller, nsub=nsub, synthesis=synthesis)
    r2 = CompiledRunner.build(design, controller, nsub=2 * r1.nsub, synthesis=synthesis)
    a, b = flatten(r1.run(**options).metrics), flatten(r2.run(**options).metrics)
    change = {k: abs(a[k] - b[k]) for k in a if k in b and a[k] is not None and b[k] is not None}
    return {"h": r1.h, "metrics_h": a, "metrics_h2": b, "max_change": change}


def flatten(metrics: dict, prefix: str = "") -> dict:
    """Scalar metrics with nested tables flattened to ``table.key`` (lists are dropped)."""
    out: dict = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        elif value is None or isinstance(value, (int, float, np.floating, np.integer)):
            out[name] = None if value is None else float(value)
    return out


def with_nsub(runner: CompiledRunner, nsub: int) -> CompiledRunner:
    """The same loop with ``nsub`` substeps per sample (compiled if new)."""
    return replace(runner, nsub=nsub, chunk=_chunk(runner.base, nsub, _Parts.of(runner.base)))
