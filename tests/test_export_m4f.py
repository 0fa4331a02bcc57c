"""The Cortex-M4F build and its run in QEMU (mps2-an386) against the host single-precision build.

Needs arm-none-eabi-gcc with newlib and qemu-system-arm (Debian: gcc-arm-none-eabi,
libnewlib-arm-none-eabi, qemu-system-arm; ``make test`` installs them where apt-get can); the
tests are skipped, saying so, without them.

Parity: host and target compute the same IEEE single operations (no contraction into fused
multiply-adds, -ffp-contract=off) except sinf and cosf, which come from two C libraries (glibc
on the host, newlib on the target), each within about one unit in the last place.  With the
same sinf/cosf compiled into both (REF_TRIG below, float arithmetic only) the outputs are equal
bit for bit; with each build's own library they are within the single-precision tolerance of
tests/test_export_single.py.

Instructions per step: QEMU runs with -icount shift=0 (one instruction per ns of virtual time);
SysTick counts the 25 MHz system clock of the board, so one tick is 40 instructions, which a
loop of a known instruction count confirms; the count per step is the mean over 4 x 1,000
steps minus the same loop without the call.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from usmc.synth.export.cortex import build_cortex_m4f, missing_tools, run_parity

MISSING = missing_tools(qemu=True) + ([] if shutil.which("cc") else ["cc"])
pytestmark = [
    pytest.mark.compiler,
    pytest.mark.skipif(
        bool(MISSING),
        reason=f"SKIPPED: needs {', '.join(MISSING)} "
        "(apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm)",
    ),
]

from test_export_single import DESIGNS, N_STATES, Case  # noqa: E402

#: sinf and cosf in float arithmetic only (Cody-Waite reduction by pi/2, Taylor terms to r^9 and
#: r^8 on [-pi/4, pi/4]): the same operations on both builds.
REF_TRIG = r"""
float usmc_ref_sinf(float x);
float usmc_ref_cosf(float x);
static float ref_sin_poly(float r)
{
    float r2 = r * r;
    return r * (1.0f + r2 * (-1.0f / 6.0f + r2 * (1.0f / 120.0f + r2 * (-1.0f / 5040.0f + r2 / 362880.0f))));
}
static float ref_cos_poly(float r)
{
    float r2 = r * r;
    return 1.0f + r2 * (-0.5f + r2 * (1.0f / 24.0f + r2 * (-1.0f / 720.0f + r2 / 40320.0f)));
}
static float ref_trig(float x, int shift)
{
    float kf = x * 0.636619772f;
    int k = (int) (kf + (kf >= 0.0f ? 0.5f : -0.5f));
    float r = (x - (float) k * 1.57079637f) - (float) k * -4.37113883e-8f;
    switch ((k + shift) & 3) {
    case 0: return ref_sin_poly(r);
    case 1: return ref_cos_poly(r);
    case 2: return -ref_sin_poly(r);
    default: return -ref_cos_poly(r);
    }
}
float usmc_ref_sinf(float x) { return ref_trig(x, 0); }
float usmc_ref_cosf(float x) { return ref_trig(x, 1); }
"""


@pytest.fixture(scope="module")
def cases(tmp_path_factory) -> dict[str, Case]:
    return {name: Case(name, tmp_path_factory.mktemp("m4f")) for name in DESIGNS}


def _arithmetic(fn: ca.Function) -> int:
    """Instructions of the SX Function other than constants, inputs and outputs."""
    skip = {ca.OP_CONST, ca.OP_INPUT, ca.OP_OUTPUT}
    return sum(fn.instruction_id(k) not in skip for k in range(fn.n_instructions()))


@pytest.mark.slow
@pytest.mark.parametrize("name", DESIGNS)
def test_cortex_m4f_build_links_no_double_helper_or_heap(cases, name):
    build = build_cortex_m4f(cases[name].folder)
    assert build.double_helpers == () and build.heap_calls == (), build.to_dict()
    assert build.text > 0 and build.data == 0 and build.bss == 0
    assert 0 < build.stack < 4096 and build.stack_path[0] == "usmc_step"
    assert set(build.libm) <= {"sinf", "cosf", "sqrtf", "fminf", "fmaxf", "floorf", "fabsf"}, build.libm
    print(f"{name}: text {build.text} B, stack {build.stack} B along {' -> '.join(build.stack_path)}")


@pytest.mark.slow
def test_the_build_check_finds_a_double_operation_and_a_heap_call(cases, tmp_path):
    """The check can fail: a double multiply and a malloc added to controller.c are reported."""
    src = cases[DESIGNS[0]].folder
    for name in ("controller.c", "controller.h"):
        shutil.copyfile(src / name, tmp_path / name)
    extra = (
        "\n#include <stdlib.h>\ndouble usmc_x3(double a) { return a * 3.0; }\n"
        "void *usmc_new(void) { return malloc(8); }\n"
    )
    (tmp_path / "controller.c").write_text((tmp_path / "controller.c").read_text() + extra)
    build = build_cortex_m4f(tmp_path)
    assert "__aeabi_dmul" in build.double_helpers and "malloc" in build.heap_calls


def _parity(case: Case, tmp: Path, same_trig: bool):
    t, X, QE, Z = case.states(N_STATES, seed=11)
    folder = case.folder
    extra = None
    if same_trig:
        folder = tmp
        for name in ("controller.c", "controller.h"):
            shutil.copyfile(case.folder / name, tmp / name)
        code = (tmp / "controller.c").read_text()
        code = re.sub(r"\b(sin|cos)f\(", r"usmc_ref_\1f(", code)
        code = code.replace(
            '#include "controller.h"',
            '#include "controller.h"\nfloat usmc_ref_sinf(float x);\nfloat usmc_ref_cosf(float x);',
            1,
        )
        (tmp / "controller.c").write_text(code)
        extra = {"ref_trig.c": REF_TRIG}
    return run_parity(folder, t, X, QE, Z, case.syn.p, extra_sources=extra), (t, X, QE, Z)


@pytest.mark.slow
@pytest.mark.parametrize("name", DESIGNS)
def test_qemu_equals_the_host_bit_for_bit_with_the_same_trig(cases, name, tmp_path):
    run, _ = _parity(cases[name], tmp_path, same_trig=True)
    assert run.host.shape == (N_STATES, cases[name].sizes[4] + cases[name].sizes[2] + 1)
    assert np.array_equal(run.host, run.target), f"{int(np.sum(run.host != run.target))} words differ"


@pytest.mark.slow
@pytest.mark.parametrize("name", DESIGNS)
def test_qemu_within_the_single_tolerance_with_each_libm_and_instructions_per_step(cases, name, tmp_path):
    case = cases[name]
    run, (t, X, QE, Z) = _parity(case, tmp_path, same_trig=False)
    nu = case.sizes[4]
    host, target = run.values("host")[:, :nu], run.values("target")[:, :nu]
    assert np.array_equal(run.host[:, -1], run.target[:, -1])  # the same status everywhere
    for k in range(N_STATES):
        _, tol = case.tolerance(t[k], X[k], QE[k], Z[k])
        limit = 1.0 if case.pwm else 2.0 * tol  # two float evaluations, each within tol of double
        assert np.all(np.abs(host[k] - target[k]) <= limit), (k, host[k], target[k], tol)
    # the method: a loop of 2e6 known instructions reads 40 instructions per tick exactly
    assert run.instructions_per_tick == 40.0  # 1 ns per instruction, 25 MHz SysTick
    # the count: of the order of the step's arithmetic (gcc folds some of CasADi's instructions,
    # the non-finite checks cost little; sinf/cosf cost tens of instructions each)
    ops = _arithmetic(case.step)
    assert 0.5 * ops <= run.instructions_per_step <= 50 * ops, (run.instructions_per_step, ops)
    identical = float(np.mean(run.host == run.target))
    print(f"{name}: {run.instructions_per_step:.0f} instructions per step, {identical:.1%} of words bit-identical")


@pytest.mark.slow
def test_the_firmware_skeleton_builds_for_the_cortex_m4f(cases, tmp_path):
    """examples/firmware builds around a single-precision export with -Werror, no double helper, no heap."""
    import subprocess

    firmware = Path(__file__).parent.parent / "examples" / "firmware"
    for name in ("main.c", "vectors.c", "board.ld", "Makefile"):
        shutil.copyfile(firmware / name, tmp_path / name)
    for name in DESIGNS:
        done = subprocess.run(
            ["make", "-s", "-B", f"CONTROLLER={cases[name].folder}"], cwd=tmp_path, capture_output=True, text=True
        )
        assert done.returncode == 0, done.stderr
        nm = subprocess.run(["arm-none-eabi-nm", "firmware.elf"], cwd=tmp_path, capture_output=True, text=True).stdout
        symbols = {line.split()[-1] for line in nm.splitlines() if line.strip()}
        assert {"SysTick_Handler", "usmc_step", "Reset_Handler"} <= symbols
        assert not {s for s in symbols if s.startswith("__aeabi_d")} and "malloc" not in symbols


def _usmc(*args):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "usmc", *args], capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_synthesize_precision_single_and_export_target_on_the_command_line(tmp_path):
    import json

    out = tmp_path / "m4f"
    done = _usmc("synthesize", str(Path(__file__).parent / "data" / "furuta-pwm.toml"), "--precision", "single")
    assert done.returncode == 2 and "--out" in done.stderr  # --out is required: nothing written
    done = _usmc(
        "synthesize",
        str(Path(__file__).parent / "data" / "furuta-pwm.toml"),
        "--precision",
        "single",
        "--out",
        str(out),
    )
    assert done.returncode == 0, done.stderr
    gains = json.loads((out / "gains.json").read_text())
    assert gains["export"] == {"precision": "single", "actuator": "pwm"}
    header = (out / "controller.h").read_text()
    assert "#define USMC_SINGLE_PRECISION 1" in header and '#define USMC_U_UNIT "counts"' in header
    done = _usmc("export", str(out), "--target", "cortex-m4f", "--json")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report["double_helpers"] == [] and report["heap_calls"] == [] and report["stack"] > 0
    bad = _usmc("export", str(out), "--target", "avr")
    assert bad.returncode == 2 and bad.stderr.strip().splitlines()[-1].startswith("usmc: error: --target")
    half = _usmc("synthesize", "cart-pole-theta", "--precision", "half", "--out", str(tmp_path / "h"))
    assert half.returncode == 2 and "--precision" in half.stderr and not (tmp_path / "h").exists()
    double = tmp_path / "double"
    assert _usmc("synthesize", "cart-pole-theta", "--out", str(double)).returncode == 0
    refused = _usmc("export", str(double))
    assert refused.returncode == 2 and "double-precision export" in refused.stderr
    assert "Traceback" not in refused.stderr + bad.stderr + half.stderr
