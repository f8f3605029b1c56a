"""`compile_statics`: the statics of one robot, friction bound and load as a compiled callable of
the tensions, for control loops and optimisers that solve the same robot many times.

`solve_statics` checks its arguments and flattens the robot on every call; here they are
checked once and closed over, so a call costs the check of the tensions, one dispatch of a
compiled program whose only inputs are the tensions (and the start), and the status check.
"""

from __future__ import annotations

import jax

from .._model import ExternalLoad, Robot, check_robot, friction_sign
from .._validation import (
    any_tracer,
    check_configuration,
    check_friction_iterations,
    check_tensions,
)
from ._options import StaticsSolver, resolve_solver
from ._solution import StaticsSolution, check_converged
from ._solve import solve_program, solve_with_fallback


class CompiledStatics:
    """The equilibrium of a fixed robot as a function of its tensions: `compile_statics(...)`
    makes it, `solver(tensions, q0=None)` solves (see `compile_statics`).

    Each phase of the solve (the quasi-Newton solve, its load-continuation fallback, both) is
    compiled the first time it is needed. Under `jit`, `vmap` or a derivative it behaves as
    `solve_statics` does (the fallback inside the traced program).
    """

    def __init__(self, robot: Robot, friction, friction_iterations, load, solver, throw):
        self.robot = check_robot(robot)
        self.friction_factors = friction_sign(robot, friction)
        self.friction_iterations = check_friction_iterations(friction_iterations)
        self.load, self.solver, self.throw = load, solver, throw
        self._programs = {}

    def _program(self, phases, warm):
        key = (phases, warm)
        if key not in self._programs:
            robot, s, load, k = self.robot, self.friction_factors, self.load, \
                self.friction_iterations

            def solve(tensions, q0, settings):
                return solve_program(robot, tensions, s, load, q0 if warm else None, k,
                                        settings, phases)

            self._programs[key] = jax.jit(solve)
        return self._programs[key]

    def __call__(self, tensions, q0=None) -> StaticsSolution:
        """The equilibrium at applied tensions (C,) N, from straight or from `q0` ((N, 3) or a
        previous `StaticsSolution`). Raises `NonConvergenceError` if it failed and the solver
        was made with `throw=True`; a bad argument is a one-line `ValueError`."""
        tensions = check_tensions(self.robot, tensions, check_traced=self.throw)
        q0 = check_configuration(self.robot, q0)

        def compiled(phases, settings, warm):
            return self._program(phases, warm and q0 is not None)(tensions, q0, settings)

        sol = solve_with_fallback(compiled, self.solver, any_tracer(tensions, q0))
        return check_converged(sol, sol, "compile_statics") if self.throw else sol


def compile_statics(
    robot: Robot,
    *,
    friction="loading",
    friction_iterations: int | None = None,
    load: ExternalLoad | None = None,
    solver: StaticsSolver | None = None,
    throw: bool = True,
) -> CompiledStatics:
    """`solve_statics` for one robot, friction bound, load and solver, as a callable of the
    tensions: `solve = cr.compile_statics(robot)`, then `solve(tensions)` (C,) N, optionally
    `solve(tensions, q0)`, returns a `StaticsSolution`. The arguments are those of
    `solve_statics`, checked here once; the robot and load are compiled in as constants (a new
    robot needs a new `compile_statics`).

    A call costs about the compiled solve alone (see `scripts/bench_statics.py`), against ~0.3 ms
    more for `solve_statics`, which checks and flattens its arguments on every call.
    """
    return CompiledStatics(robot, friction, friction_iterations, load,
                           resolve_solver(solver), throw)
