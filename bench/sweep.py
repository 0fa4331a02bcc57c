"""Sweep benchmark (not a test): the cost of a run in a sweep against the compiled single run,
and the overhead of Dask against the ideal, for 10^3, 10^4 and 10^5 runs on 1 and 2 workers.

The holonomic Segbot's region of attraction (design ``segbot-holonomic``, USMC, compiled
fixed-step runner) over a theta x theta_dot grid.  Measured in one run of this script:

* ``single``: one run by ``CompiledRunner.run`` (what ``usmc simulate --method compiled``
  costs once the loop is built), per run, for the run length of each sweep;
* ``batched``: the runs of one Dask task simulated in this process by ``run_chunk`` (batched
  calls of the compiled loop), per run: the floor a sweep can reach;
* each sweep's wall time on a LocalCluster of 1 and of 2 worker processes (cluster start-up,
  planning, the summary and roa.png included), as a ratio to the ideal N * batched / workers;
  and the speed-up from 1 to 2 workers.

10^3 and 10^4 runs simulate 2 s each; 10^5 runs simulate 0.5 s each (short runs, to keep the
benchmark within minutes).  The small sweep also runs in process (no cluster): the path taken
by default below ``IN_PROCESS_RUNS`` runs.

Run: ``python bench/sweep.py [--quick]`` (quick: 10^3 and 10^4 only).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from usmc.synth.design.loader import load_design
from usmc.synth.pipeline import synthesize
from usmc.synth.sim.sweep import Axis, SweepSpec, plan, run_chunk, spec_simulator
from usmc.synth.sim.sweep_run import IN_PROCESS_RUNS, execute

DESIGN = "segbot-holonomic"


def grid(n1: int, n2: int, t_end: float) -> SweepSpec:
    return SweepSpec(DESIGN, grid=(Axis("theta", -1.5, 1.5, n1), Axis("theta_dot", -3.0, 3.0, n2)), t_end=t_end)


def per_run_costs(t_end: float, n: int = 640) -> tuple[float, float]:
    """(single, batched) seconds per run of ``t_end`` s in this process (module docstring)."""
    d = load_design(DESIGN)
    syn = synthesize(d, strict=False)
    spec = replace(grid(n // 20, 20, t_end), gains={"Lambda": syn.Lambda.tolist(), "Kd": syn.Kd.tolist()})
    runs = plan(spec, d)
    sim = spec_simulator(spec, "usmc")
    run_chunk(spec, runs[:64])  # warm: the batched loop built or loaded
    t0 = time.perf_counter()
    for r in runs[: n // 4]:
        sim.run({"theta": r["theta"], "theta_dot": r["theta_dot"]}, {}, t_end, False)
    single = (time.perf_counter() - t0) / (n // 4)
    t0 = time.perf_counter()
    run_chunk(spec, runs)
    return single, (time.perf_counter() - t0) / n


def timed_sweep(spec: SweepSpec, workers: int) -> float:
    folder = Path(tempfile.mkdtemp(prefix="usmc-bench-"))
    try:
        t0 = time.perf_counter()
        execute(spec, folder / "out", workers=workers)
        return time.perf_counter() - t0
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    sizes = [(50, 20, 2.0), (500, 20, 2.0)] + ([] if args.quick else [(500, 200, 0.5)])
    costs = {t: per_run_costs(t) for t in sorted({t for _, _, t in sizes})}
    print(f"per run in process: {DESIGN}, compiled loop; sweeps of {IN_PROCESS_RUNS} runs or fewer run in process")
    print(f"{'run length':>10} {'single [ms]':>12} {'batched [ms]':>13} {'single / batched':>17}")
    for t, (single, batched) in costs.items():
        print(f"{t:>9.1f}s {1e3 * single:12.3f} {1e3 * batched:13.3f} {single / batched:17.2f}")
    print()
    head = f"{'runs':>7} {'run':>5} {'workers':>8} {'wall [s]':>9} {'per run [ms]':>13}"
    print(head + f" {'/ batched':>10} {'/ single':>9} {'wall / ideal':>13} {'1 -> 2 speed-up':>16}")
    for n1, n2, t in sizes:
        spec = grid(n1, n2, t)
        n = n1 * n2
        single, batched = costs[t]
        walls = {}
        for workers in (0, 1, 2) if n <= IN_PROCESS_RUNS else (1, 2):
            wall = timed_sweep(spec, workers)
            walls[workers] = wall
            lanes = max(1, workers)
            per = wall * lanes / n
            ideal = n * batched / lanes
            speed = f"{walls[1] / wall:16.2f}" if workers == 2 else f"{'':>16}"
            label = "in proc" if workers == 0 else str(workers)
            print(
                f"{n:7d} {t:4.1f}s {label:>8} {wall:9.2f} {1e3 * per:13.3f} {per / batched:10.2f} "
                f"{per / single:9.2f} {wall / ideal:13.2f} {speed}",
                flush=True,
            )


if __name__ == "__main__":
    main()
