"""Simulation benchmark and the Table 12 sweep (not a test).

1. Speed, simulated seconds per wall second, all measured in one run (and per CPU second,
   since the machine may be shared): the Segbot hardware figure-8 (design
   ``segbot-hw-figure8``, 62.8 s at 100 Hz with DC motors) with the compiled runner and with
   the CVODES reference in process, and as a whole ``usmc simulate`` process (start-up
   included; when the environment forbids bytecode files, PYTHONDONTWRITEBYTECODE, also with
   bytecode cached as a normal installation has it); the planar Segbot (design ``segbot``)
   continuous with CVODES.  Accuracy: the compiled runner's position metric against the
   CVODES reference.  The two targets, whole process >= 50x and continuous >= 60x, are
   printed with their ratios.
2. Thesis Table 12: the Segbot hardware on the figure-8 of eq 124 at 100 Hz with DC-motor
   saturation (design ``segbot-hw-figure8``), mean position error over the second lap for
   each row of navigational gains, USMC and linear inner loops, beside the thesis's measured
   column (the robot).  Only what the simulation shows is claimed.

Run: ``python bench/simulate.py [--quick | --speed]``.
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
from usmc.synth.run import simulate

TABLE12 = [  # k1, k2, k3, k4, k5, thesis USMC [m], thesis linear [m]
    (0.1, 1, 2, 0, 0, 0.160, 0.181),
    (0.5, 30, 10.95445, 0, 0, 0.066, 0.075),
    (0.3, 5, 4.472136, 0, 0, 0.106, 0.118),
    (1, 5, 4.472136, 0, 0, 0.058, 0.059),
    (0.1, 5, 4.472136, 0, 0, 0.140, 0.148),
    (0.5, 30, 10.95445, 200, 0, 0.053, 0.059),
    (1.1, 50, 14.14214, 500, 100, 0.037, 0.038),
]


#: The targets: whole ``usmc simulate segbot-hw-figure8`` process, continuous segbot with CVODES.
PROCESS_TARGET, CONTINUOUS_TARGET = 50.0, 60.0


def _timed(fn, repeat: int = 1):
    """(result, wall, CPU) of the fastest of ``repeat`` calls after a warm-up call."""
    fn()  # warm: compiled libraries built or loaded, synthesis cached
    best = None
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        res = fn()
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        if best is None or wall < best[1]:
            best = (res, wall, cpu)
    return best


def _process(args: list[str], env: dict, repeat: int) -> tuple[float, float, float]:
    """(min wall, median wall, CPU of the fastest) of ``usmc ARGS`` as a new process."""
    usmc = os.path.join(os.path.dirname(sys.executable), "usmc")
    subprocess.run([usmc, *args], check=True, capture_output=True, env=env)  # warm: caches, bytecode
    runs = []
    for _ in range(repeat):
        w0, t0 = time.perf_counter(), os.times()
        subprocess.run([usmc, *args], check=True, capture_output=True, env=env)
        t1 = os.times()
        cpu = (t1.children_user - t0.children_user) + (t1.children_system - t0.children_system)
        runs.append((time.perf_counter() - w0, cpu))
    runs.sort()
    return runs[0][0], runs[len(runs) // 2][0], runs[0][1]


def _process_envs() -> list[tuple[str, dict]]:
    """The environment as it is, and (if it forbids bytecode files) with bytecode cached in the user cache."""
    from usmc.cache import cache_folder

    env = {**os.environ, "USMC_PROGRESS": "0"}
    out = [("as configured" + (", no bytecode files" if env.get("PYTHONDONTWRITEBYTECODE") else ""), env)]
    if env.get("PYTHONDONTWRITEBYTECODE"):
        cached = {k: v for k, v in env.items() if k != "PYTHONDONTWRITEBYTECODE"}
        cached["PYTHONPYCACHEPREFIX"] = str(cache_folder("pycache"))
        out.append(("bytecode cached", cached))
    return out


def throughput(repeat: int = 3):
    hw, seg = load_design("segbot-hw-figure8"), load_design("segbot")
    syn_hw, syn_seg = synthesize(hw), synthesize(seg)
    from usmc.synth.sim.compiled import CompiledRunner

    runner = CompiledRunner.build(hw, synthesis=syn_hw)
    rows = [
        ("segbot-hw-figure8 compiled", *_timed(lambda: simulate(hw, synthesis=syn_hw, method="compiled"), repeat)),
        ("segbot-hw-figure8 CompiledRunner.run", *_timed(runner.run, repeat)),
        ("segbot-hw-figure8 CVODES", *_timed(lambda: simulate(hw, synthesis=syn_hw, method="cvodes"))),
        ("segbot continuous CVODES", *_timed(lambda: simulate(seg, synthesis=syn_seg, method="cvodes"), repeat)),
    ]
    print("speed: simulated seconds per wall second (x real) and per CPU second (x CPU); in process, best of")
    print(f"{repeat} after a warm-up; whole processes: fastest and median of {repeat + 2} after a warm-up")
    print(f"{'run':<60} {'sim [s]':>8} {'wall [s]':>9} {'x real':>8} {'x CPU':>8}  verdict")
    for label, res, wall_i, cpu_i in rows:
        T = float(res.t[-1])
        print(f"{label:<60} {T:8.2f} {wall_i:9.3f} {T / wall_i:8.0f} {T / cpu_i:8.0f}  {res.verdict}")
    T = float(rows[0][1].t[-1])
    ratios = {}
    for label, env in _process_envs():
        fastest, median, cpu = _process(["simulate", "segbot-hw-figure8", "--json"], env, repeat + 2)
        name = f"usmc simulate segbot-hw-figure8 ({label})"
        print(f"{name:<60} {T:8.2f} {fastest:9.3f} {T / fastest:8.0f} {T / cpu:8.0f}  median {median:.3f} s")
        ratios[label] = (T / fastest, T / median)
    a, b = rows[2][1].metrics, rows[0][1].metrics  # CVODES, compiled
    print(
        f"accuracy: mean position error over the second lap, CVODES {a['mean_position_error']:.6f} m, compiled "
        f"{b['mean_position_error']:.6f} m, difference {abs(a['mean_position_error'] - b['mean_position_error']):.2e} m"
    )
    seg_res, seg_wall = rows[3][1], rows[3][2]
    print("targets:")
    for label, (best, med) in ratios.items():
        verdict = "met" if med >= PROCESS_TARGET else "met by the fastest run" if best >= PROCESS_TARGET else "missed"
        target = f"target >= {PROCESS_TARGET:.0f}x"
        print(f"  whole process ({label}): {best:.0f}x fastest, {med:.0f}x median ({target}): {verdict}")
    cont = float(seg_res.t[-1]) / seg_wall
    print(
        f"  continuous segbot, CVODES in process: {cont:.0f}x (target >= {CONTINUOUS_TARGET:.0f}x): "
        f"{'met' if cont >= CONTINUOUS_TARGET else 'missed'}"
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
    ap.add_argument("--speed", action="store_true", help="throughput only (no Table 12)")
    args = ap.parse_args()
    throughput()
    if args.speed:
        return
    table12(TABLE12[2:3] if args.quick else TABLE12)


if __name__ == "__main__":
    main()
