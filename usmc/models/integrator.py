"""One factory for CVODES integrators, with usmc's accuracy profiles.

Every ODE usmc integrates (free motion in verification, the closed loop in simulation) is set
up here, so the tolerances and the solver options live in one place.

* :data:`REFERENCE`: abstol = reltol = 1e-12, BDF with Newton iteration, where the integration
  error must stay far below the checked tolerances (a free simulation's energy drift).
* :data:`FREE_MOTION`: the same tolerances with Adams-Moulton and functional iteration, for
  verification (energy drift 1e-6, constraint 1e-6 m).  Free, unforced, undamped motion is not
  stiff, and at 1e-12 the step is limited by accuracy, not stability: Adams (orders up to 12)
  takes a third of BDF's steps (orders up to 5), and functional iteration never forms the
  Jacobian of the right-hand side.  For a 40-link chain (82 states, a numeric linear solve of
  M) building that Jacobian took 8 CPU s and 650 MiB and evaluating it 14 s of each 16 s free
  motion (3,000 steps, 174 Jacobians); on this profile a free motion takes 0.8 s (1,000 steps,
  1,544 right-hand sides, no Jacobian) and verify's peak memory is 100 MiB instead of 750 MiB.
  The figures agree with :data:`REFERENCE`'s to the integration error (tests/test_verify.py,
  bench/verify.py).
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
FREE_MOTION: Mapping[str, Any] = {
    **REFERENCE,
    "linear_multistep_method": "adams",
    "nonlinear_solver_iteration": "functional",
}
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
        CasADi's ODE dictionary, or a DAE Function (a compiled right-hand side).  With
        functional iteration a dictionary becomes a DAE Function whose derivatives are not
        built (:func:`underived`); a Function is used as given.
    grid : sequence of float
        Output times after t0 = 0 [s].
    profile : dict
        :data:`SIMULATION` (default), :data:`CONTINUOUS` or :data:`REFERENCE`.
    **options
        Overrides of single options.
    """
    opts = {**profile, **options}
    if isinstance(dae, ca.Function):
        problem: Mapping[str, Any] | ca.Function = dae
    elif opts.get("nonlinear_solver_iteration") == "functional":
        problem = underived(dae)
    else:
        problem = dict(dae)
    return ca.integrator(name, "cvodes", problem, 0.0, list(grid), opts)


def underived(dae: Mapping[str, Any]) -> ca.Function:
    """The DAE Function of an ODE dictionary ({"x", "p", "ode"}, optionally "t") without derivatives.

    CasADi forms the Jacobian of the right-hand side when an integrator is created, whether or
    not the nonlinear iteration uses it; functional iteration never does.  This Function has
    automatic differentiation switched off, so only a finite-difference Jacobian is set up (at
    no cost, and never evaluated: the integrator's ``nlinsetups`` stays 0).  Its values are
    those of the dictionary's expressions, operation for operation.
    """
    x: Any = dae["x"]
    sym: Any = ca.MX if isinstance(x, ca.MX) else ca.SX
    inputs: list[Any] = [dae.get("t", sym.sym("t")), x, sym.sym("z", 0), dae.get("p", sym.sym("p", 0)), sym.sym("u", 0)]
    none = sym(0, 1)
    return ca.Function(
        "underived",
        inputs,
        [dae["ode"], none, none, none],
        ca.dyn_in(),
        ca.dyn_out(),
        {"enable_forward": False, "enable_reverse": False, "enable_jacobian": False, "enable_fd": True},
    )
