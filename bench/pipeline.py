"""Pipeline benchmark: the stages of ``run(design)`` and of ``usmc synthesize`` (not a test).

All figures are measured in one run, wall and CPU seconds (the machine may be shared: CPU
seconds are the steadier figure), best of ``--repeat`` after one warm-up call:

1. ``usmc.synth.run.run`` for ``rolling-wheel`` and ``segbot``, stage by stage as ``run`` does
   them (verify; linearise and audit; synthesize; the simulations of the compared
   controllers), with the result cache of :mod:`usmc.models.memo` warm and turned off.
2. The synthesis and export of ``usmc synthesize segbot --dt 0.002 --out D`` in process
   (synthesize at 500 Hz, gains.json, render_all), and the whole command as a process
   (imports included).

Run: ``python bench/pipeline.py [--repeat N]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def timed(fn, repeat: int):
    """(result, best wall, best CPU) of ``fn()`` over ``repeat`` calls after one warm-up call."""
    result = fn()
    wall = cpu = float("inf")
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        result = fn()
        wall, cpu = min(wall, time.perf_counter() - w0), min(cpu, time.process_time() - c0)
    return result, wall, cpu


def run_stages(name: str, repeat: int) -> list:
    from usmc.models.accessibility import audit
    from usmc.models.linearise import linearize
    from usmc.models.verify import verify
    from usmc.synth.design.loader import load_design
    from usmc.synth.pipeline import synthesize
    from usmc.synth.run import AUDIT_DEPTH4_MAX_STATES, _non_adaptive, _simulate_all, comparison_controllers, run

    design = load_design(name)
    model = design.model
    at = dict(design.match.at) if design.match is not None else {}
    deeper = 4 if 2 * model.n <= AUDIT_DEPTH4_MAX_STATES else None
    syn = synthesize(design)
    base = _non_adaptive(syn, design)
    stages = [
        ("verify", lambda: verify(model)),
        ("linearise and audit", lambda: (linearize(model, at), audit(model, at, depth=3, deepen_to=deeper))),
        ("synthesize", lambda: synthesize(design)),
        ("simulate", lambda: _simulate_all(design, base, comparison_controllers(design), None)),
        ("run() total", lambda: run(design)),
    ]
    rows = []
    for cache in ("warm", "off"):
        os.environ["USMC_RESULT_CACHE"] = "1" if cache == "warm" else "0"
        for label, fn in stages:
            if cache == "off" and label in ("synthesize", "simulate"):
                continue  # not cached: the same figures as above
            _, wall, cpu = timed(fn, repeat)
            rows.append((f"{name} [{cache} cache] {label}", wall, cpu))
    os.environ.pop("USMC_RESULT_CACHE", None)
    return rows


def synthesize_export(repeat: int) -> list:
    from usmc.jsonio import dumps
    from usmc.synth.design.loader import load_design
    from usmc.synth.export import render_all
    from usmc.synth.pipeline import controller_rate, synthesize

    design = load_design("segbot")
    rate = controller_rate(design, 0.002)
    syn, w1, c1 = timed(lambda: synthesize(design, rate=rate), repeat)
    _, w2, c2 = timed(lambda: (dumps(syn.gains_json()), render_all(syn, dt=0.002)), repeat)
    return [
        ("segbot --dt 0.002: synthesize (500 Hz loop judged)", w1, c1),
        ("segbot --dt 0.002: gains.json + render_all", w2, c2),
    ]


def cli_process(repeat: int) -> list:
    usmc = str(Path(sys.executable).with_name("usmc"))
    with tempfile.TemporaryDirectory() as tmp:

        def once():
            out = Path(tmp) / "D"
            cmd = [usmc, "synthesize", "segbot", "--dt", "0.002", "--out", str(out)]
            subprocess.run(cmd, check=True, capture_output=True)
            for f in out.iterdir():
                f.unlink()
            out.rmdir()

        before = os.times()
        _, wall, _ = timed(once, repeat)
        after = os.times()
    child_cpu = (after.children_user + after.children_system - before.children_user - before.children_system) / (
        repeat + 1
    )
    return [("usmc synthesize segbot --dt 0.002 --out D (process)", wall, child_cpu)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    t0 = time.perf_counter()
    import usmc.synth.run  # noqa: F401  (the imports of the stages, not timed below)

    print(f"imports of usmc.synth.run: {time.perf_counter() - t0:.3f} s wall (first import in this process)")
    rows = run_stages("rolling-wheel", args.repeat) + run_stages("segbot", args.repeat)
    rows += synthesize_export(args.repeat) + cli_process(args.repeat)
    width = max(len(r[0]) for r in rows)
    print(f"{'stage':<{width}}  {'wall [s]':>9}  {'CPU [s]':>9}")
    for label, wall, cpu in rows:
        print(f"{label:<{width}}  {wall:9.3f}  {cpu:9.3f}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average (1 min) at the end: {load:.2f} on {os.cpu_count()} CPUs (read the CPU column when loaded)")


if __name__ == "__main__":
    main()
