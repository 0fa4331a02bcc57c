"""Spectral radius and second-lap position error against the sample rate.

For the thesis's chapter-5 gains (``segbot-hw-figure8``, eq 125) and for the gains matched to
the 100 Hz discrete LQR (``segbot-hw-figure8-sampled``), both with the DC motors on the
figure-8 of eq 124: rho of the sampled inner loop (motors' duty map included, navigation-owned
positions left out, :mod:`usmc.synth.ratescan`) and, from a full simulation at each rate,
the verdict, the mean position error over the second lap and the fraction of samples with a
saturated duty cycle.  The gains stay those synthesised once; only the rate of the loop changes.

Run: .venv/bin/python bench/sampled.py [--rates 25,50,100,200,400]
"""

from __future__ import annotations

import argparse
import time

from usmc.synth.design.loader import load_design
from usmc.synth.pipeline import synthesize
from usmc.synth.ratescan import loop_spectral_radius, rate_scan, synthesis_loop
from usmc.synth.run import simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", default="25,50,100,200,400")
    ap.add_argument("--designs", default="segbot-hw-figure8,segbot-hw-figure8-sampled")
    args = ap.parse_args()
    rates = [float(r) for r in args.rates.split(",")]
    print(
        f"{'design':28s} {'rate':>6s} {'rho':>9s} {'verdict':>9s} {'lap-2 err [m]':>13s} {'sat':>6s} {'wall [s]':>8s}"
    )
    for name in args.designs.split(","):
        d = load_design(name)
        syn = synthesize(d)
        A, B, ctrl, motor, delay = synthesis_loop(syn)
        scan = rate_scan(syn)
        for f in rates:
            rho = loop_spectral_radius(A, B, ctrl, f, delay, motor)
            t0 = time.perf_counter()
            res = simulate(d, synthesis=syn, rate=f)
            wall = time.perf_counter() - t0
            m = res.metrics
            err = m.get("mean_position_error")
            sat = m.get("saturated_fraction")
            err_s = "-" if err is None or res.verdict != "ok" else f"{err:.4f}"
            sat_s = "-" if sat is None else f"{100 * sat:.1f}%"
            print(f"{name:28s} {f:6g} {rho:9.5f} {res.verdict:>9s} {err_s:>13s} {sat_s:>6s} {wall:8.1f}", flush=True)
        print(f"{name:28s} min stable rate: {scan.min_stable_rate} Hz ({scan.reason})", flush=True)


if __name__ == "__main__":
    main()
