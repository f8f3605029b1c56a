"""`solve_statics`: the one entry point of the statics, for either input kind (`Tensions`:
`_solve.py`; `Displacements`: `_displacement.py`)."""

from __future__ import annotations

from .._inputs import Displacements, as_inputs
from .._model import ExternalLoad, Robot
from ._displacement import solve_displaced
from ._options import StaticsSolver
from ._solution import StaticsSolution
from ._solve import solve_tensioned


def solve_statics(
    robot: Robot,
    inputs,
    *,
    friction_bound="loading",
    friction_iterations: int | None = None,
    load: ExternalLoad | None = None,
    q0=None,
    solver: StaticsSolver | None = None,
    throw: bool = True,
) -> StaticsSolution:
    """Static equilibrium of `robot` under its cable inputs.

    **Arguments:**
    - `inputs`: `Tensions(values)` (C,) N, applied base tensions (a plain array means
      tensions), or `Displacements(values, pretension=...)` (C,) m, base displacements of
      position-controlled motors, with the tendon stiffness `robot.tendon_stiffness`
      (inextensible by default) and slack cables (the equations are in docs/model.md). Under
      displacements the unknowns are the shape and the tensions together, and the
      `continuation` fallback of `solver` follows the displacements from 0 to their full
      value.
    - `friction_bound`: the friction *bound* of quasi-static belt friction: "loading" (s = -1,
      the tension is being raised), "unloading" (s = +1, being lowered), "none" (s = 0), or
      the factor s itself, a number in [-1, 1] or an (N-1, C) array of them (one per cable
      and disk). (The dynamics take a friction *law*, `ModelOptions(friction=...)`.)
    - `friction_iterations`: None for the exact limit of the friction fixed point, else the
      paper's number of friction rounds (1 = constant tension, the paper uses 3).
    - `load`: optional `ExternalLoad` (base-frame forces/moments on the disks).
    - `q0`: initial guess (N, 3) or a previous `StaticsSolution` (warm start; under
      displacements its tensions start the tensions too); default straight (with the
      pre-tension).
    - `solver`: the solver settings, a `StaticsSolver` (tolerances, step limits, the load-
      continuation fallback used when the quasi-Newton solve fails, the plausibility check);
      default `StaticsSolver()`.
    - `throw`: raise `NonConvergenceError` (with its status, residual and steps) if not
      converged; False returns the solution to read `status` from (use it under `vmap`: a
      member with non-finite or negative input then gets status 3 instead of failing the
      whole batch).

    **Returns:** a `StaticsSolution` (with `tensions`, and under displacements `slack`, `gap`
    and `elongation`).
    """
    inputs = as_inputs(inputs, "solve_statics")
    options = (friction_bound, friction_iterations, load, q0, solver, throw)
    if isinstance(inputs, Displacements):
        return solve_displaced(robot, inputs.values, inputs.pretension, *options)
    return solve_tensioned(robot, inputs.values, *options)
