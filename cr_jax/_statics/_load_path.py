"""The statics solve with its fallback, in one loop: the quasi-Newton solve of `_broyden.py` at
the full load first, and, where it fails, load continuation from the straight robot, each stage
a quasi-Newton solve of the same kind.

The applied loads (cable tensions, gravity and the external load) are scaled by a load
fraction α ∈ [0, 1] (`Problem.residual`); at α = 0 the straight robot is the exact
equilibrium. The first stage is the plain solve (α = 1 from the caller's start). If it fails
(a restart limit or a non-finite residual), or converges to a shape no robot can take
(`_plausibility.py`: quasi-Newton steps can jump to a distant, folded solution), the path
α: 0 → 1 is followed from straight with adaptive steps: α = 1/2 first, a stage that converges
doubles the step, one that fails (more than `STAGE_STEPS` steps or `STAGE_RESTARTS` failed
line searches) halves it and starts again from the last equilibrium. Each stage starts at the
secant predictor through the last two equilibria and relinearises there (n + 1 residuals). A
step below `MIN_LOAD_STEP` means the path has a fold (the Jacobian turns singular: beyond it
no equilibrium is connected to the straight robot) or the corrections keep failing; the solve
then reports the load fraction it reached. So does a path that reaches a shape no robot can
take: what lies beyond it is not physical.

One loop with one residual path serves both phases, so a traced solve (a sweep, a derivative,
a compiled solver) compiles the fallback at little extra cost, and a batch whose members all
converge in the first stage makes one trip of the outer loop.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .._model import forward_kinematics
from ._broyden import Iterate, Problem, first_iterate, iterate_until_done
from ._options import StaticsSolver
from ._plausibility import implausible_shape
from ._solution import CONTINUATION_FAILED, CONVERGED, IMPLAUSIBLE_SHAPE, INVALID_INPUT, STEP_LIMIT

#: The first load-fraction step of the continuation, and the smallest before it gives up.
FIRST_LOAD_STEP, MIN_LOAD_STEP = 0.5, 2.0**-10
#: Quasi-Newton steps, and failed line searches, one stage of the continuation may take before
#: its load step is halved.
STAGE_STEPS, STAGE_RESTARTS = 30, 3


class _Path(NamedTuple):
    """The outer loop's state: the current stage's solve `it` (at load fraction `it.alpha`);
    `on_path` (False during the first stage, the plain solve); the last equilibrium `q_acc` at
    fraction `alpha_acc`, with max |Q| of the full load there `res_acc`; the secant `slope`
    (dq/dα) through the last two equilibria; the load `step`; `done` with its `status`."""

    it: Iterate
    on_path: jax.Array
    q_acc: jax.Array
    alpha_acc: jax.Array
    res_acc: jax.Array
    slope: jax.Array
    step: jax.Array
    done: jax.Array
    status: jax.Array


def _stage(p: _Path, q, alpha, max_steps) -> Iterate:
    # A continuation stage towards `alpha` from the predictor q.
    return p.it.restart(q, alpha, jnp.minimum(p.it.steps + STAGE_STEPS, max_steps),
                        STAGE_RESTARTS)


def _enter_path(p: _Path, max_steps) -> _Path:
    # From straight (the equilibrium of α = 0), aiming at α = FIRST_LOAD_STEP.
    zero = jnp.zeros_like(p.q_acc)
    p = p._replace(on_path=jnp.asarray(True), q_acc=zero, alpha_acc=jnp.zeros(()),
                   slope=zero, step=jnp.asarray(FIRST_LOAD_STEP))
    return p._replace(it=_stage(p, zero, FIRST_LOAD_STEP, max_steps))


def _straight_residual(p: _Path):
    # `res_acc`, known from the start of the current stage while the last equilibrium is the
    # straight robot (every stage from there starts at it).
    unknown = (p.alpha_acc == 0) & ~jnp.isfinite(p.res_acc)
    return jnp.where(unknown, p.it.res_first, p.res_acc)


def _next_stage(problem: Problem, p: _Path, max_steps) -> _Path:
    """What follows a stage: done, the next stage along the path, the same stage with half the
    step, or (after the first stage) the path from straight."""
    it = p.it
    kin = forward_kinematics(it.q.reshape(problem.shape), problem.params[0].segment_length)
    implausible = implausible_shape(problem.params[0], kin, problem.solver.min_hole_gap)
    budget = it.steps < max_steps
    solved = it.ok & ~implausible
    # The first stage: done if it found a plausible equilibrium, else onto the path (if it
    # has steps left; without, the loop ends with its status).
    first = ~p.on_path
    enter = first & ~solved & budget
    # A stage of the path: an equilibrium on it that no robot can take ends the path there.
    folded = p.on_path & it.ok & implausible
    accepted = p.on_path & solved
    halve = p.on_path & ~it.ok & budget
    # Accepted: double the load step, predict along the secant.
    slope = (it.q - p.q_acc) / jnp.maximum(it.alpha - p.alpha_acc, 1e-300)
    up = jnp.minimum(2.0 * p.step, 1.0 - it.alpha)
    res = problem.full_residual(it.r, it.loads, it.alpha)
    on_accept = p._replace(q_acc=it.q, alpha_acc=it.alpha, res_acc=res, slope=slope, step=up)
    on_accept = on_accept._replace(it=_stage(on_accept, it.q + slope * up,
                                             jnp.minimum(it.alpha + up, 1.0), max_steps))
    # Failed: halve the load step and start again from the last equilibrium (its residual is
    # known from this stage's start if that equilibrium is the straight robot).
    down = 0.5 * p.step
    on_halve = p._replace(step=down, res_acc=_straight_residual(p))
    on_halve = on_halve._replace(it=_stage(on_halve, p.q_acc + p.slope * down,
                                           p.alpha_acc + down, max_steps))
    gave_up = halve & (down < MIN_LOAD_STEP)
    pick = jnp.select([enter, accepted & (it.alpha < 1.0), halve & ~gave_up],
                      [0, 1, 2], 3)
    nxt = jax.tree_util.tree_map(
        lambda a, b, c, d: jnp.select([pick == 0, pick == 1, pick == 2], [a, b, c], d),
        _enter_path(p, max_steps), on_accept, on_halve, p)
    done = (first & solved) | folded | (accepted & (it.alpha >= 1.0)) | gave_up
    status = jnp.select([solved, folded, gave_up], [CONVERGED, IMPLAUSIBLE_SHAPE,
                                                    CONTINUATION_FAILED], p.status)
    return nxt._replace(done=done, status=jnp.where(done, status, p.status),
                        res_acc=jnp.where(gave_up, on_halve.res_acc, nxt.res_acc))


def path_solve(q0, params, iterations, solver: StaticsSolver, straight_start: bool, skip,
               start_on_path: bool = False):
    """Solve Q(q) = 0 from q0 (N, 3) by the quasi-Newton solve with the load continuation as
    its fallback (see the module docstring), in at most `solver.max_steps` steps in all.
    `skip` (a traced bool) takes no step and reports `INVALID_INPUT`; `start_on_path` (static)
    skips the first stage (an eager solve whose first stage ran on its own and failed).

    **Returns:** `(q (N, 3), residual (), steps (), status (), fraction ())`: `CONVERGED`
    with the equilibrium at the full load; `IMPLAUSIBLE_SHAPE` with the first equilibrium on
    the path that fails `implausible_shape` (at load fraction `fraction`, possibly 1);
    `CONTINUATION_FAILED` (the load step fell below `MIN_LOAD_STEP`) or `STEP_LIMIT` with the
    last equilibrium found, at `fraction` < 1; a first stage that ran out of steps reports as
    the quasi-Newton solve does. `residual` is max |Q| of the full load at `q`, N m per radian.
    """
    problem = Problem(params, iterations, solver, q0.shape)
    max_steps = solver.max_steps
    flat = q0.reshape(-1)
    it = first_iterate(problem, flat, straight_start, max_steps)
    zero = jnp.zeros_like(flat)
    p = _Path(it=it, on_path=jnp.asarray(False), q_acc=zero, alpha_acc=jnp.zeros(()),
              res_acc=jnp.asarray(jnp.inf), slope=zero, step=jnp.asarray(FIRST_LOAD_STEP),
              done=jnp.asarray(False), status=jnp.asarray(STEP_LIMIT))
    if start_on_path:  # (the first stage's linearisation is then unused, and not computed)
        p = _enter_path(p._replace(it=it._replace(inv=jnp.zeros_like(it.inv))), max_steps)

    def going(p):
        return ~p.done & (p.it.steps < max_steps) & ~skip

    def trip(p):
        p = p._replace(it=iterate_until_done(problem, p.it, skip | p.done))
        return _next_stage(problem, p, max_steps)

    p = jax.lax.while_loop(going, trip, p)
    it = p.it
    # The result: the stage's point if it ended the solve (or the first stage ran out of
    # steps), else the last equilibrium on the path.
    own = ~p.on_path | (p.done & (p.status != CONTINUATION_FAILED))
    q = jnp.where(own, it.q, p.q_acc)
    res = jnp.where(own, problem.full_residual(it.r, it.loads, it.alpha), _straight_residual(p))
    fraction = jnp.where(own, it.alpha, p.alpha_acc)
    # Not done: the steps ran out (a first stage that converged to an implausible shape had
    # none left for the path).
    first = jnp.where(it.ok, IMPLAUSIBLE_SHAPE, it.status())
    status = jnp.where(p.done, p.status, jnp.where(p.on_path, STEP_LIMIT, first))
    status = jnp.where(skip, INVALID_INPUT, status)
    return (jnp.where(skip, q0.reshape(-1), q).reshape(q0.shape), jnp.where(skip, jnp.inf, res),
            it.steps, status, jnp.where(skip, 1.0, fraction))
