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

import jax
import jax.numpy as jnp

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


def line_search(residual, measure, q, r, dq):
    """Armijo backtracking on the merit ½‖Q‖² along dq: α = 1, 1/2, 1/4, ... (at most 9 tries).

    **Returns:** `(alpha, r_new, good)`: the last step length tried, the residual there and
    whether it decreased the merit enough.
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

    alpha, r_new, _, good = jax.lax.while_loop(ls_cond, ls_body, (1.0, r, 0, False))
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


def quasi_newton(q0, params, iterations, solver: StaticsSolver, straight_start: bool,
                 skip=False):
    """Broyden's method with an Armijo backtracking line search (`line_search`) and a step limit,
    from q0 (N, 3). Each step costs one residual, not a Jacobian. `skip` (a traced bool) takes
    no step and reports status `INVALID_INPUT` (a member of a batch with invalid input).

    The initial inverse Jacobian and, whenever the line search fails, a new one come from forward
    differences of the residual (accurate to ~1e-7, plenty for a quasi-Newton method; a residual
    in the graph instead of a `jacfwd` keeps compile time low). The rebuild sits in a
    `while_loop`, so under `vmap` it costs nothing unless some element of the batch needs it.

    **Returns:** `(q (N, 3), residual () N m per rad, steps (), status ())`, with the status
    codes of `_solution.py`: converged, step limit, non-finite residual, restart limit (more than
    `MAX_RESTARTS` failed line searches), invalid input (`skip`).
    """
    robot = params[0]
    n, shape = q0.size, q0.shape
    scale = (1.0 / angle_scale(robot)).reshape(n)  # Q per coordinate -> N m per radian
    stiff = robot.stiffness.reshape(n)
    elastic_inverse = -jnp.diag(1.0 / stiff)

    def residual(q):
        return statics_residual(q.reshape(shape), params, iterations).reshape(n)

    def measure(q, r):
        rs = r * scale
        res = jnp.max(jnp.abs(rs))
        ref = jnp.max(jnp.abs(stiff * q * scale))
        return res, res <= solver.atol + solver.rtol * ref, 0.5 * jnp.sum(rs * rs)

    def safe_inverse(jac):
        # A singular Jacobian (exact bifurcation points) falls back to the elastic part, -K⁻¹.
        inv = jnp.linalg.inv(jac)
        return jnp.where(jnp.all(jnp.isfinite(inv)), inv, elastic_inverse)

    h = 1e-7 / scale  # finite-difference steps: 1e-7 rad of bend or twist per coordinate

    def refresh(state):
        # One Jacobian column per trip. Evaluating all columns at once (vmap) would be loop-
        # invariant here, and XLA hoists loop-invariant work out of a while loop: it would then
        # run at every step, even when no element of a batch needs a new Jacobian.
        q, r, inv, k, ok, _, restarts = state

        def column(c):
            jac, j, inv, _ = c
            e = jnp.zeros(n).at[j].set(h[j])
            jac = jac.at[:, j].set((residual(q + e) - r) / h[j])
            done = j == n - 1
            return jac, j + 1, jnp.where(done, safe_inverse(jac), inv), ~done

        _, _, inv, _ = jax.lax.while_loop(lambda c: c[3], column, (jnp.zeros((n, n)), 0, inv, True))
        return q, r, inv, k, ok, False, restarts

    def active(state):
        _, r, _, k, ok, _, restarts = state
        return ((~ok) & (k < solver.max_steps) & (restarts <= MAX_RESTARTS)
                & jnp.all(jnp.isfinite(r)) & ~skip)

    def step(state):
        state = jax.lax.while_loop(lambda s: s[5], refresh, state)
        q, r, inv, k, _, _, restarts = state
        dq = -matvec(inv, r)
        biggest = jnp.max(jnp.abs(dq / scale))
        dq = dq * jnp.minimum(1.0, solver.max_step / jnp.maximum(biggest, 1e-300))
        alpha, r_new, good = line_search(residual, measure, q, r, dq)
        ds = alpha * dq
        inv_new = broyden_update(inv, ds, r_new - r)
        # A failed line search keeps the old point and asks for a fresh Jacobian.
        q_new = jnp.where(good, q + ds, q)
        r_new = jnp.where(good, r_new, r)
        _, ok, _ = measure(q_new, r_new)
        return q_new, r_new, inv_new, k + 1, ok, ~good, restarts + (~good)

    q0 = q0.reshape(n)
    r0 = residual(q0)
    _, ok0, _ = measure(q0, r0)
    if straight_start:
        inv0 = safe_inverse(straight_jacobian(params, iterations, h))
    else:
        inv0 = safe_inverse(forward_difference_jacobian(residual, q0, r0, h))
    state = (q0, r0, inv0, 0, ok0, False, 0)
    q, r, _, k, ok, _, restarts = jax.lax.while_loop(active, step, state)
    res, _, _ = measure(q, r)
    finite = jnp.all(jnp.isfinite(r))
    failed = jnp.where(restarts > MAX_RESTARTS, RESTART_LIMIT, STEP_LIMIT)
    status = jnp.where(ok, CONVERGED, jnp.where(finite, failed, NON_FINITE))
    status = jnp.where(skip, INVALID_INPUT, status)
    return q.reshape(shape), jnp.where(skip, jnp.inf, res), k, status
