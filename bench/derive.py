"""Derivation benchmark: usmc against sympy.physics.mechanics on an n-link pendulum on a cart.

What is measured, for n = 1..20 and 40 (``--max-n``, ``--quick``):

* usmc, derive: the call ``usmc.models.chain.cart_pendulum_chain(n)``, i.e. building the SX
  energies, deriving M, C, G and building every CasADi Function including the forward
  dynamics ``q_ddot`` and ``f``.  Best of 3 repeats.
* usmc, first eval: the first call ``functions["q_ddot"](q, q_dot, u, p)`` on a freshly
  derived model, at a random state.  Best of 3 repeats (one fresh model per repeat).
* sympy: ``LagrangesMethod.form_lagranges_equations()`` plus ``mass_matrix_full`` and
  ``forcing_full`` for the same system (cart ``M_c``, point masses ``m`` at the link ends,
  links ``l``, absolute angles from the upward vertical, force ``F`` on the cart; see
  ``usmc/models/chain.py``).  Building the particles and the Lagrangian is not timed; sympy
  builds no C.  One run per n, each in its own interpreter with a timeout
  (``--sympy-timeout``); after the first timeout larger n are skipped.
* sympy with the SymEngine backend: the same, with ``USE_SYMENGINE=1`` set in the worker's
  environment before sympy is imported.  Only sympy versions whose physics.mechanics goes
  through ``sympy.core.backend`` honour it (1.12 does, 1.14 does not); the worker reports which
  matrix type it got, and the column is left out, with the reason printed, when the backend
  was not used.
  ``--sympy-python`` runs the sympy workers under another interpreter (e.g. one with
  ``sympy==1.12``, ``symengine`` and ``numpy``).

It then prints usmc's time against the published sympy+SymEngine figures (mass matrix and
forcing only) and against a bare CasADi prototype on this machine (M, C, G and forward
dynamics for n = 10 in 0.15 s; target ratio <= 2).  As a check that the same system is
compared, sympy's mass matrix for n = 2 at a random state must equal usmc's ``M(q, p)`` to
1e-10.

Run from the repository root: ``python bench/derive.py [--quick] [--max-n N]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FULL_NS = list(range(1, 21)) + [40]
QUICK_NS = [1, 2, 5, 10]
REPEATS = 3
PUBLISHED_SYMENGINE = {10: 0.17, 20: 0.95, 40: 7.0}  # seconds, mass matrix and forcing only
PROTOTYPE_N, PROTOTYPE_S, PROTOTYPE_TARGET = 10, 0.15, 2.0
CHECK_N, CHECK_TOL = 2, 1e-10
PARAMETERS = dict(M_c=1.0, m=0.1, l=0.5, g=9.81)  # cart_pendulum_chain's defaults, in its order


# --------------------------------------------------------------------------- sympy side
# The sympy worker runs in its own interpreter (possibly without casadi), so it imports
# only sympy, and only after the parent has set USE_SYMENGINE in its environment.


def sympy_chain(n: int):
    """LagrangesMethod (equations not yet formed), coordinates and parameter symbols."""
    import sympy as sm
    import sympy.physics.mechanics as me

    q = me.dynamicsymbols(f"x theta1:{n + 1}")
    qd = me.dynamicsymbols(f"x theta1:{n + 1}", 1)
    params = sm.symbols(" ".join(PARAMETERS))
    M_c, m, l, g = params
    N = me.ReferenceFrame("N")
    O = me.Point("O")
    joint = O.locatenew("P0", q[0] * N.x)
    joint.set_vel(N, qd[0] * N.x)
    particles = [me.Particle("cart", joint, M_c)]
    for k in range(1, n + 1):
        joint = joint.locatenew(f"P{k}", l * sm.sin(q[k]) * N.x + l * sm.cos(q[k]) * N.y)
        joint.set_vel(N, joint.pos_from(O).dt(N))
        bob = me.Particle(f"bob{k}", joint, m)
        bob.potential_energy = m * g * joint.pos_from(O).dot(N.y)
        particles.append(bob)
    F = me.dynamicsymbols("F")
    lm = me.LagrangesMethod(me.Lagrangian(N, *particles), q, forcelist=[(particles[0].point, F * N.x)], frame=N)
    return lm, q, params


def sympy_worker(n: int, sample: str | None) -> None:
    """Time one sympy derivation and print the result as JSON (one line on stdout)."""
    import sympy

    try:
        import symengine

        symengine_version = symengine.__version__
    except ImportError:
        symengine_version = None
    lm, q, params = sympy_chain(n)
    start = time.perf_counter()
    lm.form_lagranges_equations()
    mass, _ = lm.mass_matrix_full, lm.forcing_full  # both are part of the timed work
    seconds = time.perf_counter() - start
    out = dict(
        seconds=seconds,
        backend=type(mass).__module__.split(".")[0],
        sympy=sympy.__version__,
        symengine=symengine_version,
    )
    if sample is not None:
        values = json.loads(sample)
        subs = dict(zip(q, values["q"])) | dict(zip(params, values["p"]))
        out["M"] = [[float(lm.mass_matrix[i, j].subs(subs)) for j in range(n + 1)] for i in range(n + 1)]
    print(json.dumps(out))


def run_sympy(python: str, n: int, timeout: float, symengine: bool, sample: dict | None = None) -> dict | None:
    """One sympy worker in a subprocess; None on timeout, ``{"error": ...}`` if it failed."""
    env = dict(os.environ, USE_SYMENGINE="1" if symengine else "0")
    cmd = [python, str(Path(__file__).resolve()), "--sympy-worker", str(n)]
    if sample is not None:
        cmd += ["--sample", json.dumps(sample)]
    try:
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return None
    if proc.returncode != 0:
        lines = proc.stderr.strip().splitlines() or [f"exit code {proc.returncode}"]
        return {"error": lines[-1]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def sympy_series(python: str, ns: list[int], timeout: float, symengine: bool) -> tuple[dict, str | None]:
    """sympy times (seconds, or "timeout"/"skipped") for increasing n, and a problem or None.

    Larger n are skipped after the first timeout.  A failed worker, or with ``symengine`` a
    first worker that did not actually run on SymEngine, ends the series: no times and the
    reason are returned.
    """
    results: dict[int, float | str] = {}
    for n in sorted(ns):
        if results and not isinstance(results[max(results)], float):
            results[n] = "skipped"
            continue
        res = run_sympy(python, n, timeout, symengine)
        if res is None:
            results[n] = "timeout"
        elif "error" in res:
            return {}, f"sympy worker failed at n={n}: {res['error']}"
        elif symengine and res["backend"] != "symengine":
            reason = (
                "symengine is not installed for the sympy interpreter"
                if res["symengine"] is None
                else f"sympy {res['sympy']} ignores USE_SYMENGINE (its physics.mechanics does not use "
                f"sympy.core.backend; sympy 1.12's does, see --sympy-python), matrices came back as {res['backend']}"
            )
            return {}, reason
        else:
            results[n] = res["seconds"]
    return results, None


# --------------------------------------------------------------------------- usmc side


def usmc_times(n: int, rng) -> tuple[float, float]:
    """Best-of-REPEATS (derive, first q_ddot evaluation) times in seconds."""
    from usmc.models.chain import cart_pendulum_chain

    derive, first_eval = math.inf, math.inf
    for _ in range(REPEATS):
        start = time.perf_counter()
        model = cart_pendulum_chain(n)
        derive = min(derive, time.perf_counter() - start)
        q, q_dot = rng.uniform(-math.pi, math.pi, n + 1), rng.uniform(-2, 2, n + 1)
        u, p = rng.uniform(-1, 1, model.m), model.p_vector()
        start = time.perf_counter()
        model.dynamics.functions["q_ddot"](q, q_dot, u, p)
        first_eval = min(first_eval, time.perf_counter() - start)
    return derive, first_eval


def check_mass_matrix(python: str, timeout: float, rng, symengine: bool) -> str:
    """Compare sympy's and usmc's mass matrices for n = CHECK_N at one random state."""
    import numpy as np

    from usmc.models.chain import cart_pendulum_chain

    model = cart_pendulum_chain(CHECK_N)
    q = rng.uniform(-math.pi, math.pi, CHECK_N + 1)
    p = model.p_vector()
    res = run_sympy(python, CHECK_N, timeout, symengine, sample=dict(q=q.tolist(), p=p.tolist()))
    label = f"mass-matrix check n={CHECK_N}, {'sympy+SymEngine' if symengine else 'sympy'}"
    if res is None or "error" in res:
        return f"{label}: did not finish ({'timeout' if res is None else res['error']})"
    label += f" (sympy {res['sympy']}, symengine {res['symengine']})" if symengine else f" (sympy {res['sympy']})"
    diff = float(np.max(np.abs(np.array(res["M"]) - np.array(model.dynamics.functions["M"](q, p)))))
    verdict = "agree" if diff <= CHECK_TOL else "DISAGREE"
    return f"{label} vs usmc: {verdict} (max |difference| {diff:.1e})"


# --------------------------------------------------------------------------- report


def fmt(value, digits=4) -> str:
    return f"{value:.{digits}f}" if isinstance(value, float) else str(value)


def ratio(num, den) -> str:
    if not (isinstance(num, float) and isinstance(den, float)):
        return "-"
    r = num / den
    return f"{r:.0f}" if r >= 100 else f"{r:.3g}"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-n", type=int, default=40, help="largest n to run (default 40)")
    parser.add_argument(
        "--sympy-timeout", type=float, default=None, help="seconds per sympy case (default 120, 30 with --quick)"
    )
    parser.add_argument("--quick", action="store_true", help="n = 1, 2, 5, 10 only, 30 s sympy timeout")
    parser.add_argument(
        "--sympy-python", default=sys.executable, help="interpreter for the sympy workers (default: this one)"
    )
    parser.add_argument("--sympy-worker", type=int, metavar="N", help=argparse.SUPPRESS)
    parser.add_argument("--sample", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.sympy_worker is not None:
        sympy_worker(args.sympy_worker, args.sample)
        return

    import casadi
    import numpy as np

    sys.path.insert(0, str(REPO))
    ns = [n for n in (QUICK_NS if args.quick else FULL_NS) if n <= args.max_n]
    timeout = args.sympy_timeout if args.sympy_timeout is not None else (30.0 if args.quick else 120.0)
    rng = np.random.default_rng(0)

    print(f"python {sys.version.split()[0]}, casadi {casadi.__version__}; sympy workers: {args.sympy_python}")
    usmc = {n: usmc_times(n, rng) for n in ns}
    sympy_plain, problem = sympy_series(args.sympy_python, ns, timeout, symengine=False)
    if problem:
        print(f"sympy: {problem}")
    sympy_se, se_problem = sympy_series(args.sympy_python, ns, timeout, symengine=True)
    if se_problem:
        print(f"sympy+SymEngine: not measured: {se_problem}")
    print(check_mass_matrix(args.sympy_python, timeout, rng, symengine=False))
    if sympy_se:
        print(check_mass_matrix(args.sympy_python, timeout, rng, symengine=True))

    header = ["n", "usmc derive [s]", "usmc 1st eval [s]", "sympy [s]", "sympy/usmc"]
    if sympy_se:
        header += ["sympy+SymEngine [s]", "SymEngine/usmc"]
    rows = []
    for n in ns:
        derive, first = usmc[n]
        plain = sympy_plain.get(n, "-")
        row = [str(n), fmt(derive), fmt(first, 6), fmt(plain), ratio(plain, derive)]
        if sympy_se:
            se = sympy_se.get(n, "-")
            row += [fmt(se), ratio(se, derive)]
        rows.append(row)
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    print(f"\nsympy timeout {timeout:g} s; usmc best of {REPEATS}, sympy one run\n")
    print("  ".join(h.rjust(w) for h, w in zip(header, widths)))
    for row in rows:
        print("  ".join(c.rjust(w) for c, w in zip(row, widths)))

    published = [n for n in PUBLISHED_SYMENGINE if n in usmc]
    if published:
        print("\npublished sympy+SymEngine (mass matrix and forcing, no C):")
    for n in published:
        ref = PUBLISHED_SYMENGINE[n]
        print(f"  n={n:>2}: {ref:.2f} s; usmc derive {usmc[n][0]:.4f} s, usmc/published = {usmc[n][0] / ref:.3f}")
    if PROTOTYPE_N in usmc:
        r = usmc[PROTOTYPE_N][0] / PROTOTYPE_S
        verdict = "met" if r <= PROTOTYPE_TARGET else "NOT met"
        print(
            f"bare CasADi prototype (M, C, G, forward dynamics, n={PROTOTYPE_N}): {PROTOTYPE_S} s; "
            f"usmc/prototype = {r:.3f} (target <= {PROTOTYPE_TARGET:g}: {verdict})"
        )


if __name__ == "__main__":
    main()
