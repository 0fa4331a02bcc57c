"""Verification benchmark: ``verify`` of the n-link pendulum on a cart, n = 3, 6, 12, 24, 40.

What is measured, for each n in its own interpreter (so that the peak memory is that n's alone),
with the result cache off (``cache=False``):

* derive: ``usmc.models.chain.cart_pendulum_chain(n)``, i.e. the energies, M, C, G and every
  CasADi Function (best of 2);
* verify: ``verify(model, cache=False)``, every check (M positive definite, skew symmetry,
  Lagrange's equations at 200 states, energy drift over three free motions of 1 s), as wall
  and CPU seconds, and as a ratio to derive;
* drift: the energy-drift check alone, from the same seeded states as verify's, and its figure;
* peak: the process's peak resident memory (``ru_maxrss``), and the resident memory after
  imports and derivation.

``--reference`` adds, again one interpreter per n, the energy-drift check on the reference path
(:data:`usmc.models.integrator.REFERENCE`: BDF with Newton iteration on the Jacobian of the
right-hand side, what verify used before :data:`~usmc.models.integrator.FREE_MOTION`): its time,
its peak memory and the difference of the two figures (the tests hold it to 1e-9).  At n = 40
it takes about 30 s and 750 MiB.

The target: verify at n = 40 within 5 s on 2 cores (printed with its ratio).  The machine may
be shared: CPU seconds are printed beside wall seconds, and since verify runs in one thread (its
wall time on a free core is its CPU time) the target is judged on CPU seconds.

Run from the repository root: ``python bench/verify.py [--reference] [--ns 3,6,12,24,40]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
NS = (3, 6, 12, 24, 40)
TARGET_N, TARGET_S = 40, 5.0
DERIVE_REPEATS = 2


def worker(n: int, path: str) -> dict:
    """The figures of one n on one path ("fast": verify and its drift check; "reference": the drift check)."""
    import resource
    import time

    import numpy as np

    from usmc.models.chain import cart_pendulum_chain
    from usmc.models.integrator import FREE_MOTION, REFERENCE
    from usmc.models.verify import SAMPLES, SEED, _sample_states, check_energy_drift, verify

    def timed(fn):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        return out, time.perf_counter() - w0, time.process_time() - c0

    derive = min(timed(lambda: cart_pendulum_chain(n))[1] for _ in range(DERIVE_REPEATS))
    model = cart_pendulum_chain(n)
    p = model.p_vector()
    rss_derived = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    def drift(profile):
        rng = np.random.default_rng(SEED)
        _sample_states(model, SAMPLES, rng)  # the states verify draws before the free motions
        return check_energy_drift(model, p, rng, profile=profile)

    out: dict = {"n": n, "path": path, "derive": derive, "rss_derived": rss_derived}
    if path == "fast":
        report, out["verify"], out["verify_cpu"] = timed(lambda: verify(model, cache=False))
        out["passed"] = report.passed
        check, out["drift_s"], out["drift_cpu"] = timed(lambda: drift(FREE_MOTION))
        assert check.value == report.check("energy_drift").value, "the drift check is not verify's"
    else:
        check, out["drift_s"], out["drift_cpu"] = timed(lambda: drift(REFERENCE))
    out["drift"] = check.value
    out["peak"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def run_worker(n: int, path: str) -> dict:
    env = {**os.environ, "USMC_RESULT_CACHE": "0", "PYTHONPATH": str(REPO)}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(n), "--path", path]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO)
    if proc.returncode != 0:
        raise SystemExit(f"n = {n}, {path} path: the worker failed\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ns", default=",".join(map(str, NS)), help="chain sizes (default 3,6,12,24,40)")
    parser.add_argument("--reference", action="store_true", help="also the drift check on the reference path")
    parser.add_argument("--worker", type=int, metavar="N", help=argparse.SUPPRESS)
    parser.add_argument("--path", default="fast", choices=("fast", "reference"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker is not None:
        print(json.dumps(worker(args.worker, args.path)))
        return
    ns = [int(v) for v in args.ns.split(",")]
    print("verify of the n-link chain (result cache off); peak = peak resident memory of the process")
    head = f"{'n':>3} {'derive s':>9} {'verify s':>9} {'CPU s':>7} {'/derive':>8} {'drift s':>8} {'share':>6}"
    print(head + f" {'drift':>9} {'MiB derived':>11} {'MiB peak':>9}")
    fast = {}
    for n in ns:
        r = fast[n] = run_worker(n, "fast")
        print(
            f"{n:>3} {r['derive']:>9.3f} {r['verify']:>9.3f} {r['verify_cpu']:>7.3f} "
            f"{r['verify'] / r['derive']:>8.1f} {r['drift_s']:>8.3f} {r['drift_s'] / r['verify']:>6.0%} "
            f"{r['drift']:>9.1e} {r['rss_derived']:>11.0f} {r['peak']:>9.0f}" + ("" if r["passed"] else "  FAILED")
        )
    if args.reference:
        print("\nenergy drift on the reference path (BDF, Newton iteration on the Jacobian) against the fast path")
        cols = f"{'n':>3} {'ref s':>8} {'fast s':>8} {'ref CPU':>8} {'fast CPU':>9} {'CPU ratio':>9}"
        print(cols + f" {'MiB ref':>8} {'MiB fast':>9} {'|ref - fast|':>13}")
        for n in ns:
            r, f = run_worker(n, "reference"), fast[n]
            print(
                f"{n:>3} {r['drift_s']:>8.3f} {f['drift_s']:>8.3f} {r['drift_cpu']:>8.3f} {f['drift_cpu']:>9.3f} "
                f"{r['drift_cpu'] / f['drift_cpu']:>9.1f} {r['peak']:>8.0f} {f['peak']:>9.0f} "
                f"{abs(r['drift'] - f['drift']):>13.1e}"
            )
    if TARGET_N in fast:
        # verify runs in one thread: on a free core its wall time is its CPU time, and a shared
        # machine lengthens only the wall time, so the target is judged on CPU seconds.
        r = fast[TARGET_N]
        verdict = "met" if r["verify_cpu"] <= TARGET_S else "NOT met"
        print(f"\ntarget: verify at n = {TARGET_N} within {TARGET_S:.0f} s: {r['verify_cpu']:.2f} CPU s ", end="")
        print(f"({r['verify_cpu'] / TARGET_S:.2f} of it; {r['verify']:.2f} s wall), {verdict}")


if __name__ == "__main__":
    main()
