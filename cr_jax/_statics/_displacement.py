"""`solve_statics` under `Displacements`: the static equilibrium for given base displacements of the
cables (position-controlled motors), with extensible tendons and slack cables; the equations
are in `_stretch.py`.

The unknowns x = (q (3N,), T (C,)) are solved together by `joint_quasi_newton`
(`_joint_newton.py`: Broyden's method on the smooth part of the residual, the
complementarity exact at every step, Levenberg–Marquardt after a failed line search). When
the quasi-Newton solve fails (and `StaticsSolver.continuation`), `displacement_continuation`
follows the displacements from 0 to their full value instead (many cables pulled in at once
load the robot like a column).

Derivatives come from the implicit function theorem on F(x*, θ) = 0 (`implicit_root`), with θ
the robot (tendon compliance included), the displacements, the pre-tension, the friction
factors and the load: jacfwd/jacrev/grad/vmap all work through the solve.
"""

from __future__ import annotations

import warnings
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from .._model import (
    Robot,
    check_robot,
    forward_kinematics,
    friction_sign,
    lu_factor,
    lu_solve,
)
from .._validation import (
    any_tracer,
    as_float64,
    check_configuration,
    check_displacements,
    check_friction_iterations,
    check_tensions,
)
from ._broyden import MAX_RESTARTS
from ._joint_newton import joint_quasi_newton, tension_model
from ._options import StaticsSolver, resolve_solver
from ._plausibility import flag_implausible
from ._solution import (
    CONTINUATION_FAILED,
    CONVERGED,
    INVALID_INPUT,
    STEP_LIMIT,
    StaticsSolution,
    check_converged,
)
from ._solve import CONTINUATION, QUASI_NEWTON, solve_with_fallback
from ._stretch import GAP_STIFFNESS, displacement_equations, joint_residual

#: Steps of the quasi-Newton solve before the continuation fallback takes over.
FIRST_PHASE_STEPS = 50
#: Failed line searches of the quasi-Newton solve before the continuation fallback takes over
#: (each rebuilds the exact Jacobian, which a whole batch pays for).
FIRST_PHASE_RESTARTS = 3
#: Quasi-Newton steps one stage of the continuation fallback may take.
STAGE_STEPS = 30
#: The first step of the displacement fraction in the continuation, and the smallest.
FIRST_LOAD_STEP, MIN_LOAD_STEP = 0.25, 2.0**-10


@partial(jax.custom_jvp, nondiff_argnums=(2,))
def implicit_root(x_star, params, iterations):
    """Identity on the joint solution x* (3N + C,), with dx* = −J⁻¹ ∂F/∂θ dθ attached."""
    return x_star


@implicit_root.defjvp
def _implicit_root_jvp(iterations, primals, tangents):
    # The exact Jacobian (3N + C tangents): the complementarity rows change quickly near a
    # slack/taut switch, where a forward-difference Jacobian would lose digits.
    x_star, params = primals
    _, dparams = tangents
    jac = jax.jacfwd(lambda x: joint_residual(x, params, iterations))(x_star)
    _, rhs = jax.jvp(lambda p: joint_residual(x_star, p, iterations), (params,), (dparams,))
    factor = lu_factor(jax.lax.stop_gradient(jac))
    return x_star, -lu_solve(factor, rhs)


def displacement_program(robot, displacements, pretension, s, load, q0, t0, iterations,
                         solver, phases):
    """The traceable solve (what `solve_displacement_compiled` compiles); the arguments as
    `displacement_arguments` returns them, `phases` as in `solve_program` (QUASI_NEWTON here
    means `joint_quasi_newton`, CONTINUATION its fallback `displacement_continuation`)."""
    # Invalid input gets here only traced with `throw=False` (a member of a vmapped batch): it
    # is not solved (status INVALID_INPUT) and computes with zero input, so no NaN spreads.
    invalid = ~(jnp.all(jnp.isfinite(displacements)) & jnp.all(jnp.isfinite(pretension))
                & jnp.all(pretension >= 0))
    displacements = jnp.where(invalid, 0.0, displacements)
    pretension = jnp.where(invalid, 0.0, pretension)
    params = (robot, displacements, pretension, s, load)
    n = robot.n_coordinates
    x0, frozen = jax.lax.stop_gradient((jnp.concatenate([q0.reshape(n), t0]), params))
    if phases == CONTINUATION:
        first = (x0, jnp.inf, 0, jnp.where(invalid, INVALID_INPUT, STEP_LIMIT))
    else:
        # With the fallback to come, a solve that has not converged in `FIRST_PHASE_STEPS`
        # leaves the rest of `max_steps` to it (near a fold the quasi-Newton steps crawl).
        budget = (jnp.minimum(solver.max_steps, FIRST_PHASE_STEPS) if solver.continuation
                  else solver.max_steps)
        restarts = FIRST_PHASE_RESTARTS if solver.continuation else MAX_RESTARTS
        first = joint_quasi_newton(x0, frozen, iterations, solver, invalid, budget,
                                   max_restarts=restarts)[:4]
    x_raw, res, k, status = first
    fraction = jnp.ones(())
    if phases != QUASI_NEWTON:
        x_raw, res, k, status, fraction = _fallback(x0, frozen, iterations, solver, first,
                                                    phases == CONTINUATION)
    x = implicit_root(x_raw, params, iterations)
    q, tensions = x[:n].reshape(robot.n_disks, 3), x[n:]
    _, _, seg, gap, elongation = displacement_equations(q, tensions, params, iterations)
    kin = forward_kinematics(q, robot.segment_length)
    status = flag_implausible(robot, jax.lax.stop_gradient(kin), solver, status)
    # The smoothed complementarity leaves a slack cable μ²/(k g) >= 0; a rounding below 0
    # is cut off so the reported tensions are valid inputs of the tension solve.
    return StaticsSolution(q=q, disk_positions=kin.positions[1:],
                           disk_rotations=kin.rotations[1:], segment_tensions=seg,
                           residual=res, num_steps=k, status=status, load_fraction=fraction,
                           tensions=jnp.maximum(tensions, 0.0),
                           slack=GAP_STIFFNESS * gap > tensions, gap=gap,
                           elongation=elongation)



def _fallback(x_start, params, iterations, solver, first, always):
    # The continuation for a quasi-Newton solve that failed (or, `always`, from the start);
    # never for invalid input. Under `vmap` its loop runs only while some member needs it.
    x, res, k, status = first
    retry = (status != INVALID_INPUT) & (k < solver.max_steps)
    if not always:
        robot = params[0]
        q = x[:robot.n_coordinates].reshape(robot.n_disks, 3)
        status = flag_implausible(robot, forward_kinematics(q, robot.segment_length), solver,
                                   status)
        retry = retry & (status != CONVERGED)
    x_c, res_c, k_c, status_c, fraction = displacement_continuation(
        x_start, params, iterations, solver, retry, solver.max_steps - k)
    pick = lambda new, old: jnp.where(retry, new, old)  # noqa: E731
    return (pick(x_c, x), pick(res_c, res), k + k_c, pick(status_c, status),
            pick(fraction, 1.0))


def displacement_continuation(x_start, params, iterations, solver, active, max_steps):
    """The fallback: the displacements scaled by a fraction α followed from 0 to 1 (gravity,
    load and pre-tension in full), each stage a quasi-Newton solve of at most `STAGE_STEPS`
    steps from the last equilibrium; a stage that converges doubles the step of α, one that
    fails halves it; below `MIN_LOAD_STEP` the path has a fold (status CONTINUATION_FAILED).
    The first stage starts at `x_start` (straight, with the pre-tension).

    **Returns:** `(x, residual (), steps (), status (), fraction ())` as the tension solve's
    load continuation: the last equilibrium found, at displacement fraction `fraction`.
    """
    robot, displacements, pretension, s, load = params
    # One Jacobian model for every stage (at the start: under `vmap` from straight, shared by
    # the batch), and the secant correction carried from each equilibrium to the next stage:
    # a stage costs its steps, however many members of a batch run it.
    model = tension_model(x_start, robot, s, load, iterations)

    def stage(p):
        alpha, x_acc, step, steps, done, gave_up, res, correction = p
        target = jnp.minimum(alpha + step, 1.0)
        scaled = (robot, target * displacements, pretension, s, load)
        x, res_t, k, status, corrected = joint_quasi_newton(
            x_acc, scaled, iterations, solver, ~active,
            jnp.minimum(STAGE_STEPS, max_steps - steps), model=model, correction=correction)
        ok = status == CONVERGED
        return (jnp.where(ok, target, alpha), jnp.where(ok, x, x_acc),
                jnp.where(ok, jnp.minimum(2.0 * step, 1.0 - target), 0.5 * step), steps + k,
                ok & (target >= 1.0), ~ok & (0.5 * step < MIN_LOAD_STEP),
                jnp.where(ok, res_t, res), jnp.where(ok, corrected, correction))

    def going(p):
        _, _, _, steps, done, gave_up, _, _ = p
        return active & ~done & ~gave_up & (steps < max_steps)

    start = (jnp.zeros(()), x_start, jnp.asarray(FIRST_LOAD_STEP), jnp.zeros((), jnp.int32),
             jnp.asarray(False), jnp.asarray(False), jnp.asarray(jnp.inf),
             jnp.zeros_like(model[0]))
    alpha, x, _, steps, done, gave_up, res, _ = jax.lax.while_loop(going, stage, start)
    status = jnp.select([done, gave_up], [CONVERGED, CONTINUATION_FAILED], STEP_LIMIT)
    return x, res, steps, status, alpha


# `iterations` and `phases` are static (see `solve_compiled`).
solve_displacement_compiled = jax.jit(displacement_program, static_argnums=(7, 9))


def displacement_arguments(robot: Robot, displacements, friction, friction_iterations,
                           pretension, q0, throw=True):
    """The checked arguments of a displacement solve.

    **Returns:** `(displacements (C,) m, pretension (C,) N, s (N-1, C), friction_iterations,
    q0 (N, 3), t0 (C,) N)`: the start is straight with the pre-tension unless `q0` is given
    ((N, 3), or a previous solution, whose tensions then start the tensions too). A bad
    argument raises a one-line `ValueError`.
    """
    check_robot(robot)
    displacements = check_displacements(robot, displacements, check_traced=throw)
    pretension = pretension_argument(robot, pretension, throw)
    start = check_configuration(robot, q0)
    if start is None:
        start = jnp.zeros((robot.n_disks, 3))
    return (displacements, pretension, friction_sign(robot, friction),
            check_friction_iterations(friction_iterations), start,
            start_tensions(robot, q0, pretension))


def start_tensions(robot: Robot, q0, pretension) -> jax.Array:
    """The tensions (C,) N a solve starts from: those of `q0` if it is a previous solution
    (it has `tensions`), else the pre-tension."""
    t0 = getattr(q0, "tensions", None)
    t0 = pretension if t0 is None else check_tensions(robot, t0, "q0.tensions",
                                                      check_traced=False)
    return jnp.asarray(t0)


def pretension_argument(robot: Robot, pretension, throw=True):
    """The checked pre-tension (C,) N of a displacement solve: None is 0, a scalar is every
    cable's; finite and >= 0 (a one-line `ValueError`; traced, as `check_tensions`)."""
    if pretension is None:
        return np.zeros(robot.n_cables)
    pretension = as_float64(pretension, "pretension")
    if pretension.ndim == 0:
        pretension = jnp.broadcast_to(pretension, (robot.n_cables,))
    return check_tensions(robot, pretension, "pretension", check_traced=throw)


def solve_displaced(robot: Robot, displacements, pretension, friction_bound,
                    friction_iterations, load, q0, solver: StaticsSolver | None,
                    throw: bool, phases=None) -> StaticsSolution:
    """`solve_statics` under `Displacements` (the arguments as there, `displacements` and
    `pretension` the fields of the input; `phases` as in `solve_with_fallback`)."""
    args = displacement_arguments(robot, displacements, friction_bound, friction_iterations,
                                  pretension, q0, throw)
    displacements, pretension, s, iterations, start, t0 = args
    solver = resolve_solver(solver)

    def compiled(phases, settings, warm):
        q, t = (start, t0) if warm else (jnp.zeros_like(start), pretension)
        return solve_displacement_compiled(robot, displacements, pretension, s, load, q, t,
                                           iterations, settings, phases)

    traced = any_tracer(robot, displacements, pretension, s, load, start, t0, solver)
    sol = solve_with_fallback(compiled, solver, traced, phases)
    if not traced:
        warn_if_overconstrained(robot, sol, "solve_statics")
    return check_converged(sol, sol, "solve_statics") if throw else sol


def warn_if_overconstrained(robot: Robot, sol: StaticsSolution, entry: str) -> None:
    """A one-line warning when displacements over-constrain the robot: every cable taut and
    inextensible at a converged equilibrium (`sol`, batched or not; concrete). Then the
    cable lengths alone fix more than the shape's freedom, the tensions are whatever closes
    the geometry, and other equilibria may solve the same input (the tension solve at the
    tensions found can converge to another shape)."""
    if any_tracer(robot.tendon_compliance, sol.status) or np.any(
            np.asarray(robot.tendon_compliance) != 0):
        return
    taut = np.all(~np.asarray(sol.slack), axis=-1) & (np.asarray(sol.status) == CONVERGED)
    if np.any(taut):
        count = "" if np.ndim(taut) == 0 else f" ({int(np.sum(taut))} of {np.size(taut)} rows)"
        warnings.warn(f"{entry}: every cable is taut and inextensible{count}, so the "
                      "displacements over-constrain the robot and its equilibrium need not be "
                      "unique; give the tendons a finite axial stiffness, "
                      "Robot(tendon_stiffness=E_t A_t) in N", OverconstrainedWarning,
                      stacklevel=3)


class OverconstrainedWarning(UserWarning):
    """Displacement inputs that over-constrain the robot (every cable taut and inextensible):
    the equilibrium found need not be the only one."""
