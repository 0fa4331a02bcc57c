"""One factory for CVODES integrators, with usmc's two accuracy profiles.

Every ODE usmc integrates (free motion in verification, the closed loop in simulation) is set
up here, so the tolerances and the solver options live in one place.

* :data:`REFERENCE`: abstol = reltol = 1e-12, for verification, where the integration error
  must stay far below the checked tolerances (energy drift 1e-6, constraint 1e-6 m).
* :data:`SIMULATION`: abstol 1e-9, reltol 1e-8, functional iteration, solver warnings silenced
  (a divergence is reported as a verdict).  For integrations restarted at every control sample
  (the sampled loop, 10 ms apart): there the Newton iteration's Jacobian at each restart costs
  more than it saves (Segbot hardware figure-8: 2.7 s functional, 4.0 s Newton).
* :data:`CONTINUOUS`: the same tolerances with BDF and Newton iteration (CVODES' default), for
  long continuous stretches (seconds between restarts).  The closed loops with a sliding-mode
  law are mildly stiff: functional iteration limits the step to its convergence region (planar
  Segbot over 25 s: 13,000 steps and 21,000 right-hand sides) where Newton takes 2,100 steps
  and 2,400 right-hand sides, 6x faster, at the same error against a 1e-13 reference.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import casadi as ca
import numpy as np

REFERENCE: Mapping[str, Any] = {"abstol": 1e-12, "reltol": 1e-12, "max_num_steps": 200000}
SIMULATION: Mapping[str, Any] = {
    "abstol": 1e-9,
    "reltol": 1e-8,
    "max_num_steps": 20000,
    "disable_internal_warnings": True,
    "nonlinear_solver_iteration": "functional",
    "show_eval_warnings": False,
}
CONTINUOUS: Mapping[str, Any] = {
    key: value for key, value in SIMULATION.items() if key != "nonlinear_solver_iteration"
} | {"nonlinear_solver_iteration": "newton"}


def cvodes(
    name: str,
    dae: Mapping[str, Any] | ca.Function,
    grid: Sequence[float] | np.ndarray,
    profile: Mapping[str, Any] = SIMULATION,
    **options,
) -> ca.Function:
    """A CVODES integrator of ``dae`` ({"x", "p", "ode"} and optionally "t") from t = 0 to ``grid``.

    Parameters
    ----------
    name : str
    dae : dict or casadi.Function
        CasADi's ODE dictionary, or a DAE Function (a compiled right-hand side).
    grid : sequence of float
        Output times after t0 = 0 [s].
    profile : dict
        :data:`SIMULATION` (default), :data:`CONTINUOUS` or :data:`REFERENCE`.
    **options
        Overrides of single options.
    """
    problem = dae if isinstance(dae, ca.Function) else dict(dae)
    return ca.integrator(name, "cvodes", problem, 0.0, list(grid), {**profile, **options})
