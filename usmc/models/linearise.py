"""Linearisation of x_dot = f(x, u) at an operating point (equilibrium or steady motion).

A = df/dx, B = df/du at (x*, u*) by algorithmic differentiation of the model's forward
dynamics Function (thesis eq 78-79, 96).  The operating point may be a steady motion
(e.g. the rolling wheel with psi_dot = 2, thesis eq 79): then f(x*, u*) is not zero in the
position rows and the linearisation describes the deviations along that motion.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import casadi as ca
import numpy as np

from usmc.errors import InputError
from usmc.models.controllability import controllability_rank, uncontrollable_modes


@dataclass(frozen=True)
class Linearization:
    """Result of :func:`linearize`.

    Attributes
    ----------
    state, inputs : list of str
        Names in the order of the rows of A and the columns of B.
    A : (2n, 2n) array
    B : (2n, m) array
    x0, u0 : arrays
        The operating point.
    equilibrium_residual : (2n,) array
        f(x*, u*); zero at an equilibrium, [q_dot*, 0] along a steady motion.
    acceleration_residual : float
        max |q_ddot(x*, u*)|: zero iff the point is an equilibrium or a steady motion.
    controllability_rank : int
        Dimension of the controllable subspace (staircase reduction, not rank(ctrb)).
    uncontrollable_modes : list of dict
        PBH eigenvalues and left eigenvectors by state name.
    """

    model: str
    state: list
    inputs: list
    A: np.ndarray
    B: np.ndarray
    x0: np.ndarray
    u0: np.ndarray
    equilibrium_residual: np.ndarray
    acceleration_residual: float
    controllability_rank: int
    uncontrollable_modes: list

    @property
    def eigenvalues(self) -> np.ndarray:
        """The open-loop eigenvalues, eig(A) [1/s]."""
        return np.linalg.eigvals(self.A)

    def to_dict(self) -> dict:
        """Plain JSON-ready data with the documented keys."""
        return {
            "model": self.model,
            "state": self.state,
            "inputs": self.inputs,
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "operating_point": dict(zip(self.state + self.inputs, np.r_[self.x0, self.u0].tolist())),
            "equilibrium_residual": self.equilibrium_residual.tolist(),
            "acceleration_residual": self.acceleration_residual,
            "controllability_rank": self.controllability_rank,
            "uncontrollable_modes": self.uncontrollable_modes,
        }


def operating_point(model, values: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """(x*, u*) from named values of states and inputs; unnamed ones are 0.

    Raises
    ------
    InputError
        Naming the unknown key and listing the valid ones.
    """
    x = np.zeros(2 * model.n)
    u = np.zeros(model.m)
    for key, value in values.items():
        if key in model.state:
            x[model.state.index(key)] = value
        elif key in model.inputs:
            u[model.inputs.index(key)] = value
        else:
            valid = ", ".join(model.state + list(model.inputs))
            raise InputError(f"operating point: model {model.name!r} has no state or input {key!r} (valid: {valid})")
    return x, u


#: :func:`jacobians` of the last few forward-dynamics Functions: {id(f): (f, lin)}.  The entry
#: holds f itself, so its id is not reused while the entry lives.
_JACOBIANS: dict[int, tuple[ca.Function, ca.Function]] = {}
_JACOBIANS_KEPT = 16


def jacobians(model) -> ca.Function:
    """Function ``lin(x, u, p) -> (A, B, f)`` built by AD of the model's forward dynamics.

    Built once per forward-dynamics Function (a model linearised at several points reuses it).
    """
    f = model.dynamics.functions["f"]
    hit = _JACOBIANS.get(id(f))
    if hit is not None and hit[0] is f:
        return hit[1]
    lin = _jacobians(model, f)
    if len(_JACOBIANS) >= _JACOBIANS_KEPT:
        _JACOBIANS.pop(next(iter(_JACOBIANS)))
    _JACOBIANS[id(f)] = (f, lin)
    return lin


def _jacobians(model, f: ca.Function) -> ca.Function:
    X, U, P = ca.MX.sym("x", 2 * model.n), ca.MX.sym("u", model.m), ca.MX.sym("p", len(model.parameters))
    out = f(X, U, P)
    return ca.Function(
        "lin", [X, U, P], [ca.jacobian(out, X), ca.jacobian(out, U), out], ["x", "u", "p"], ["A", "B", "f"]
    )


def linearize(
    model, at: Mapping[str, float] | None = None, parameters: Mapping[str, float] | None = None
) -> Linearization:
    """Linearise a model at an operating point.

    Parameters
    ----------
    model : Model
    at : mapping, optional
        Values of states (``theta``, ``psi_dot``) and inputs at the point; others are 0.
    parameters : mapping, optional
        Parameter overrides.
    """
    x0, u0 = operating_point(model, dict(at or {}))
    p = model.p_vector(parameters)
    A, B, f0 = (np.array(v, dtype=float) for v in jacobians(model)(x0, u0, p))
    B = B.reshape(2 * model.n, model.m)
    f0 = f0.ravel()
    modes = [m.describe(model.state) for m in uncontrollable_modes(A, B)]
    return Linearization(
        model=model.name,
        state=model.state,
        inputs=list(model.inputs),
        A=A,
        B=B,
        x0=x0,
        u0=u0,
        equilibrium_residual=f0,
        acceleration_residual=float(np.max(np.abs(f0[model.n :]))) if model.n else 0.0,
        controllability_rank=controllability_rank(A, B),
        uncontrollable_modes=modes,
    )
