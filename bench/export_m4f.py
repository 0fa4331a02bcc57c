"""Cortex-M4F benchmark: instructions per controller step of every built-in design, in QEMU.

For each built-in design: synthesise it at its judged rate, export single-precision C, build it
for the Cortex-M4F (``arm-none-eabi-gcc -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16
-mfloat-abi=hard -O2``, :mod:`usmc.synth.export.cortex`) and run ``usmc_step`` in QEMU's
mps2-an386 on ``--states`` seeded states about the operating point (default 200).  Instructions
are counted with QEMU's ``-icount shift=0`` (one instruction per ns of virtual time) read by
SysTick at the board's 25 MHz, calibrated by a loop of known length; per step, the mean over
4 passes minus the same loop without the call.

Reported per design: rate, instructions per step, the sample period's instruction budget at
168 MHz (an STM32F4) and the fraction of it one step uses, at one instruction per cycle (the
Cortex-M4's single-cycle FPU operations; loads, branches, vdiv and vsqrt take more, so the
fraction in cycles is larger, by up to about 1.5 for this code), the text size and worst-case
stack.  Designs the synthesis refuses are listed with the reason.

Run from the repository root: ``python bench/export_m4f.py [--states N] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from usmc.errors import UsmcError
from usmc.synth.design.loader import builtin_designs, load_design
from usmc.synth.export import render_all
from usmc.synth.export.cortex import build_cortex_m4f, missing_tools, run_parity
from usmc.synth.pipeline import synthesize
from usmc.writing import write_folder

CPU_HZ = 168e6


def bench_design(name: str, states: int) -> dict:
    syn = synthesize(load_design(name))
    rate = float(syn.rate)
    with tempfile.TemporaryDirectory(prefix="usmc-bench-m4f-") as tmp:
        folder = Path(tmp) / "export"
        write_folder(folder, render_all(syn, precision="single"))
        build = build_cortex_m4f(folder)
        model = syn.design.model
        rng = np.random.default_rng(0)
        nx, nqe = 2 * model.n, len(model.eliminated)
        header = (folder / "controller.h").read_text()
        nz = int(header.split("#define USMC_NZ ")[1].split()[0])
        x0 = np.asarray(syn.x0, float)
        X = x0 + rng.normal(0.0, 0.05, (states, nx))
        run = run_parity(
            folder, rng.uniform(0.0, 10.0, states), X, rng.normal(0, 0.1, (states, nqe)), np.zeros((states, nz)), syn.p
        )
    budget = CPU_HZ / rate
    return {
        "design": name,
        "rate_hz": rate,
        "instructions_per_step": run.instructions_per_step,
        "budget_at_168MHz": budget,
        "fraction_of_period": run.instructions_per_step / budget,
        "text": build.text,
        "stack": build.stack,
        "bit_identical_to_host": float(np.mean(run.host == run.target)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=200)
    parser.add_argument("--design", action="append", help="only these designs (default: every built-in one)")
    parser.add_argument("--json", help="also write the rows to this file")
    args = parser.parse_args()
    missing = missing_tools(qemu=True)
    if missing:
        raise SystemExit(
            f"bench/export_m4f.py: needs {', '.join(missing)} (apt-get install gcc-arm-none-eabi "
            "libnewlib-arm-none-eabi qemu-system-arm)"
        )
    rows, refused = [], []
    print(f"{'design':32s} {'rate':>7s} {'instr/step':>10s} {'budget':>9s} {'fraction':>9s} {'text':>7s} {'stack':>6s}")
    for name in args.design or builtin_designs():
        try:
            row = bench_design(name, args.states)
        except UsmcError as err:
            refused.append({"design": name, "reason": str(err)})
            print(f"{name:32s} refused: {err}")
            continue
        rows.append(row)
        print(
            f"{name:32s} {row['rate_hz']:7.0f} {row['instructions_per_step']:10.0f} {row['budget_at_168MHz']:9.0f} "
            f"{row['fraction_of_period']:9.2%} {row['text']:7d} {row['stack']:6d}"
        )
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "refused": refused}, indent=2) + "\n")


if __name__ == "__main__":
    main()
