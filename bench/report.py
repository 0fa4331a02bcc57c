"""Report timings beside the Run alone: the cost of rendering as a measured ratio.

For segbot and rolling-wheel, each command in a fresh process (wall and CPU seconds of the
process and its children):

* ``run``: the Run alone (``usmc.synth.run.run``: verification, synthesis, simulations);
* ``synthesize``: ``usmc synthesize DESIGN --out D`` (no report);
* ``report cold``: ``usmc report DESIGN --out F.pdf`` with an empty user cache (expressions
  simplified by sympy, figures drawn by matplotlib, simulation loops compiled);
* ``report warm``: the same with the cache that run left (figures and expressions read back);
* ``synthesize --report warm``: the target is within 5x ``synthesize`` on 2 cores.

Also the import cost typer's parameter conversion adds (pydantic), accepted since
typer's public API is used as it is.

    .venv/bin/python bench/report.py [--repeat 3] [--only segbot]

The segbot design's sampled loop at 100 Hz is judged unstable, so that ``synthesize`` would
write nothing (exit 4): the benchmark uses a copy of each design with ``accept_unstable = true``.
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

PY = sys.executable


def timed(args: list[str], env: dict) -> tuple[float, float]:
    """(wall, CPU) seconds of one command in a fresh process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.monotonic()
    subprocess.run(args, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.monotonic() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def design_copy(name: str, folder: Path) -> str:
    from importlib import resources

    text = (resources.files("usmc.synth.design") / "builtin" / f"{name}.toml").read_text()
    if "accept_unstable" not in text:
        text = text.replace("[control]\n", "[control]\naccept_unstable = true\n", 1)
    path = folder / f"{name}.toml"
    path.write_text(text)
    return str(path)


def best(args, env, repeat) -> tuple[float, float]:
    runs = [timed(args, env) for _ in range(repeat)]
    return min(runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="warm runs per command (the fastest is shown)")
    parser.add_argument("--only", choices=("segbot", "rolling-wheel"))
    opts = parser.parse_args()
    usmc = [PY, "-m", "usmc"]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for name in [opts.only] if opts.only else ["segbot", "rolling-wheel"]:
            design = design_copy(name, root)
            cold_env = dict(os.environ, USMC_CACHE_DIR=str(root / f"cold-{name}"))
            env = dict(os.environ, USMC_CACHE_DIR=str(root / f"warm-{name}"))
            timed([*usmc, "report", design, "--out", str(root / "prime.pdf")], env)  # compiled loops, figures
            rows = {
                "run": best([PY, "-c", f"from usmc.synth.run import run; run({design!r})"], env, opts.repeat),
                "synthesize": best([*usmc, "synthesize", design, "--out", str(root / "s")], env, opts.repeat),
                "report cold": timed([*usmc, "report", design, "--out", str(root / "c.pdf")], cold_env),
                "report warm": best([*usmc, "report", design, "--out", str(root / "w.pdf")], env, opts.repeat),
                "synthesize --report warm": best(
                    [*usmc, "synthesize", design, "--out", str(root / "r"), "--report"], env, opts.repeat
                ),
            }
            print(f"{name}:")
            for k, (wall, cpu) in rows.items():
                print(f"  {k:26s} wall {wall:6.2f} s   cpu {cpu:6.2f} s")
            for k, what in ((0, "wall"), (1, "cpu")):
                ratio = rows["synthesize --report warm"][k] / rows["synthesize"][k]
                render = rows["report warm"][k] / rows["run"][k]
                print(f"  {what}: synthesize --report / synthesize = {ratio:.2f} (target <= 5);", end=" ")
                print(f"report warm / run = {render:.2f}")
    base = best([PY, "-c", "import typer"], dict(os.environ), opts.repeat)[0]
    with_pydantic = best([PY, "-c", "import typer, pydantic"], dict(os.environ), opts.repeat)[0]
    print(f"pydantic import (typer's parameter conversion): +{with_pydantic - base:.2f} s of start-up")


if __name__ == "__main__":
    main()
