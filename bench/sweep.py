"""Sweep benchmark (not a test): runs per second on 1 and 2 Dask workers, and a 10,000-run sweep.

The holonomic Segbot's region of attraction in the initial lean (design ``segbot-holonomic``,
USMC, 5 s per run, compiled fixed-step runner): the same grid on a LocalCluster of 1 and of
2 worker processes (cluster start-up included, and reported apart), then a 10,000-run grid
(theta x theta_dot, 100 x 100) on 2 workers.

Run: ``python bench/sweep.py [--quick]`` (quick: 400 runs, no 10,000-run sweep).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from usmc.synth.sim.sweep import Axis, SweepSpec
from usmc.synth.sim.sweep_run import execute


def timed_sweep(spec: SweepSpec, workers: int) -> tuple[float, dict]:
    folder = Path(tempfile.mkdtemp(prefix="usmc-bench-"))
    try:
        t0 = time.perf_counter()
        summary = execute(spec, folder / "out", workers=workers)
        return time.perf_counter() - t0, summary
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    n = 400 if args.quick else 1000
    spec = SweepSpec("segbot-holonomic", grid=(Axis("theta", -1.5, 1.5, n),), t_end=5.0)
    print(f"{'sweep':<44} {'runs':>6} {'wall [s]':>9} {'runs/s':>8}  success")
    for workers in (0, 1, 2):
        wall, s = timed_sweep(spec, workers)
        label = "in process (no Dask)" if workers == 0 else f"LocalCluster, {workers} worker(s)"
        rate = s["runs"] / wall
        print(f"{label:<44} {s['runs']:6d} {wall:9.2f} {rate:8.1f}  {s['success_fraction']:.3f}", flush=True)
    if not args.quick:
        big = SweepSpec(
            "segbot-holonomic", grid=(Axis("theta", -1.5, 1.5, 100), Axis("theta_dot", -3.0, 3.0, 100)), t_end=5.0
        )
        wall, s = timed_sweep(big, 2)
        print(
            f"{'10,000 runs (theta x theta_dot), 2 workers':<44} {s['runs']:6d} {wall:9.2f} {s['runs'] / wall:8.1f}  "
            f"{s['success_fraction']:.3f}"
        )


if __name__ == "__main__":
    main()
