"""The globalised quasi-Newton solve of Q(q) = 0 (paper eqs. 50-51; the paper uses MATLAB's
fsolve).

Broyden's method starts from the Jacobian at the initial pose (at the straight pose it is affine
in the tensions, so a batch shares it), takes steps of at most `max_step` rad of bend or twist
per subsegment with an Armijo backtracking line search on ½‖Q‖² (Q scaled to N m per radian),
and re-linearises whenever the line search fails. A step costs one O(N) residual evaluation
instead of a dense Jacobian, which is what makes batched sweeps fast. Nothing here is
differentiated: `_implicit.py` attaches the derivatives of the equilibrium.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .._model import inverse
from ._options import StaticsSolver
from ._residual import angle_scale, forward_difference_jacobian, statics_residual
from ._solution import (
    CONVERGED,
    INVALID_INPUT,
    NON_FINITE,
    RESTART_LIMIT,
    STEP_LIMIT,
)

#: Failed line searches (each rebuilds the Jacobian) after which the solve gives up.
MAX_RESTARTS = 10


@functools.cache
def straight_jacobian_fn(iterations, n_disks):
    """∂Q/∂q at q = 0 (n, n) by forward differences, for fixed `iterations` and steps h.

    Unbatched, it differentiates at the given tensions (25 residuals). Under `vmap` over the
    tensions alone it uses that, for a fixed pose, Q is linear in the applied tensions (the capstan
    factors multiply them): J(T) = J(0) + Σ_j T_j [J(e_j) - J(0)], whose C + 1 pieces do not depend
    on T and are computed once for the whole batch. It seeds Broyden's method, so forward
    differences are accurate enough (and keep the compiled graph small).
    """
    shape = (n_disks, 3)

    def at(robot, tensions, s, load, h):
        q0 = jnp.zeros(3 * n_disks)  # created per trace: a cached array would leak tracers

        def residual(q):
            params = (robot, tensions, s, load)
            return statics_residual(q.reshape(shape), params, iterations).reshape(-1)

        return forward_difference_jacobian(residual, q0, residual(q0), h)

    @jax.custom_batching.custom_vmap
    def jacobian(robot, tensions, s, load, h):
        return at(robot, tensions, s, load, h)

    @jacobian.def_vmap
    def _batched(axis_size, in_batched, robot, tensions, s, load, h):
        robot_b, tensions_b, s_b, load_b, h_b = in_batched
        others = jax.tree_util.tree_leaves((robot_b, s_b, load_b, h_b))
        if tensions_b and not any(others):
            unit = jnp.concatenate([jnp.zeros((1, robot.n_cables)), jnp.eye(robot.n_cables)])
            jacs = jax.vmap(lambda t: at(robot, t, s, load, h))(unit)
            out = jacs[0] + jnp.sum(tensions[:, :, None, None] * (jacs[1:] - jacs[0]), axis=1)
            return out, True
        # General case: batch the plain computation over whatever is batched.
        axes = jax.tree_util.tree_map(lambda b: 0 if b else None, tuple(in_batched))
        return jax.vmap(at, in_axes=axes)(robot, tensions, s, load, h), True

    return jacobian


def straight_jacobian(params, iterations, h):
    """∂Q/∂q (n, n) at the straight pose, by `straight_jacobian_fn` (shared under `vmap`)."""
    robot, tensions, s, load = params
    return straight_jacobian_fn(iterations, robot.n_disks)(robot, tensions, s, load, h)


def matvec(m, v):
    # Written as multiply-and-sum: fused by XLA:CPU, unlike a batched tiny `dot`.
    return jnp.sum(m * v[None, :], axis=-1)


def line_search(residual, measure, q, r, dq, skip=False):
    """Armijo backtracking on the merit ½‖Q‖² along dq: α = 1, 1/2, 1/4, ... (at most 9 tries);
    `skip` (a traced bool) tries nothing (under `vmap`, a member that takes no step then does
    not keep the batch's loop going).

    **Returns:** `(alpha, r_new, good)`: the last step length tried, the residual there and
    whether it decreased the merit enough (True if skipped).
    """
    _, _, merit = measure(q, r)

    def ls_cond(ls):
        _, _, tries, good = ls
        return (~good) & (tries < 9)

    def ls_body(ls):
        # Do-while form: one residual evaluation in the graph.
        alpha, _, tries, _ = ls
        alpha = jnp.where(tries == 0, 1.0, 0.5 * alpha)
        r_t = residual(q + alpha * dq)
        _, _, merit_t = measure(q + alpha * dq, r_t)
        good = jnp.isfinite(merit_t) & (merit_t <= (1.0 - 2e-4 * alpha) * merit)
        return alpha, r_t, tries + 1, good

    alpha, r_new, _, good = jax.lax.while_loop(ls_cond, ls_body, (1.0, r, 0, skip))
    return alpha, r_new, good


def broyden_update(inv, ds, dr):
    """Broyden's "good" update of the inverse Jacobian H after a step ds that changed the
    residual by dr (Sherman–Morrison); H is kept when the update is numerically unusable."""
    inv_dr = matvec(inv, dr)
    denom = jnp.sum(ds * inv_dr)
    usable = jnp.abs(denom) > 1e-14 * jnp.sqrt(jnp.sum(ds * ds) * jnp.sum(inv_dr * inv_dr))
    ds_inv = jnp.sum(ds[:, None] * inv, axis=0)  # dsᵀ H
    update = (ds - inv_dr)[:, None] * ds_inv[None, :] / jnp.where(usable, denom, 1.0)
    return jnp.where(usable, inv + update, inv)


class Problem:
    """The scaled problem of one solve: Q at load fraction α, its stopping test and its
    forward-difference Jacobian, on flat coordinates (n,).

    Every load term of Q (cable tensions, gravity, the external load) is linear in its
    magnitude (the capstan factors multiply the tensions), so with the loads scaled by α

        Q_α(q) = Q(q) − (1 − α) L(q),   L(q) = Q(q) + K q  (the load part),

    which is Q itself, bit for bit, at α = 1, and −K q (straight is the equilibrium) at α = 0.
    """

    def __init__(self, params, iterations, solver: StaticsSolver, shape):
        self.params, self.iterations, self.solver, self.shape = params, iterations, solver, shape
        robot = params[0]
        self.n = n = robot.n_coordinates
        self.scale = (1.0 / angle_scale(robot)).reshape(n)  # Q per coordinate -> N m per radian
        self.stiff = robot.stiffness.reshape(n)
        self.h = 1e-7 / self.scale  # finite-difference steps: 1e-7 rad of bend or twist

    def residual(self, q, alpha):
        """`(Q_α(q), L(q))`, each (n,), N m per unit of each coordinate."""
        full = statics_residual(q.reshape(self.shape), self.params, self.iterations)
        full = full.reshape(self.n)
        loads = full + self.stiff * q
        return full - (1.0 - alpha) * loads, loads

    def full_residual(self, r, loads, alpha):
        """max |Q| at the full load (N m per radian) from Q_α and L at the same point."""
        return jnp.max(jnp.abs((r + (1.0 - alpha) * loads) * self.scale))

    def measure(self, q, evaluated):
        """`(max |Q_α| N m per radian, converged, merit ½‖Q_α‖²)` of `evaluated = (Q_α, L)`."""
        rs = evaluated[0] * self.scale
        res = jnp.max(jnp.abs(rs))
        ref = jnp.max(jnp.abs(self.stiff * q * self.scale))
        solver = self.solver
        return res, res <= solver.atol + solver.rtol * ref, 0.5 * jnp.sum(rs * rs)

    def safe_inverse(self, jac):
        """J⁻¹; a singular J (exact bifurcation points) falls back to the elastic part, −K⁻¹."""
        inv = inverse(jax.lax.stop_gradient(jac))
        return jnp.where(jnp.all(jnp.isfinite(inv)), inv, -jnp.diag(1.0 / self.stiff))

    def linearise(self, q, alpha):
        """`(Q_α, L, J⁻¹)` at q: n + 1 residuals in one vectorised evaluation (forward
        differences, accurate to ~1e-7: plenty for a quasi-Newton method)."""
        steps = jnp.concatenate([jnp.zeros((1, self.n)), jnp.diag(self.h)])
        r, loads = jax.vmap(lambda e: self.residual(q + e, alpha))(steps)
        jac = ((r[1:] - r[0]) / self.h[:, None]).T
        return r[0], loads[0], self.safe_inverse(jac)


class Iterate(NamedTuple):
    """The state of one quasi-Newton solve of Q_α = 0 (flat coordinates, (n,)): the point `q`
    with `r` = Q_α and `loads` = L there, the inverse Jacobian `inv` (n, n); `steps` taken in
    all; `ok` (converged); `relinearise` (rebuild `inv`, and `r` and `loads`, at `q` before
    the next step); failed line searches `restarts` of at most `max_restarts`; the step count
    `limit` at which this solve stops; `alpha`, the load fraction; `first_steps`, the step count
    at which this solve began, and `res_first`, max |Q| of the full load where it was first
    relinearised (the continuation's residual at its start)."""

    q: jax.Array
    r: jax.Array
    loads: jax.Array
    inv: jax.Array
    steps: jax.Array
    ok: jax.Array
    relinearise: jax.Array
    restarts: jax.Array
    max_restarts: jax.Array
    limit: jax.Array
    alpha: jax.Array
    first_steps: jax.Array
    res_first: jax.Array

    def restart(self, q, alpha, limit, max_restarts) -> Iterate:
        """A new solve from q at load fraction alpha, relinearised before its first step."""
        zero = jnp.zeros_like(self.r)
        return self._replace(q=q, r=zero, loads=zero, ok=jnp.asarray(False),
                             relinearise=jnp.asarray(True), restarts=jnp.zeros_like(self.restarts),
                             max_restarts=jnp.asarray(max_restarts, self.max_restarts.dtype),
                             limit=jnp.asarray(limit, self.limit.dtype),
                             alpha=jnp.asarray(alpha, self.alpha.dtype),
                             first_steps=self.steps, res_first=jnp.asarray(jnp.inf))

    def status(self):
        """The status code of a solve that has stopped: converged, restart limit, non-finite
        residual or step limit."""
        failed = jnp.where(self.restarts > self.max_restarts, RESTART_LIMIT, STEP_LIMIT)
        finite = jnp.all(jnp.isfinite(self.r))
        return jnp.where(self.ok, CONVERGED, jnp.where(finite, failed, NON_FINITE))


def first_iterate(problem: Problem, q0, straight_start: bool, max_steps) -> Iterate:
    """The quasi-Newton solve at the full load from q0 (n,): the inverse Jacobian from forward
    differences at q0, at the straight pose shared by a batch (`straight_jacobian`)."""
    r0, loads0 = problem.residual(q0, 1.0)
    if straight_start:
        inv0 = problem.safe_inverse(straight_jacobian(problem.params, problem.iterations,
                                                      problem.h))
    else:
        inv0 = problem.safe_inverse(forward_difference_jacobian(
            lambda q: problem.residual(q, 1.0)[0], q0, r0, problem.h))
    _, ok0, _ = problem.measure(q0, (r0, loads0))
    zero = jnp.zeros((), jnp.int32)
    return Iterate(q=q0, r=r0, loads=loads0, inv=inv0, steps=zero, ok=ok0,
                   relinearise=jnp.asarray(False), restarts=zero,
                   max_restarts=jnp.asarray(MAX_RESTARTS, jnp.int32),
                   limit=jnp.asarray(max_steps, jnp.int32), alpha=jnp.ones(()),
                   first_steps=zero, res_first=jnp.asarray(jnp.inf))


def iterate_until_done(problem: Problem, it: Iterate, halt) -> Iterate:
    """Broyden steps with an Armijo backtracking line search (`line_search`) and the step
    limit `max_step`, until `it` converges, reaches its `limit` or `max_restarts`, or its
    residual is not finite; `halt` (a traced bool) takes no step. A failed line search keeps
    the point and relinearises there. The relinearisation sits in a `while_loop`, so under
    `vmap` it costs nothing unless some member of the batch needs it."""
    solver = problem.solver
    halt = jnp.asarray(halt, bool)

    def relinearise(it):
        # The barrier ties q to the loop's carry: computed from the loop-invariant q alone,
        # XLA would hoist the n + 1 residuals out of this loop, into every step.
        q, _ = jax.lax.optimization_barrier((it.q, it.relinearise))
        r, loads, inv = problem.linearise(q, it.alpha)
        res_first = jnp.where(it.steps == it.first_steps,
                              problem.full_residual(r, loads, it.alpha), it.res_first)
        _, ok, _ = problem.measure(q, (r, loads))
        return it._replace(r=r, loads=loads, inv=inv, ok=ok, relinearise=jnp.asarray(False),
                           res_first=res_first)

    def active(it):
        return ((~it.ok) & (it.steps < it.limit) & (it.restarts <= it.max_restarts)
                & (jnp.all(jnp.isfinite(it.r)) | it.relinearise) & ~halt)

    def step(it):
        # Under `vmap` the step runs for every member while any is active; one that is not
        # (or whose relinearisation finds it converged, e.g. at a continuation's predictor, or
        # its residual not finite) relinearises nothing and tries no step.
        live = active(it)
        it = jax.lax.while_loop(lambda i: i.relinearise, relinearise,
                                it._replace(relinearise=it.relinearise & live))
        idle = ~live | it.ok | ~jnp.all(jnp.isfinite(it.r))
        dq = -matvec(it.inv, it.r)
        biggest = jnp.max(jnp.abs(dq / problem.scale))
        dq = dq * jnp.minimum(1.0, solver.max_step / jnp.maximum(biggest, 1e-300))
        dq = jnp.where(idle, 0.0, dq)
        alpha, new, good = line_search(lambda q: problem.residual(q, it.alpha), problem.measure,
                                       it.q, (it.r, it.loads), dq, idle)
        ds = alpha * dq
        inv = broyden_update(it.inv, ds, new[0] - it.r)
        # A failed line search keeps the old point and asks for a fresh Jacobian.
        good = good & ~idle
        failed = ~good & ~idle
        q = jnp.where(good, it.q + ds, it.q)
        r, loads = (jnp.where(good, a, b) for a, b in zip(new, (it.r, it.loads)))
        _, ok, _ = problem.measure(q, (r, loads))
        return it._replace(q=q, r=r, loads=loads, inv=inv, steps=it.steps + 1, ok=ok,
                           relinearise=failed, restarts=it.restarts + failed)

    return jax.lax.while_loop(active, step, it)


def quasi_newton(q0, params, iterations, solver: StaticsSolver, straight_start: bool,
                 skip=False):
    """The quasi-Newton solve of Q(q) = 0 from q0 (N, 3) at the full load, of at most
    `solver.max_steps` steps (`first_iterate`, `iterate_until_done`). `skip` (a traced bool)
    takes no step and reports status `INVALID_INPUT` (a member of a batch with invalid input).

    **Returns:** `(q (N, 3), residual () N m per rad, steps (), status ())`, with the status
    codes of `_solution.py`: converged, step limit, non-finite residual, restart limit (more than
    `MAX_RESTARTS` failed line searches), invalid input (`skip`).
    """
    problem = Problem(params, iterations, solver, q0.shape)
    it = iterate_until_done(problem, first_iterate(problem, q0.reshape(-1), straight_start,
                                                   solver.max_steps), skip)
    res, _, _ = problem.measure(it.q, (it.r, it.loads))
    status = jnp.where(skip, INVALID_INPUT, it.status())
    return it.q.reshape(q0.shape), jnp.where(skip, jnp.inf, res), it.steps, status
