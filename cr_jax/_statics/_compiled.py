"""`compile_statics`: the statics of one robot, friction bound and load as a compiled callable of
the tensions, for control loops and optimisers that solve the same robot many times;
`compile_statics_displacement` the same for displacement-controlled statics.

`solve_statics` checks its arguments and flattens the robot on every call; here they are
checked once and closed over, so a call costs the check of the tensions, one dispatch of a
compiled program whose only inputs are the tensions (and the start), and the status check.
"""

from __future__ import annotations

from typing import final

import jax
import jax.numpy as jnp

from .._model import ExternalLoad, Robot, check_robot, friction_sign
from .._validation import (
    any_tracer,
    check_configuration,
    check_displacements,
    check_friction_iterations,
    check_tensions,
)
from ._displacement import displacement_program, pretension_argument, start_tensions
from ._displacement_solution import DisplacementSolution
from ._options import StaticsSolver, resolve_solver
from ._solution import StaticsSolution, check_converged
from ._solve import solve_program, solve_with_fallback


class _CompiledSolve:
    """The part of a fixed robot's compiled solve that does not depend on its input (abstract;
    `CompiledStatics`, `CompiledDisplacementStatics`): the robot, friction, load and solver
    checked once, and the compiled programs, one per phase of the solve (the quasi-Newton
    solve, its continuation fallback, both) and start, each compiled the first time it is
    needed. Under `jit`, `vmap` or a derivative a call behaves as the uncompiled solve does
    (the fallback inside the traced program)."""

    #: The name a `NonConvergenceError` gives.
    name = ""

    def __init__(self, robot: Robot, friction, friction_iterations, load, solver, throw):
        self.robot = check_robot(robot)
        self.friction_factors = friction_sign(robot, friction)
        self.friction_iterations = check_friction_iterations(friction_iterations)
        self.load, self.solver, self.throw = load, solver, throw
        self._programs = {}

    def _traceable(self, phases, warm):
        """`solve(inputs, start, settings)`: the traceable solve of one phase (`warm`: from
        `start`, else from straight)."""
        raise NotImplementedError

    def _solve(self, inputs, start):
        def compiled(phases, settings, warm):
            key = (phases, warm and start is not None)
            if key not in self._programs:
                self._programs[key] = jax.jit(self._traceable(*key))
            return self._programs[key](inputs, start, settings)

        sol = solve_with_fallback(compiled, self.solver, any_tracer(inputs, start))
        return check_converged(sol, getattr(sol, "statics", sol), self.name) if self.throw \
            else sol


@final
class CompiledStatics(_CompiledSolve):
    """The equilibrium of a fixed robot as a function of its tensions: `compile_statics(...)`
    makes it, `solver(tensions, q0=None)` solves (see `compile_statics`).

    Each phase of the solve (the quasi-Newton solve, its load-continuation fallback, both) is
    compiled the first time it is needed. Under `jit`, `vmap` or a derivative it behaves as
    `solve_statics` does (the fallback inside the traced program).
    """

    name = "compile_statics"

    def _traceable(self, phases, warm):
        robot, s, load, k = self.robot, self.friction_factors, self.load, \
            self.friction_iterations

        def solve(tensions, q0, settings):
            return solve_program(robot, tensions, s, load, q0 if warm else None, k, settings,
                                 phases)

        return solve

    def __call__(self, tensions, q0=None) -> StaticsSolution:
        """The equilibrium at applied tensions (C,) N, from straight or from `q0` ((N, 3) or a
        previous `StaticsSolution`). Raises `NonConvergenceError` if it failed and the solver
        was made with `throw=True`; a bad argument is a one-line `ValueError`."""
        tensions = check_tensions(self.robot, tensions, check_traced=self.throw)
        return self._solve(tensions, check_configuration(self.robot, q0))


@final
class CompiledDisplacementStatics(_CompiledSolve):
    """The displacement-controlled equilibrium of a fixed robot as a function of the base
    displacements: `compile_statics_displacement(...)` makes it, `solver(displacements,
    q0=None)` solves (see `compile_statics_displacement`); phases and tracing as in
    `CompiledStatics`."""

    name = "compile_statics_displacement"

    def __init__(self, robot: Robot, friction, friction_iterations, pretension, load, solver,
                 throw):
        super().__init__(robot, friction, friction_iterations, load, solver, throw)
        self.pretension = pretension_argument(robot, pretension)

    def _traceable(self, phases, warm):
        robot, s, load, k = self.robot, self.friction_factors, self.load, \
            self.friction_iterations
        pretension = self.pretension

        def solve(displacements, start, settings):
            q, t = start if warm else (jnp.zeros((robot.n_disks, 3)), pretension)
            return displacement_program(robot, displacements, pretension, s, load, q, t, k,
                                        settings, phases)

        return solve

    def __call__(self, displacements, q0=None) -> DisplacementSolution:
        """The equilibrium at base displacements (C,) m, from straight with the pre-tension or
        from `q0` ((N, 3), or a previous `DisplacementSolution`, whose tensions start the
        tensions too). Raises `NonConvergenceError` if it failed and the solver was made with
        `throw=True`; a bad argument is a one-line `ValueError`."""
        displacements = check_displacements(self.robot, displacements,
                                            check_traced=self.throw)
        q = check_configuration(self.robot, q0)
        start = None if q is None else (q, start_tensions(self.robot, q0, self.pretension))
        return self._solve(displacements, start)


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


def compile_statics_displacement(
    robot: Robot,
    *,
    friction="loading",
    friction_iterations: int | None = None,
    pretension=None,
    load: ExternalLoad | None = None,
    solver: StaticsSolver | None = None,
    throw: bool = True,
) -> CompiledDisplacementStatics:
    """`solve_statics_displacement` for one robot, friction bound, pre-tension, load and
    solver, as a callable of the base displacements: `solve =
    cr.compile_statics_displacement(robot)`, then `solve(displacements)` (C,) m, optionally
    `solve(displacements, q0)`, returns a `DisplacementSolution`. The arguments are those of
    `solve_statics_displacement`, checked here once; the robot, pre-tension and load are
    compiled in as constants. It composes with `jit`, `vmap` and `jacfwd` (use
    `throw=False` under `vmap`)."""
    return CompiledDisplacementStatics(robot, friction, friction_iterations, pretension, load,
                                       resolve_solver(solver), throw)
