"""`compile_statics`: the statics of one robot, friction bound and load as a compiled callable of
its inputs (`Tensions` or `Displacements`), for control loops and optimisers that solve the same
robot many times.

`solve_statics` checks its arguments and flattens the robot on every call; here they are
checked once and closed over, so a call costs the check of the inputs, one dispatch of a
compiled program whose only arguments are the inputs (and the start), and the status check.
"""

from __future__ import annotations

from typing import final

import jax
import jax.numpy as jnp

from .._inputs import Displacements, as_inputs
from .._model import ExternalLoad, Robot, check_robot, friction_sign
from .._validation import (
    any_tracer,
    check_configuration,
    check_displacements,
    check_friction_iterations,
    check_tensions,
)
from ._displacement import (
    displacement_program,
    pretension_argument,
    start_tensions,
    warn_if_overconstrained,
)
from ._options import StaticsSolver, resolve_solver
from ._solution import StaticsSolution, check_converged
from ._solve import solve_program, solve_with_fallback

NAME = "compile_statics"


@final
class CompiledStatics:
    """The equilibrium of a fixed robot as a function of its inputs: `compile_statics(...)`
    makes it, `solve(inputs, q0=None)` solves (see `compile_statics`).

    Each program (per input kind, phase of the solve: the quasi-Newton solve, its fallback,
    both; and start) is compiled the first time it is needed. Under `jit`, `vmap` or a
    derivative it behaves as `solve_statics` does (the fallback inside the traced program).
    """

    def __init__(self, robot: Robot, friction_bound, friction_iterations, load, solver, throw):
        self.robot = check_robot(robot)
        self.friction_factors = friction_sign(robot, friction_bound)
        self.friction_iterations = check_friction_iterations(friction_iterations)
        self.load, self.solver, self.throw = load, solver, throw
        self._programs = {}

    def _traceable(self, displaced: bool, phases, warm: bool):
        """`solve(values, pretension, start, settings)`: the traceable solve of one input kind
        and phase (`warm`: from `start`, else from straight)."""
        robot, s, load, k = self.robot, self.friction_factors, self.load, \
            self.friction_iterations

        def tensioned(tensions, _, q0, settings):
            return solve_program(robot, tensions, s, load, q0 if warm else None, k, settings,
                                 phases)

        def displaced_solve(displacements, pretension, start, settings):
            q, t = start if warm else (jnp.zeros((robot.n_disks, 3)), pretension)
            return displacement_program(robot, displacements, pretension, s, load, q, t, k,
                                        settings, phases)

        return displaced_solve if displaced else tensioned

    def __call__(self, inputs, q0=None) -> StaticsSolution:
        """The equilibrium under `inputs` (`Tensions` (C,) N, a plain array of tensions, or
        `Displacements` (C,) m with their pre-tension), from straight or from `q0` ((N, 3) or
        a previous `StaticsSolution`, whose tensions then start a displacement solve's
        tensions). Raises `NonConvergenceError` if it failed and the solver was made with
        `throw=True`; a bad argument is a one-line `ValueError`."""
        inputs = as_inputs(inputs, NAME)
        robot, throw = self.robot, self.throw
        q = check_configuration(robot, q0)
        if isinstance(inputs, Displacements):
            values = check_displacements(robot, inputs.values, check_traced=throw)
            pretension = pretension_argument(robot, inputs.pretension, throw)
            start = None if q is None else (q, start_tensions(robot, q0, pretension))
        else:
            values = check_tensions(robot, inputs.values, check_traced=throw)
            pretension, start = None, q
        displaced = isinstance(inputs, Displacements)

        def compiled(phases, settings, warm):
            key = (displaced, phases, warm and start is not None)
            if key not in self._programs:
                self._programs[key] = jax.jit(self._traceable(*key))
            return self._programs[key](values, pretension, start, settings)

        traced = any_tracer(values, pretension, start)
        sol = solve_with_fallback(compiled, self.solver, traced)
        if displaced and not traced:
            warn_if_overconstrained(robot, sol, NAME)
        return check_converged(sol, sol, NAME) if throw else sol


def compile_statics(
    robot: Robot,
    *,
    friction_bound="loading",
    friction_iterations: int | None = None,
    load: ExternalLoad | None = None,
    solver: StaticsSolver | None = None,
    throw: bool = True,
) -> CompiledStatics:
    """`solve_statics` for one robot, friction bound, load and solver, as a callable of the
    inputs: `solve = cr.compile_statics(robot)`, then `solve(cr.Tensions(t))` (C,) N or
    `solve(cr.Displacements(d, pretension=p))` (C,) m, optionally `solve(inputs, q0)`,
    returns a `StaticsSolution`. The arguments are those of `solve_statics`, checked here
    once; the robot and load are compiled in as constants (a new robot needs a new
    `compile_statics`); the inputs, the pre-tension and the start are the programs' arguments
    (new values do not recompile). It composes with `jit`, `vmap` and `jacfwd` (use
    `throw=False` under `vmap`). What a call costs against `solve_statics` is measured by
    `scripts/bench_statics.py`.
    """
    return CompiledStatics(robot, friction_bound, friction_iterations, load,
                           resolve_solver(solver), throw)
