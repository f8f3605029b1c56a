"""`solve_statics`: the static equilibrium Q(q) = 0 (paper eqs. 50-51) for given cable tensions,
by the quasi-Newton solve of `_broyden.py`, with the implicit derivatives of `_implicit.py`.

`statics_arguments` is the one check of the arguments every statics entry point shares (the
sweeps, continuation and the Jacobians in `_workflows` call it too, through `solve_statics` or
directly).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model import (
    Robot,
    cable_state,
    check_robot,
    forward_kinematics,
    friction_sign,
)
from .._validation import (
    any_tracer,
    check_configuration,
    check_friction_iterations,
    check_tensions,
)
from ._broyden import quasi_newton
from ._implicit import implicit_solution
from ._load_path import path_solve
from ._options import StaticsSolver, resolve_solver
from ._plausibility import flag_implausible
from ._solution import (
    IMPLAUSIBLE_SHAPE,
    NON_FINITE,
    RESTART_LIMIT,
    STEP_LIMIT,
    StaticsSolution,
    check_converged,
)


def statics_arguments(robot: Robot, tensions, friction, friction_iterations, q0, throw=True):
    """The checked arguments of a statics solve, in the form the compiled solve takes.

    **Arguments:** `tensions` (C,) N; `friction`: the friction bound ("loading" | "unloading" |
    "none", a factor s in [-1, 1] or an (N-1, C) array of them); `friction_iterations`: None or
    an int >= 1; `q0`: None, (N, 3) or anything with a `.q`; `throw`: traced tensions that are
    not finite or negative raise a runtime error (True) or are left to the solve, which reports
    status `INVALID_INPUT` for them (False).

    **Returns:** `(tensions (C,), s (N-1, C), friction_iterations, q0 (N, 3) or None)`; a bad
    argument (a non-physical `robot` too, `check_robot`) raises a one-line `ValueError`.
    """
    check_robot(robot)
    return (check_tensions(robot, tensions, check_traced=throw), friction_sign(robot, friction),
            check_friction_iterations(friction_iterations), check_configuration(robot, q0))


#: The phases of a solve (a static argument of the compiled solve): the quasi-Newton solve
#: alone, the load continuation alone, or the first with the second as its fallback.
QUASI_NEWTON, CONTINUATION, BOTH = "quasi-newton", "continuation", "both"


def solve_program(robot, tensions, s, load, q0, iterations, solver, phases):
    """The traceable solve (what `solve_compiled` compiles); `phases` is one of QUASI_NEWTON,
    CONTINUATION and BOTH. The arguments as `statics_arguments` returns them."""
    # Tensions that are not finite or negative get here only traced with `throw=False` (e.g. one
    # row of a vmapped batch): that member is not solved (status INVALID_INPUT) and computes
    # with zero tensions, so no NaN reaches the other members or any derivative.
    given = tensions
    invalid = ~jnp.all(jnp.isfinite(tensions) & (tensions >= 0))
    tensions = jnp.where(invalid, 0.0, tensions)
    params = (robot, tensions, s, load)
    straight = q0 is None
    if straight:
        q0 = jnp.zeros((robot.n_disks, 3))
    frozen = jax.lax.stop_gradient((q0, params))
    if phases == QUASI_NEWTON:
        q_raw, res, k, status = quasi_newton(*frozen, iterations, solver, straight, invalid)
        fraction = jnp.ones(())
    else:
        q_raw, res, k, status, fraction = path_solve(*frozen, iterations, solver, straight,
                                                     invalid, phases == CONTINUATION)
    q = implicit_solution(q_raw, params, iterations)
    kin = forward_kinematics(q, robot.segment_length)
    if phases == QUASI_NEWTON:  # (the path solve has checked its shapes)
        status = flag_implausible(robot, jax.lax.stop_gradient(kin), solver, status)
    _, _, seg = cable_state(robot, kin, tensions, s, iterations)
    return StaticsSolution(
        q=q,
        disk_positions=kin.positions[1:],
        disk_rotations=kin.rotations[1:],
        segment_tensions=seg,
        residual=res,
        num_steps=k,
        status=status,
        load_fraction=fraction,
        tensions=given,
    )



# Every argument is a pytree of arrays (the robot's routing and `solver.continuation` are
# static fields, part of the tree structure) but `iterations` and `phases`; the settings in
# `solver` are numpy scalars (see `StaticsSolver`): traced, not static, so changing them does
# not recompile. `jax.jit`, not `eqx.filter_jit`: it dispatches a call with less Python work
# (scripts/bench_statics.py measures a call).
solve_compiled = jax.jit(solve_program, static_argnums=(5, 7))

#: Statuses after which an eager solve runs the load continuation (`StaticsSolver.continuation`).
RETRY_STATUSES = (STEP_LIMIT, NON_FINITE, RESTART_LIMIT, IMPLAUSIBLE_SHAPE)


def solve_with_fallback(compiled, solver: StaticsSolver, traced: bool, phases=None):
    """A solve with the fallback `solver` asks for. `compiled(phases, solver, warm)` runs the
    compiled solve (`warm`: from the caller's start, else from straight). Traced (under `jit`,
    `vmap` or a derivative), the continuation is part of the compiled program. Eagerly it is
    compiled and run only for a solve that needs it, so that a first solve compiles no path it
    does not use (the continuation is a large part of the compile time).

    `phases` (QUASI_NEWTON or CONTINUATION) runs that phase alone, as the eager solve runs it,
    also traced: a batch whose members run the quasi-Newton solve together and the
    continuation only for those that need it (`sweep_statics`)."""
    if phases is not None:
        return compiled(phases, solver, phases != CONTINUATION)
    if not solver.continuation:
        return compiled(QUASI_NEWTON, solver, True)
    if traced:
        return compiled(BOTH, solver, True)
    sol = compiled(QUASI_NEWTON, solver, True)
    left = int(solver.max_steps) - int(sol.num_steps)
    if int(sol.status) not in RETRY_STATUSES or left < 1:
        return sol
    rest = eqx.tree_at(lambda r: r.max_steps, solver, np.int32(left))
    retry = compiled(CONTINUATION, rest, False)
    return eqx.tree_at(lambda r: r.num_steps, retry, retry.num_steps + sol.num_steps)


def solve_tensioned(robot: Robot, tensions, friction_bound, friction_iterations, load, q0,
                    solver: StaticsSolver | None, throw: bool, phases=None) -> StaticsSolution:
    """`solve_statics` under `Tensions` (the arguments as there, `tensions` their values;
    `phases` as in `solve_with_fallback`)."""
    tensions, s, iterations, q0 = statics_arguments(robot, tensions, friction_bound,
                                                    friction_iterations, q0, throw)
    solver = resolve_solver(solver)

    def compiled(phases, settings, warm):
        return solve_compiled(robot, tensions, s, load, q0 if warm else None, iterations,
                              settings, phases)

    traced = any_tracer(robot, tensions, s, load, q0, solver)
    sol = solve_with_fallback(compiled, solver, traced, phases)
    return check_converged(sol, sol, "solve_statics") if throw else sol
