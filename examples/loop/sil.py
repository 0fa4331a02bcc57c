"""Software in the loop: usmc's plant simulation against the exported usmc_update, in C or in Python.

    python examples/loop/sil.py [--design segbot-hw-figure8-sensors] [--c] [--t-end 62.83] [--exact]

Synthesises the design, exports usmc_update (update.h, update.c, update.py) into a build
folder, and closes the 100 Hz loop: at every sample the plant's simulated sensors (quantised
encoders, gyro with noise and bias, accelerometer with noise and the body's own acceleration)
go to usmc_update, whose duty cycles drive the simulated motors over the sample.  ``--c``
compiles update.c with loop_main.c and talks to it through a pipe (one line per sample);
otherwise the generated update.py is imported.  Prints the tracking error per lap, the
estimation errors, and with ``--exact`` the same run with the exact state for comparison.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from usmc.synth.design.loader import load_design
from usmc.synth.export.update import render_update
from usmc.synth.pipeline import synthesize
from usmc.synth.sim.runner import simulate
from usmc.synth.sim.sensors import simulate_sensors

HERE = Path(__file__).resolve().parent


def export(syn, dt: float, folder: Path) -> None:
    for name, text in render_update(syn, dt).items():
        (folder / name).write_text(text)


def c_update(folder: Path, ns: int, nu: int, nest: int):
    """An update callable that talks to the compiled loop_main through a pipe."""
    exe = folder / "loop_main"
    subprocess.run(
        ["cc", "-std=c99", "-O2", str(folder / "update.c"), str(HERE / "loop_main.c"), f"-I{folder}", "-lm", "-o", exe],
        check=True,
    )
    proc = subprocess.Popen([str(exe)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1)

    def call(t, sensors, s):
        proc.stdin.write(" ".join(repr(float(v)) for v in (t, *sensors)) + "\n")
        proc.stdin.flush()
        row = proc.stdout.readline().split()
        status, vals = int(row[0]), np.array([float(v) for v in row[1:]])
        return vals[:nu], vals[nu + nest :], status, vals[nu : nu + nest]

    return call, proc


def python_update(folder: Path, p):
    spec = importlib.util.spec_from_file_location("update", folder / "update.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)

    def call(t, sensors, s):
        duty, s_next, status, estimate = mod.usmc_update(t, sensors, s, p)
        return duty, s_next, status, estimate

    return call


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--design", default=str(HERE.parent / "designs" / "segbot-hw-figure8-sensors.toml"))
    ap.add_argument("--c", action="store_true", help="run the compiled C usmc_update through a pipe")
    ap.add_argument("--t-end", type=float, default=None, help="simulated time [s] (default: the design's)")
    ap.add_argument("--exact", action="store_true", help="also run with the exact state")
    ap.add_argument("--build", default=None, help="build folder (default: a temporary one)")
    ap.add_argument("--json", action="store_true", help="print the numbers as JSON")
    args = ap.parse_args(argv)
    design = load_design(args.design)
    syn = synthesize(design)
    dt = 1.0 / design.simulation.rate
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(args.build or tmp)
        folder.mkdir(parents=True, exist_ok=True)
        export(syn, dt, folder)
        proc = None
        if args.c:
            from usmc.synth.estimate.loop import build_update

            lay = build_update(syn, dt).layout
            update, proc = c_update(folder, len(lay.state), len(lay.duty), len(lay.estimate))
        else:
            update = python_update(folder, syn.p)
        run = simulate_sensors(design, synthesis=syn, t_end=args.t_end, update=update)
        if proc is not None:
            proc.stdin.close()
            proc.wait()
    m = run.result.metrics
    out = {
        "design": design.name,
        "controller": "C" if args.c else "Python",
        "verdict": run.result.verdict,
        "position_error_laps": (m.get("position_error") or {}).get("laps"),
        "max_abs_theta": m["max_abs"].get("theta"),
        "estimation": run.estimation,
    }
    if args.exact:
        exact = simulate(design, synthesis=syn, t_end=args.t_end).metrics
        out["exact_position_error_laps"] = (exact.get("position_error") or {}).get("laps")
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{design.name} through sensors and usmc_update ({out['controller']}): {out['verdict']}")
        print(f"  position error per lap [m]: {out['position_error_laps']}")
        if args.exact:
            print(f"  with the exact state     : {out['exact_position_error_laps']}")
        print(f"  estimation: {run.estimation}")
    return out


if __name__ == "__main__":
    main()
