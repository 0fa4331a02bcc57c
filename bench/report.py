"""Report timings: ``usmc synthesize segbot --out D --report`` and ``usmc report rolling-wheel``.

Each command runs as a fresh process, twice: with an empty expression cache (the first report
of a model) and with the cache the first run left (every later report).  Wall time and the
process's CPU time are printed; the CPU time is the figure to compare on a shared machine
(the wall time grows with the load of other processes, the CPU time much less).

    .venv/bin/python bench/report.py            # both commands
    .venv/bin/python bench/report.py --only report

Targets on an unloaded 2-core machine: synthesize --report under 5 s, report under 4 s
(warm cache).  The segbot design's sampled loop at 100 Hz is judged unstable, so that
``synthesize`` would write nothing (exit 4): the benchmark synthesises a copy of the built-in
design with ``accept_unstable = true``.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

USMC = str(Path(sys.executable).with_name("usmc"))


def timed(args: list[str], env: dict) -> tuple[float, float]:
    """(wall, CPU) seconds of one command in a fresh process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.monotonic()
    subprocess.run(args, env=env, check=True, stdout=subprocess.DEVNULL)
    wall = time.monotonic() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def segbot_design(folder: Path) -> str:
    """The built-in segbot design, written anyway when a loop is unstable."""
    from importlib import resources

    text = (resources.files("usmc.synth.design") / "builtin" / "segbot.toml").read_text()
    if "accept_unstable" not in text:
        text = text.replace("[control]\n", "[control]\naccept_unstable = true\n", 1)
    path = folder / "segbot.toml"
    path.write_text(text)
    return str(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=("synthesize", "report"))
    opts = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, XDG_CACHE_HOME=str(Path(tmp) / "cache"), USMC_PROGRESS="0")
        commands = {
            "synthesize": [USMC, "synthesize", segbot_design(Path(tmp)), "--out", str(Path(tmp) / "seg"), "--report"],
            "report": [USMC, "report", "rolling-wheel", "--out", str(Path(tmp) / "wheel.pdf")],
        }
        print(f"{'command':<40} {'cache':<6} {'wall s':>8} {'CPU s':>8}")
        for name, args in commands.items():
            if opts.only and name != opts.only:
                continue
            for cache in ("cold", "warm"):
                wall, cpu = timed(args, env)
                label = " ".join(Path(a).name if a.startswith(tmp) else a for a in args[1:4])
                print(f"{label:<40} {cache:<6} {wall:8.2f} {cpu:8.2f}")
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        print(f"load average (1 min) at the end: {load:.2f} on {os.cpu_count()} CPUs")


if __name__ == "__main__":
    main()
