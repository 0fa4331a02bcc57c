"""Writes five-link-arm-expanded.toml: a machine-written model file (run once; the file is committed).

The kinetic and potential energies of a planar five-link arm hanging from a fixed pivot (link i:
length l_i = 1 + (i-1)/10, mass m_i = 1 + (i-1)/5, a uniform rod about its centre), written by
sympy fully expanded (products of sines and cosines of single angles): about 10^5 characters,
as a symbolic tool writes a modest robot's energy.  Angles are relative (q_i from link i-1).
"""

from pathlib import Path

import sympy as sp

N = 5


def energies(n: int):
    q = sp.symbols(f"q1:{n + 1}")
    qd = [sp.Symbol(f"q{i + 1}_dot") for i in range(n)]
    x = y = 0
    T = V = 0
    ang = angd = 0
    for i in range(n):
        ang += q[i]
        angd += qd[i]
        length, mass = 1 + sp.Rational(i, 10), 1 + sp.Rational(i, 5)
        cx, cy = x + length / 2 * sp.sin(ang), y - length / 2 * sp.cos(ang)
        vx = sum(sp.diff(cx, q[j]) * qd[j] for j in range(n))
        vy = sum(sp.diff(cy, q[j]) * qd[j] for j in range(n))
        T += mass * (vx**2 + vy**2) / 2 + mass * length**2 / 24 * angd**2
        V += mass * sp.Rational(981, 100) * cy
        x, y = x + length * sp.sin(ang), y - length * sp.cos(ang)
    return sp.expand(sp.expand_trig(T)), sp.expand(sp.expand_trig(V))


def main() -> None:
    T, V = energies(N)
    coords = ", ".join(f'"q{i + 1}"' for i in range(N))
    inputs = ", ".join(f'"tau{i + 1}"' for i in range(N))
    rows = ", ".join("[" + ", ".join('"1"' if i == j else '"0"' for j in range(N)) + "]" for i in range(N))
    text = (
        "# Written by tests/data/make_five_link_arm.py (sympy, fully expanded): do not edit.\n"
        'name = "five-link-arm-expanded"\n'
        f"coordinates = [{coords}]\n"
        'description = "planar five-link arm, energies as a symbolic tool writes them"\n\n'
        "[energy]\n"
        f'kinetic = "{sp.sstr(T).replace("**", "^")}"\n'
        f'potential = "{sp.sstr(V).replace("**", "^")}"\n\n'
        "[inputs]\n"
        f"names = [{inputs}]\n"
        f"map = [{rows}]\n"
    )
    Path(__file__).with_name("five-link-arm-expanded.toml").write_text(text, encoding="utf-8")


if __name__ == "__main__":
    main()
