"""Sweeps on a real Dask cluster on the loopback: a ``dask scheduler`` and two ``dask worker``
processes started apart from the sweep; a worker killed mid-sweep, a client killed mid-sweep
and resumed.  The rows are compared with the same sweep run in process, to the last digit."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

import usmc
from usmc.synth.sim.sweep import Axis, SweepSpec, read_runs
from usmc.synth.sim.sweep_run import execute

pytestmark = [
    pytest.mark.slow,
    pytest.mark.compiler,
    pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc"),
]

DASK = str(Path(sys.executable).parent / "dask")
#: Generous: the machine may be loaded (no timing is asserted, these only bound a hang).
START_TIMEOUT = 240.0
SWEEP_TIMEOUT = 900.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _env() -> dict:
    root = str(Path(usmc.__file__).resolve().parent.parent)
    path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p)
    return {**os.environ, "PYTHONPATH": path}


@pytest.fixture
def cluster(tmp_path):
    """(address, [worker processes], log folder) of a scheduler and two single-threaded workers (no nanny:
    killing the process kills the worker)."""
    from distributed import Client

    addr = f"tcp://127.0.0.1:{_free_port()}"
    procs: list[subprocess.Popen] = []
    logs = tmp_path / "dask-logs"
    logs.mkdir()

    def start(name: str, *args: str) -> subprocess.Popen:
        log = open(logs / f"{name}.log", "w")
        p = subprocess.Popen([DASK, *args], stdout=log, stderr=subprocess.STDOUT, env=_env())
        procs.append(p)
        return p

    try:
        start("scheduler", "scheduler", "--host", "127.0.0.1", "--port", addr.rsplit(":", 1)[1], "--no-dashboard")
        workers = [
            start(f"worker{i}", "worker", addr, "--nthreads", "1", "--no-nanny", "--no-dashboard", "--name", f"w{i}")
            for i in range(2)
        ]
        with Client(addr, timeout=START_TIMEOUT) as c:
            c.wait_for_workers(2, timeout=START_TIMEOUT)
        yield addr, workers, logs
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_killing_a_worker_mid_sweep_loses_nothing(tmp_path, cluster):
    """Every row is appended exactly once (rows computed = runs) and runs.csv is the in-process
    sweep's file, although one of the two workers was killed after the first chunk."""
    addr, workers, logs = cluster
    spec = SweepSpec(
        "segbot-holonomic", grid=(Axis("theta", -1.5, 1.5, 24), Axis("theta_dot", -2.0, 2.0, 10)), t_end=5.0
    )
    execute(spec, tmp_path / "local", workers=0)
    killed: list[int] = []

    def kill(n_written: int) -> None:
        if n_written == 1:
            workers[0].kill()
            workers[0].wait(timeout=60)
            killed.append(n_written)

    s = execute(spec, tmp_path / "cluster", scheduler=addr, chunk_runs=8, on_chunk=kill)
    assert killed == [1] and workers[0].poll() is not None
    assert "Remove worker" in (logs / "scheduler.log").read_text()  # the scheduler saw it go
    assert s["execution"]["chunks"] == 30
    assert s["execution"]["runs_computed"] == 240 and s["execution"]["runs_kept"] == 0
    assert (tmp_path / "cluster" / "runs.csv").read_text() == (tmp_path / "local" / "runs.csv").read_text()


def test_killed_client_resumes_without_recomputing_finished_chunks(tmp_path, cluster):
    """``usmc sweep --scheduler`` killed (SIGKILL) once its first chunk is in runs.csv; the rerun
    with ``--resume`` keeps those rows and computes exactly the others; the file is then the
    in-process sweep's file."""
    addr, _, _ = cluster
    grid = ["--grid", "theta=-1.5:1.5:40", "--grid", "theta_dot=-2:2:40"]
    total = 1600
    spec = SweepSpec(
        "segbot-holonomic", grid=(Axis("theta", -1.5, 1.5, 40), Axis("theta_dot", -2.0, 2.0, 40)), t_end=3.0
    )
    execute(spec, tmp_path / "local", workers=0)
    out = tmp_path / "cut"
    cmd = [sys.executable, "-m", "usmc", "sweep", "segbot-holonomic", *grid, "--t-end", "3", "--out", str(out)]
    client = subprocess.Popen(
        [*cmd, "--scheduler", addr], env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    runs_csv = out / "runs.csv"
    deadline = time.monotonic() + SWEEP_TIMEOUT
    while time.monotonic() < deadline and client.poll() is None:
        if runs_csv.exists() and len(read_runs(runs_csv)[1]) > 0:
            break
        time.sleep(0.02)
    assert client.poll() is None, client.stderr.read().decode() if client.stderr else ""
    client.send_signal(signal.SIGKILL)
    client.wait(timeout=60)
    kept = len(read_runs(runs_csv)[1])
    assert 0 < kept < total
    res = subprocess.run(
        [*cmd, "--scheduler", addr, "--resume", "--json"],
        env=_env(),
        capture_output=True,
        text=True,
        timeout=SWEEP_TIMEOUT,
    )
    assert res.returncode == 0, res.stderr
    execution = json.loads(res.stdout)["execution"]
    assert execution["runs_kept"] == kept
    assert execution["runs_computed"] == total - kept
    assert runs_csv.read_text() == (tmp_path / "local" / "runs.csv").read_text()
