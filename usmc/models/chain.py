"""Reference model family: an n-link pendulum on a cart (point masses at the link ends).

Used by the controllability tests (ill-conditioned linearisations) and the derivation
benchmark.  Coordinates ``x, theta1 .. thetan`` (absolute link angles from the upward
vertical), input ``F`` on the cart; parameters ``M_c`` (cart mass), ``m`` (each bob), ``l``
(each link), ``g``::

    x_k = x + sum_{i<=k} l sin(theta_i),   y_k = sum_{i<=k} l cos(theta_i),
    T = 1/2 M_c x_dot^2 + sum_k 1/2 m (x_k_dot^2 + y_k_dot^2),   V = sum_k m g y_k.
"""

from __future__ import annotations

import casadi as ca

from usmc.models.model import Model, Symbols

#: Parameters of the chain that must be positive.
POSITIVE = ("M_c", "m", "l", "g")
#: Links of the built-in models ``chain-1`` .. ``chain-20``.
BUILTIN_LINKS = range(1, 41)


def chain_links(name: str) -> int | None:
    """N of a built-in chain name ``chain-N`` (N in :data:`BUILTIN_LINKS`), else None."""
    head, _, tail = str(name).partition("-")
    if head != "chain" or not tail.isdigit() or tail != str(int(tail)):
        return None
    return int(tail) if int(tail) in BUILTIN_LINKS else None


def chain_symbols(n: int, M_c: float = 1.0, m: float = 0.1, l: float = 0.5, g: float = 9.81) -> Symbols:
    """The symbol table of the n-link chain (no derivation)."""
    if n < 1:
        raise ValueError("n must be at least 1")
    coords = ["x"] + [f"theta{i}" for i in range(1, n + 1)]
    return Symbols(coords, dict(M_c=M_c, m=m, l=l, g=g), ["F"])


def cart_pendulum_chain(
    n: int, M_c: float = 1.0, m: float = 0.1, l: float = 0.5, g: float = 9.81, name: str | None = None
) -> Model:
    """Declare the n-link pendulum on a cart (n >= 1); see the module docstring."""
    s = chain_symbols(n, M_c, m, l, g)
    xd = s["x_dot"]
    mb, lb, gb = s["m"], s["l"], s["g"]
    T = 0.5 * s["M_c"] * xd**2
    V = ca.SX(0)
    vx, vy, y = xd, ca.SX(0), ca.SX(0)
    for i in range(1, n + 1):
        th, thd = s[f"theta{i}"], s[f"theta{i}_dot"]
        vx = vx + lb * ca.cos(th) * thd
        vy = vy - lb * ca.sin(th) * thd
        y = y + lb * ca.cos(th)
        T = T + 0.5 * mb * (vx**2 + vy**2)
        V = V + mb * gb * y
    B = [[1]] + [[0]] * n
    return Model.declare(
        name or f"cart-pendulum-{n}",
        s,
        T,
        V,
        B,
        units=dict(M_c="kg", m="kg", l="m", g="m/s^2"),
        description=f"{n}-link pendulum on a cart, point masses, force on the cart",
        positive=POSITIVE,
        reference="reference model (not in the thesis)",
    )
