"""SIGINT and SIGTERM: exit 130 / 143, one line on stderr, nothing written.

The command line runs as a subprocess on a workload far longer than the test (a 5000 s
simulation, an IPOPT match); the test polls /proc/PID/maps until the process has loaded
the solver's plugin (CasADi's CVODES or IPOPT interface), i.e. until it is building or
running the solver, and then signals it.  Pass/fail rests on the exit code, stderr and the
output paths only, never on timing.  In-process tests interrupt CVODES and IPOPT from a
timer thread and check that usmc never reads the interrupt as a solver failure.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from usmc import interrupt
from usmc.errors import Interrupted

LINUX = sys.platform.startswith("linux")


def _start(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "usmc", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _wait_for_plugin(proc: subprocess.Popen, marker: str, limit: float = 240.0) -> None:
    """Poll until the process has mapped the library named ``marker`` (or has ended)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < limit and proc.poll() is None:
        try:
            if marker in Path(f"/proc/{proc.pid}/maps").read_text():
                return
        except OSError:
            return
        time.sleep(0.05)


def _interrupt(args, marker, signum, outputs, settle=0.5):
    proc = _start(*args)
    try:
        _wait_for_plugin(proc, marker)
        time.sleep(settle)  # into the solver's iterations (any moment would do)
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signum, (proc.returncode, err[-2000:])
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("usmc: interrupted"), err
    assert "Traceback" not in err
    for path in outputs:
        assert not Path(path).exists(), path
    parent = Path(outputs[0]).parent
    assert not [p.name for p in parent.iterdir() if p.name.startswith(".")], "temporary files left behind"


@pytest.mark.skipif(not LINUX, reason="polls /proc")
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_simulate_interrupted_inside_cvodes_writes_nothing(tmp_path, signum):
    csv, png = tmp_path / "run.csv", tmp_path / "run.png"
    args = ["simulate", "cart-pole-x-slow", "--t-end", "5000", "--csv", str(csv), "--plot", str(png)]
    _interrupt(args, "libcasadi_integrator_cvodes", signum, [csv, png])


@pytest.mark.slow
@pytest.mark.skipif(not LINUX, reason="polls /proc")
def test_sampled_simulate_interrupted(tmp_path):
    csv = tmp_path / "run.csv"
    # Sampled runs go through the compiled runner: wait until its shared object is loaded.
    args = ["simulate", "cart-pole-x-slow", "--t-end", "50000", "--rate", "200", "--csv", str(csv)]
    _interrupt(args, "usmc/compiled/", signal.SIGTERM, [csv])


@pytest.mark.slow
@pytest.mark.skipif(not LINUX, reason="polls /proc")
def test_synthesize_interrupted_inside_ipopt_writes_nothing(tmp_path):
    out = tmp_path / "fig8"
    # its nearest exact match breaks sym(Kd) > 0 at first: the bounded projection runs IPOPT
    _interrupt(
        ["synthesize", "segbot-hw-figure8-sampled", "--out", str(out)],
        "libcasadi_nlpsol_ipopt",
        signal.SIGINT,
        [out],
        0.0,
    )


@pytest.mark.slow
@pytest.mark.skipif(not LINUX, reason="polls /proc")
def test_report_interrupted_writes_nothing(tmp_path):
    pdf = tmp_path / "r.pdf"
    _interrupt(["report", "cart-pole-x", "--out", str(pdf)], "libcasadi_integrator_cvodes", signal.SIGINT, [pdf])


# --------------------------------------------------------------------------- in-process


def _kill_soon(signum, delay=0.2):
    timer = threading.Timer(delay, lambda: os.kill(os.getpid(), signum))
    timer.start()
    return timer


def _long_cvodes():
    x = ca.SX.sym("x", 2)
    ode = ca.vertcat(x[1], -ca.sin(x[0]))
    return ca.integrator("F", "cvodes", {"x": x, "ode": ode}, 0.0, [1e6], {"max_num_steps": 10**9})


def test_cvodes_failure_from_an_interrupt_is_raised_as_interrupted():
    F = _long_cvodes()
    with interrupt.handling():
        timer = _kill_soon(signal.SIGINT)
        with pytest.raises(Interrupted) as info:
            try:
                F(x0=[1.0, 0.0])
            except RuntimeError:
                interrupt.check()  # what runner.py and verify.py do after a failed integration
                raise AssertionError("CVODES failed without the interrupt being recorded") from None
        timer.join()
    assert info.value.exit_code == 130
    assert interrupt.received() is None  # handlers and flag restored


def test_ipopt_interrupted_returns_normally_and_check_raises():
    n = 2000
    v = ca.SX.sym("v", n)
    f = ca.sum1(100 * (v[1:] - v[:-1] ** 2) ** 2 + (1 - v[:-1]) ** 2)
    opts = {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "max_iter": 10**6, "tol": 1e-300}}
    opts["ipopt"].update({"acceptable_iter": 0, "hessian_approximation": "limited-memory"})
    solver = ca.nlpsol("s", "ipopt", {"x": v, "f": f}, opts)
    with interrupt.handling():
        timer = _kill_soon(signal.SIGTERM)
        solver(x0=-1.2 * np.ones(n))
        timer.join()
        status = solver.stats()["return_status"]
        with pytest.raises(Interrupted) as info:
            interrupt.check()
    assert info.value.exit_code == 143
    assert status in ("NonIpopt_Exception_Thrown", "User_Requested_Stop")


def test_signal_during_a_commit_is_held_until_the_rename_is_done(tmp_path):
    from usmc.writing import write_folder

    with interrupt.handling():
        with interrupt.deferred():
            os.kill(os.getpid(), signal.SIGINT)  # arrives inside the commit: recorded, not raised
        assert interrupt.received() == signal.SIGINT
        with pytest.raises(Interrupted):
            write_folder(tmp_path / "out", {"a.txt": "1"})
    assert list(tmp_path.iterdir()) == []


def test_handlers_outside_the_main_thread_are_left_alone():
    seen = []

    def body():
        with interrupt.handling():
            seen.append(signal.getsignal(signal.SIGINT))

    before = signal.getsignal(signal.SIGINT)
    t = threading.Thread(target=body)
    t.start()
    t.join()
    assert seen == [before]
