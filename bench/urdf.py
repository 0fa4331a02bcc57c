"""URDF benchmark: deriving an n-link chain from a URDF against the same chain from a model TOML file.

What is measured, for n = 3, 6, 12 (``--ns``):

* URDF: ``usmc.models.urdf_model.load_model_urdf(path)`` on a generated n-link pendulum (links
  of mass 0.5 kg with their centres of mass 0.2 m along the link and a full inertia tensor,
  revolute joints about y 0.4 m apart, the first one actuated by a transmission): reading
  the XML, building the energies from the tree, deriving M, C, G and every CasADi Function.
* TOML: ``usmc.models.toml_model.load_model_toml`` on the model file ``usmc models chain.urdf
  --toml`` writes for the same URDF: the same system, its energies parsed from text.

Both best of ``--repeats`` (3) in this process; the ratio URDF / TOML is the figure of merit
(the kinematic tree's cost over the text route).  As a check that the same system is compared,
the two mass matrices at a seeded random state must agree to 1e-12.

Run from the repository root: ``python bench/urdf.py [--ns 3,6,12] [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from usmc.models.toml_model import load_model_toml  # noqa: E402
from usmc.models.urdf_model import load_model_urdf, urdf_to_toml  # noqa: E402


def chain_urdf(n: int) -> str:
    """An n-link pendulum hanging from a fixed base, every joint about y, the first one driven."""
    links = ['  <link name="base"/>']
    joints = []
    for k in range(1, n + 1):
        links.append(
            f'  <link name="link{k}"><inertial><origin xyz="0.01 0 -0.2" rpy="0.1 0 0"/><mass value="0.5"/>'
            '<inertia ixx="0.007" iyy="0.0068" izz="0.0004" ixy="0.0001" ixz="0" iyz="0"/></inertial></link>'
        )
        parent = "base" if k == 1 else f"link{k - 1}"
        z = 0.0 if k == 1 else -0.4
        joints.append(
            f'  <joint name="q{k}" type="continuous"><parent link="{parent}"/><child link="link{k}"/>'
            f'<origin xyz="0 0 {z}"/><axis xyz="0 1 0"/></joint>'
        )
    transmission = (
        '  <transmission name="t1"><type>transmission_interface/SimpleTransmission</type>'
        '<joint name="q1"/><actuator name="m1"/></transmission>'
    )
    return "\n".join(['<?xml version="1.0"?>', f'<robot name="chain{n}">', *links, *joints, transmission, "</robot>"])


def best(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ns", default="3,6,12", help="chain lengths, comma separated")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    ns = [int(v) for v in args.ns.split(",")]
    print(f"{'n':>3}  {'URDF [s]':>9}  {'TOML [s]':>9}  {'URDF/TOML':>9}  {'|dM|':>8}")
    with tempfile.TemporaryDirectory() as tmp:
        for n in ns:
            urdf = Path(tmp) / f"chain{n}.urdf"
            urdf.write_text(chain_urdf(n))
            toml = Path(tmp) / f"chain{n}.toml"
            toml.write_text(urdf_to_toml(urdf))
            t_urdf, m_urdf = best(lambda: load_model_urdf(urdf), args.repeats)
            t_toml, m_toml = best(lambda: load_model_toml(toml), args.repeats)
            q = np.random.default_rng(n).uniform(-np.pi, np.pi, n)
            Mu = np.array(m_urdf.dynamics.functions["M"](q=q, p=m_urdf.p_vector())["M"])  # type: ignore[attr-defined]
            Mt = np.array(m_toml.dynamics.functions["M"](q=q, p=m_toml.p_vector())["M"])  # type: ignore[attr-defined]
            diff = float(np.max(np.abs(Mu - Mt)) / np.max(np.abs(Mt)))
            if diff > 1e-12:
                print(f"n = {n}: the two models differ (relative |dM| = {diff:.3g})", file=sys.stderr)
                return 1
            print(f"{n:>3}  {t_urdf:>9.3f}  {t_toml:>9.3f}  {t_urdf / t_toml:>9.2f}  {diff:>8.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
