"""Simulation benchmark and the Table 12 sweep (not a test).

1. Speed, simulated seconds per wall second, all measured in one run (and per CPU second,
   since the machine may be shared): the Segbot hardware figure-8 (design
   ``segbot-hw-figure8``, 62.8 s at 100 Hz with DC motors) with the compiled runner and with
   the CVODES reference in process, and as a whole ``usmc simulate`` process (start-up
   included); the planar Segbot (design ``segbot``) continuous with CVODES.  Accuracy: the
   compiled runner's position metric against the CVODES reference.
2. Thesis Table 12: the Segbot hardware on the figure-8 of eq 124 at 100 Hz with DC-motor
   saturation (design ``segbot-hw-figure8``), mean position error over the second lap for
   each row of navigational gains, USMC and linear inner loops, beside the thesis's measured
   column (the robot).  Only what the simulation shows is claimed.

Run: ``python bench/simulate.py [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np

from usmc.synth.design.loader import load_design
from usmc.synth.pipeline import synthesize
from usmc.synth.sim.runner import simulate

TABLE12 = [  # k1, k2, k3, k4, k5, thesis USMC [m], thesis linear [m]
    (0.1, 1, 2, 0, 0, 0.160, 0.181),
    (0.5, 30, 10.95445, 0, 0, 0.066, 0.075),
    (0.3, 5, 4.472136, 0, 0, 0.106, 0.118),
    (1, 5, 4.472136, 0, 0, 0.058, 0.059),
    (0.1, 5, 4.472136, 0, 0, 0.140, 0.148),
    (0.5, 30, 10.95445, 200, 0, 0.053, 0.059),
    (1.1, 50, 14.14214, 500, 100, 0.037, 0.038),
]


def _timed(fn):
    fn()  # warm: compiled libraries built or loaded, synthesis cached
    w0, c0 = time.perf_counter(), time.process_time()
    res = fn()
    return res, time.perf_counter() - w0, time.process_time() - c0


def throughput():
    hw, seg = load_design("segbot-hw-figure8"), load_design("segbot")
    syn_hw, syn_seg = synthesize(hw), synthesize(seg)
    from usmc.synth.sim.compiled import CompiledRunner

    runner = CompiledRunner.build(hw, synthesis=syn_hw)
    rows = [("segbot-hw-figure8 CompiledRunner.run", *_timed(runner.run))]
    for label, d, syn, method in (
        ("segbot-hw-figure8 compiled", hw, syn_hw, "compiled"),
        ("segbot-hw-figure8 CVODES", hw, syn_hw, "cvodes"),
        ("segbot continuous CVODES", seg, syn_seg, "cvodes"),
    ):
        res, wall, cpu = _timed(lambda: simulate(d, synthesis=syn, method=method))
        rows.append((label, res, wall, cpu))
    rows[0], rows[1] = rows[1], rows[0]
    usmc = os.path.join(os.path.dirname(sys.executable), "usmc")
    w0 = time.perf_counter()
    t0 = os.times()
    subprocess.run([usmc, "simulate", "segbot-hw-figure8", "--json"], check=True, capture_output=True)
    t1 = os.times()
    wall = time.perf_counter() - w0
    cpu = (t1.children_user - t0.children_user) + (t1.children_system - t0.children_system)
    print("speed (simulated s per wall s, and per CPU s of this process)")
    print(f"{'run':<40} {'sim [s]':>8} {'wall [s]':>9} {'x real':>8} {'x CPU':>8}  verdict")
    for label, res, wall_i, cpu_i in rows:
        T = float(res.t[-1])
        print(f"{label:<40} {T:8.2f} {wall_i:9.3f} {T / wall_i:8.0f} {T / cpu_i:8.0f}  {res.verdict}")
    T = float(rows[0][1].t[-1])
    print(f"{'usmc simulate segbot-hw-figure8 (process)':<40} {T:8.2f} {wall:9.3f} {T / wall:8.0f} {T / cpu:8.0f}")
    a, b = rows[2][1].metrics, rows[0][1].metrics  # CVODES, compiled
    print(
        f"accuracy: mean position error over the second lap, CVODES {a['mean_position_error']:.6f} m, compiled "
        f"{b['mean_position_error']:.6f} m, difference {abs(a['mean_position_error'] - b['mean_position_error']):.2e} m"
    )
    print()


def table12(rows):
    design = load_design("segbot-hw-figure8")
    print("Table 12: segbot-hw figure-8 (eq 124, r = 1.8 m, omega = 0.2 rad/s), 100 Hz, DC-motor saturation;")
    print("mean position error over the second lap [m]; thesis column = the real robot")
    print(
        f"{'k1':>4} {'k2':>4} {'k3':>9} {'k4':>4} {'k5':>4} | {'USMC sim':>9} {'lin sim':>8} {'sat USMC':>8} |"
        f" {'USMC robot':>10} {'lin robot':>9}"
    )
    for k1, k2, k3, k4, k5, robot_s, robot_l in rows:
        nav = {**design.navigation, "k1": k1, "k2": k2, "k3": k3, "k4": k4, "k5": k5}
        d = replace(design, navigation=nav)
        out = {}
        for c in ("usmc", "linear"):
            res = simulate(d, c)
            out[c] = res
        fmt = lambda r: f"{r.metrics['mean_position_error']:.3f}" if r.verdict == "ok" else f"div@{r.t_diverged:.1f}"
        print(
            f"{k1:4g} {k2:4g} {k3:9.5g} {k4:4g} {k5:4g} | {fmt(out['usmc']):>9} {fmt(out['linear']):>8} "
            f"{out['usmc'].metrics.get('saturated_fraction', np.nan):8.2f} | {robot_s:10.3f} {robot_l:9.3f}",
            flush=True,
        )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="throughput and the eq 126 row only")
    args = ap.parse_args()
    throughput()
    table12(TABLE12[2:3] if args.quick else TABLE12)


if __name__ == "__main__":
    main()
