"""Numerical values of a model's dynamics at one state (``usmc dynamics``)."""

from __future__ import annotations

from typing import Mapping

import numpy as np

from usmc.models.linearise import operating_point


def dynamics_at(model, at: Mapping[str, float], parameters: Mapping[str, float] | None = None) -> dict:
    """M, C, G, B, Cd and q_ddot at the state and inputs given by name (others 0).

    Returns plain data with the documented keys ``M``, ``C``, ``G``, ``B``, ``Cd``, ``q_ddot``,
    ``coordinates`` (plus ``model``, ``inputs``, ``state``).
    """
    x, u = operating_point(model, at)
    p = model.p_vector(parameters)
    q, qd = x[: model.n], x[model.n :]
    fn = model.dynamics.functions
    as_list = lambda v: np.array(v, dtype=float).tolist()
    return {
        "model": model.name,
        "coordinates": list(model.coordinates),
        "inputs": list(model.inputs),
        "state": dict(zip(model.state, x.tolist())),
        "input_values": dict(zip(model.inputs, u.tolist())),
        "M": as_list(fn["M"](q, p)),
        "C": as_list(fn["C"](q, qd, p)),
        "G": np.array(fn["G"](q, p), dtype=float).ravel().tolist(),
        "B": as_list(fn["B"](q, p)),
        "Cd": as_list(fn["Cd"](q, p)),
        "q_ddot": np.array(fn["q_ddot"](q, qd, u, p), dtype=float).ravel().tolist(),
    }
