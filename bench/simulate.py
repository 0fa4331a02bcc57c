"""Simulation benchmark and the Table 12 sweep (not a test).

1. Simulated seconds per wall second for the planar Segbot figure-8 (design ``segbot``),
   continuous and sampled at 100 Hz, measured in the same run.
2. Thesis Table 12: the Segbot hardware on the figure-8 of eq 124 at 100 Hz with DC-motor
   saturation (design ``segbot-hw-figure8``), mean position error over the second lap for
   each row of navigational gains, USMC and linear inner loops, beside the thesis's measured
   column (the robot).  Only what the simulation shows is claimed.

Run: ``python bench/simulate.py [--quick]``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from usmc.synth.design.loader import load_design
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


def throughput():
    design = load_design("segbot")
    rows = []
    # At 100 Hz this design (7 m/s commanded from rest, ~100 N m peaks) loses the body in 0.05 s;
    # 200 Hz is the slowest rate that completes, so both are shown.
    for label, rate in (("continuous", None), ("100 Hz ZOH", 100.0), ("200 Hz ZOH", 200.0)):
        t0 = time.perf_counter()
        res = simulate(design, rate=rate)
        wall = time.perf_counter() - t0
        rows.append((label, float(res.t[-1]), wall, float(res.t[-1]) / wall, res.verdict))
    print("segbot figure-8 (two laps)")
    print(f"{'mode':<12} {'simulated [s]':>14} {'wall [s]':>9} {'sim s / wall s':>15}  verdict")
    for label, sim_t, wall, ratio, verdict in rows:
        print(f"{label:<12} {sim_t:14.2f} {wall:9.2f} {ratio:15.1f}  {verdict}")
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
