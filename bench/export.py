"""Export benchmark: cost of one controller step as generated C, standalone Python and CasADi.

For one design (default ``segbot-hw``, ``--design``) and its step Function
``usmc_step(t, x, qe, z, p) -> (u, z_next, status)`` at dt = 0.01 s (:mod:`usmc.synth.export.common`),
each against the 10 ms budget of the thesis's 100 Hz loop (chapter 5):

* generated C: ``--calls`` calls (default 1e6) in a loop inside a C program, timed in C with
  ``clock_gettime(CLOCK_MONOTONIC)`` after 1,000 warm-up calls, at each of -O0, -O1, -O2 and
  -O3, best of 5 rounds over the levels (t cycles over 10 s and one state entry varies, so
  no call can be hoisted);
* standalone Python: ``controller.py`` imported and called ``--python-calls`` times (default
  5,000), best of 3, in ns per call;
* the CasADi Function called from Python with numpy arguments, the same way.

Also reported: the Function's ``n_instructions()`` (a flop-count proxy), its arithmetic
instructions, and the instructions of the exported code, which is generated after
common-subexpression elimination (``casadi.cse``); the time from design to compiled object:
load + synthesise + render (Python, once) plus ``cc -std=c99 -O<k> -c controller.c`` (best of
3) per level; and a recommended default level: the lowest whose step time is within 10 % of
the fastest.

Run from the repository root: ``python bench/export.py [--design NAME] [--calls N]``.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import casadi as ca
import numpy as np

from usmc.synth.design.loader import load_design
from usmc.synth.export import PythonExporter, export_info, render_all
from usmc.synth.law.controller import step_function
from usmc.synth.pipeline import synthesize

DT = 0.01
BUDGET_NS = 10e6  # 10 ms: one sample of the 100 Hz loop
LEVELS = ("-O0", "-O1", "-O2", "-O3")
COMPILE_REPEATS = 3
C_REPEATS = 5
PY_REPEATS = 3
WITHIN = 1.10  # recommended level: step time within 10 % of the fastest
NOT_ARITHMETIC = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST}

BENCH_MAIN = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "controller.h"

static const double x0[USMC_NX] = X0;
static const double z0[USMC_DIM(USMC_NZ)] = Z0;

int main(int argc, char **argv)
{
    long calls = argc > 1 ? atol(argv[1]) : 1000000L, k;
    double x[USMC_NX], qe[USMC_DIM(USMC_NQE)] = {0.0}, z[USMC_DIM(USMC_NZ)], z_next[USMC_DIM(USMC_NZ)];
    const double p[USMC_DIM(USMC_NP)] = USMC_P_DEFAULT;
    double u[USMC_NU], sink = 0.0;
    struct timespec start, stop;
    int i;

    for (i = 0; i < USMC_NX; ++i) x[i] = x0[i];
    for (i = 0; i < USMC_DIM(USMC_NZ); ++i) z[i] = z0[i];
    for (k = 0; k < 1000 + calls; ++k) {
        if (k == 1000) clock_gettime(CLOCK_MONOTONIC, &start);
        x[0] = x0[0] + 1e-3 * (double) (k % 97);
        sink += usmc_step((double) (k % 1000) * USMC_DT, x, qe, z, p, u, z_next) + u[0];
    }
    clock_gettime(CLOCK_MONOTONIC, &stop);
    printf("%.6f %g\n", ((stop.tv_sec - start.tv_sec) * 1e9 + (stop.tv_nsec - start.tv_nsec)) / (double) calls, sink);
    return 0;
}
"""


def c_list(values) -> str:
    return "{" + (", ".join(repr(float(v)) for v in values) or "0.0") + "}"


def timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def per_call_ns(step, args, calls: int) -> float:
    """Best of PY_REPEATS runs of ``calls`` calls, in ns per call."""

    def run():
        for _ in range(calls):
            step(*args)

    return min(timed(run) for _ in range(PY_REPEATS)) / calls * 1e9


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", default="segbot-hw")
    parser.add_argument("--calls", type=int, default=1_000_000, help="C calls per -O level")
    parser.add_argument("--python-calls", type=int, default=5000, help="Python and CasADi calls per repeat")
    args = parser.parse_args(argv)
    cc = shutil.which("cc")
    if cc is None:
        sys.exit("bench/export.py: needs a C compiler (cc)")

    files = {}
    python_s = timed(lambda: files.update(render_all(synthesize(load_design(args.design)), DT)))
    syn = synthesize(load_design(args.design))
    f = step_function(syn, DT)
    info = export_info(syn, DT)
    exported = PythonExporter(f, info).function
    ops = Counter(f.instruction_id(k) for k in range(f.n_instructions()))
    arithmetic = sum(c for op, c in ops.items() if op not in NOT_ARITHMETIC)
    t0, x0 = 0.5, np.array(info["x0"])
    point = (t0, x0, np.zeros(len(info["eliminated"])), np.array(info["z0"]), np.array(info["p_default"]))

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name, content in files.items():
            (folder / name).write_text(content)
        (folder / "bench_main.c").write_text(
            BENCH_MAIN.replace("X0", c_list(info["x0"]), 1).replace("Z0", c_list(info["z0"]), 1)
        )
        compile_s = {}
        for level in LEVELS:
            compile_cmd = [cc, "-std=c99", level, "-c", "controller.c", "-o", f"controller{level}.o"]
            compile_s[level] = min(
                timed(lambda: subprocess.run(compile_cmd, cwd=folder, check=True)) for _ in range(COMPILE_REPEATS)
            )
            subprocess.run(
                [cc, "-std=c99", level, "bench_main.c", f"controller{level}.o", "-lm", "-o", f"bench{level}"],
                cwd=folder,
                check=True,
            )
        step_ns = {level: math.inf for level in LEVELS}
        for _ in range(C_REPEATS):  # rounds over the levels, so that a busy moment hits them alike
            for level in LEVELS:
                out = subprocess.run(
                    [str(folder / f"bench{level}"), str(args.calls)], capture_output=True, text=True, check=True
                ).stdout.split()
                step_ns[level] = min(step_ns[level], float(out[0]))
        rows = [(f"C {level}", step_ns[level], compile_s[level]) for level in LEVELS]
        spec = importlib.util.spec_from_file_location("controller_bench", folder / "controller.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        python_ns = per_call_ns(module.usmc_step, point, args.python_calls)
    casadi_ns = per_call_ns(f, point, args.python_calls)

    print(
        f"design {args.design} (model {info['model']}), python {sys.version.split()[0]}, casadi {ca.__version__}, "
        f"{subprocess.run([cc, '--version'], capture_output=True, text=True).stdout.splitlines()[0]}"
    )
    print(
        f"step Function: n_instructions() = {f.n_instructions()} ({arithmetic} arithmetic, "
        f"{ops[ca.OP_SIN] + ops[ca.OP_COS]} sin/cos, {ops[ca.OP_DIV]} div); "
        f"exported after common-subexpression elimination: {exported.n_instructions()} instructions"
    )
    print(
        f"generated controller.c {files['controller.c'].count(chr(10))} lines, "
        f"controller.py {files['controller.py'].count(chr(10))} lines"
    )
    print(f"design -> rendered files (load, synthesise, render C and Python): {python_s:.3f} s\n")
    header = ("implementation", "ns/step", "% of 10 ms", "cc -c (s)", "design -> .o (s)")
    print(f"{header[0]:<22}{header[1]:>12}{header[2]:>12}{header[3]:>11}{header[4]:>18}")
    for label, ns, compile_s in rows:
        print(f"{label:<22}{ns:>12.1f}{100 * ns / BUDGET_NS:>12.4f}{compile_s:>11.3f}{python_s + compile_s:>18.3f}")
    for label, ns in (("Python controller.py", python_ns), ("CasADi Function (py)", casadi_ns)):
        print(f"{label:<22}{ns:>12.1f}{100 * ns / BUDGET_NS:>12.4f}{'-':>11}{'-':>18}")
    c_ns = {label: ns for label, ns, _ in rows}
    label, ns, compile_s = next(r for r in rows if r[1] <= WITHIN * min(c_ns.values()))
    print(
        f"\nC -O2 is {python_ns / c_ns['C -O2']:.0f}x faster than controller.py and "
        f"{casadi_ns / c_ns['C -O2']:.0f}x faster than calling the CasADi Function from Python."
    )
    print(
        f"recommended default: {label.split()[1]} (the lowest level within {100 * (WITHIN - 1):.0f} % of the "
        f"fastest step, {ns:.0f} ns; compiles in {compile_s:.2f} s)"
    )


if __name__ == "__main__":
    main()
