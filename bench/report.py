"""Report timings: ``usmc synthesize segbot --out D --report`` and ``usmc report rolling-wheel``.

Each command runs as a fresh process: once with an empty user cache (the first report of a
model: sympy simplification, compiled loops, mathtext parses), then repeatedly with the cache
that run left (every later report), also with Python's bytecode files written.  Wall time and the CPU time of
the process and its children are printed; on a shared machine compare the CPU time (the wall
time grows with the load of other processes, the CPU time much less).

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
import statistics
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
    parser.add_argument("--repeat", type=int, default=3, help="warm runs per variant (fastest and median shown)")
    opts = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, XDG_CACHE_HOME=str(Path(tmp) / "cache"), USMC_PROGRESS="0")
        env.pop("USMC_CACHE_DIR", None)
        commands = {
            "synthesize": [USMC, "synthesize", segbot_design(Path(tmp)), "--out", str(Path(tmp) / "seg"), "--report"],
            "report": [USMC, "report", "rolling-wheel", "--out", str(Path(tmp) / "wheel.pdf")],
        }
        # Python's bytecode files as the environment has them, and written
        # (PYTHONDONTWRITEBYTECODE unset: an installed package has them).
        variants = {"warm cache": {}, "warm cache, bytecode": {"PYTHONDONTWRITEBYTECODE": ""}}
        print(f"{'command':<34} {'variant':<26} {'wall s (fastest, median)':>26} {'CPU s':>7}")
        for name, args in commands.items():
            if opts.only and name != opts.only:
                continue
            label = " ".join(Path(a).name if a.startswith(tmp) else a for a in args[1:4])
            wall, cpu = timed(args, env)
            print(f"{label:<34} {'cold cache':<26} {wall:26.2f} {cpu:7.2f}")
            for variant, extra in variants.items():
                venv = {k: v for k, v in {**env, **extra}.items() if v != ""}
                timed(args, venv)  # writes the bytecode files of the variant that keeps them
                runs = sorted(timed(args, venv) for _ in range(opts.repeat))
                walls = [w for w, _ in runs]
                shown = f"{walls[0]:.2f}, {statistics.median(walls):.2f}"
                print(f"{label:<34} {variant:<26} {shown:>26} {statistics.median(c for _, c in runs):7.2f}")
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        print(f"load average (1 min) at the end: {load:.2f} on {os.cpu_count()} CPUs")


if __name__ == "__main__":
    main()
