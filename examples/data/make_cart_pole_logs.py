"""Write the two cart-pole logs of docs/identify.md from an independent simulation.

The cart-pole's equations of motion are written out here (Lagrange's equations of the model in
examples/models/cart-pole.toml) and integrated by scipy's DOP853, not by usmc, with the
pendulum's m_p = 1.2 kg and J = 0.25 kg m^2 (the built-in defaults are 1.0 and 0.2):

* cart_pole_swing.csv: the pendulum swinging about its hanging position under a force
  F = 6 sin 7t from a function generator (a continuous signal, sampled: cubic hold), 2 s at 100 Hz;
* cart_pole_balancing.csv: the pendulum balanced upright (unstable) by a digital state feedback
  at 50 Hz with a dither, the command held between updates (zero-order hold), 5 s.

Cart position x (m) and angle theta (rad) carry white noise of 1e-3 (seeded).  Run from the
repository root: python examples/data/make_cart_pole_logs.py
"""

from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import solve_continuous_are

HERE = Path(__file__).resolve().parent
P = dict(Mm=5.0, m_p=1.2, l=0.7, J=0.25, g=9.81)


def rhs(x, F):
    a = 0.5 * P["m_p"] * P["l"]
    _, th, xd, thd = x
    M = np.array([[P["Mm"], -a * np.cos(th)], [-a * np.cos(th), P["J"]]])
    qdd = np.linalg.solve(M, [F - a * np.sin(th) * thd**2, a * P["g"] * np.sin(th)])
    return np.array([xd, thd, qdd[0], qdd[1]])


def write(name, t, F, X, comments, seed):
    e = np.random.default_rng(seed).normal(0.0, 1e-3, (2, t.size))
    lines = [f"# {c}" for c in comments] + ["t,F,x,theta"]
    lines += [f"{a:.4f},{f:.9g},{x:.9g},{th:.9g}" for a, f, x, th in zip(t, F, X[0] + e[0], X[1] + e[1])]
    (HERE / name).write_text("\n".join(lines) + "\n")


def swing():
    t = np.round(np.arange(0.0, 2.0 + 1e-9, 0.01), 6)
    force = lambda s: 6.0 * np.sin(7.0 * s)  # noqa: E731
    sol = solve_ivp(lambda s, x: rhs(x, force(s)), (0, t[-1]), [0.1, np.pi - 0.5, 0.0, 0.3], t_eval=t,
                    method="DOP853", rtol=1e-12, atol=1e-12)  # fmt: skip
    comments = [
        "Cart-pole swinging about its hanging position, simulated by make_cart_pole_logs.py (m_p = 1.2, J = 0.25).",
        "F: force from a function generator, 6 sin 7t, sampled at 100 Hz; x, theta with 1e-3 white noise.",
        "input_hold: cubic",
    ]
    write("cart_pole_swing.csv", t, force(t), sol.y, comments, seed=1)


def balancing():
    a = 0.5 * P["m_p"] * P["l"]
    Mi = np.linalg.inv([[P["Mm"], -a], [-a, P["J"]]])
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2:, 1] = Mi @ [0.0, a * P["g"]]
    B = np.zeros((4, 1))
    B[2:, 0] = Mi @ [1.0, 0.0]
    K = (B.T @ solve_continuous_are(A, B, np.diag([10.0, 10.0, 1.0, 1.0]), np.eye(1))).ravel()
    t = np.round(np.arange(0.0, 5.0 + 1e-9, 0.02), 6)
    X, F = [np.array([0.0, 0.1, 0.0, 0.0])], []
    for k in range(t.size):
        F.append(float(-K @ X[-1] + 3.0 * np.sin(2.3 * t[k]) + 2.0 * np.sin(5.1 * t[k])))
        if k + 1 < t.size:
            seg = solve_ivp(
                lambda s, x: rhs(x, F[-1]), (t[k], t[k + 1]), X[-1], method="DOP853", rtol=1e-12, atol=1e-12
            )
            X.append(seg.y[:, -1])
    comments = [
        "Cart-pole balanced upright by a digital state feedback at 50 Hz, simulated by make_cart_pole_logs.py",
        "(m_p = 1.2, J = 0.25). F: the command the controller wrote, held until its next update; x, theta",
        "with 1e-3 white noise. The open-loop model is unstable (a mode growing at 4.4 /s).",
        "input_hold: zoh",
    ]
    write("cart_pole_balancing.csv", t, np.array(F), np.array(X).T, comments, seed=2)


if __name__ == "__main__":
    swing()
    balancing()
