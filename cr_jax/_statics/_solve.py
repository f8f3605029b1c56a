"""Static equilibria Q(q) = 0 (paper eqs. 50-51) by a globalised quasi-Newton method,
differentiable implicitly.

The paper uses MATLAB's fsolve. Here Broyden's method starts from the Jacobian at the initial
pose (at the straight pose it is affine in the tensions, so a batch shares it), takes steps of at
most `max_step` rad of bend or twist per subsegment with an Armijo backtracking line search on
½‖Q‖² (Q scaled to N m per radian), and re-linearises whenever the line search fails. The exact
autodiff Jacobian is used where accuracy matters: for the derivatives of the equilibrium.
A step costs one O(N) residual evaluation instead of a dense Jacobian, which is what makes batched
sweeps fast. Derivatives of the equilibrium with respect to the robot,
the tensions and the loads come from the implicit function theorem (dq = -J⁻¹ ∂Q/∂θ dθ), never
from unrolling Newton, so `jacfwd`, `jacrev`, `grad` and `vmap` all work through `solve_statics`.
"""

from __future__ import annotations

import functools
from functools import partial

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model import (
    ExternalLoad,
    Robot,
    cable_state,
    forward_kinematics,
    friction_sign,
    static_forces,
)
from .._validation import check_configuration, check_friction_iterations, check_tensions

STATUS_MESSAGES = {
    0: "converged",
    1: "step limit reached without meeting the tolerance",
    2: "non-finite residual (the robot folded onto itself or the input is non-physical)",
}


class NonConvergenceError(RuntimeError):
    """Raised when a solver does not reach its tolerance (and `throw=True`)."""


class StaticsSolution(eqx.Module):
    """A static equilibrium.

    - `q` (N, 3): (β [1/m], γ [1/m], ε [rad]) per subsegment.
    - `disk_positions` (N, 3) m and `disk_rotations` (N, 3, 3) of disks 1..N, base frame.
    - `segment_tensions` (N, C) N: tension in every cable segment (0 past the tie disk).
    - `residual` (): max |Q| scaled to N m per radian of subsegment bend/twist.
    - `iterations` (): Newton steps taken; `status` (): 0 converged, 1 step limit, 2 non-finite.
    """

    q: jax.Array
    disk_positions: jax.Array
    disk_rotations: jax.Array
    segment_tensions: jax.Array
    residual: jax.Array
    iterations: jax.Array
    status: jax.Array

    @property
    def converged(self) -> jax.Array:
        return self.status == 0

    @property
    def tip_position(self) -> jax.Array:
        return self.disk_positions[..., -1, :]

    @property
    def tip_rotation(self) -> jax.Array:
        return self.disk_rotations[..., -1, :, :]

    @property
    def message(self) -> str:
        return STATUS_MESSAGES[int(np.max(np.asarray(self.status)))]


def _angle_scale(robot: Robot) -> jax.Array:
    """(N, 3) factors turning coordinate increments into radians: (L0, L0, 1)."""
    length = robot.segment_length
    return jnp.stack([length, length, jnp.ones_like(length)], -1)


def _residual(q, params, iterations):
    robot, tensions, s, load = params
    return static_forces(robot, q, tensions, s, iterations, load)[0]


def _residual_and_jacobian(q, params, iterations):
    def f(x):
        r = _residual(x, params, iterations)
        return r, r

    jac, r = jax.jacfwd(f, has_aux=True)(q)
    n = q.size
    return r, jac.reshape(n, n)


def _forward_difference_jacobian(residual, q, r, h):
    """∂residual/∂q (n, n) by forward differences with steps h (n,), from r = residual(q)."""
    cols = jax.vmap(lambda e: residual(q + e) - r)(jnp.diag(h)) / h[:, None]
    return cols.T


@functools.cache
def _straight_jacobian_fn(iterations, n_disks):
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
            return _residual(q.reshape(shape), (robot, tensions, s, load), iterations).reshape(-1)

        return _forward_difference_jacobian(residual, q0, residual(q0), h)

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


def _straight_jacobian(params, iterations, h):
    robot, tensions, s, load = params
    return _straight_jacobian_fn(iterations, robot.n_disks)(robot, tensions, s, load, h)


def _matvec(m, v):
    # Written as multiply-and-sum: fused by XLA:CPU, unlike a batched tiny `dot`.
    return jnp.sum(m * v[None, :], axis=-1)


def _quasi_newton(q0, params, iterations, atol, rtol, max_steps, max_step, straight_start):
    """Broyden's method ("good" update of the inverse Jacobian, Sherman–Morrison) with an Armijo
    backtracking line search and a step limit. Each step costs one residual, not a Jacobian.

    The initial inverse Jacobian and, whenever the line search fails, a new one come from forward
    differences of the residual (accurate to ~1e-7, plenty for a quasi-Newton method; a residual
    in the graph instead of a `jacfwd` keeps compile time low). The rebuild sits in a
    `while_loop`, so under `vmap` it costs nothing unless some element of the batch needs it.
    """
    robot = params[0]
    n, shape = q0.size, q0.shape
    scale = (1.0 / _angle_scale(robot)).reshape(n)  # Q per coordinate -> N m per radian
    stiff = robot.stiffness.reshape(n)
    elastic_inverse = -jnp.diag(1.0 / stiff)

    def residual(q):
        return _residual(q.reshape(shape), params, iterations).reshape(n)

    def measure(q, r):
        rs = r * scale
        res = jnp.max(jnp.abs(rs))
        ref = jnp.max(jnp.abs(stiff * q * scale))
        return res, res <= atol + rtol * ref, 0.5 * jnp.sum(rs * rs)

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
        return (~ok) & (k < max_steps) & (restarts <= 10) & jnp.all(jnp.isfinite(r))

    def step(state):
        state = jax.lax.while_loop(lambda s: s[5], refresh, state)
        q, r, inv, k, _, _, restarts = state
        dq = -_matvec(inv, r)
        biggest = jnp.max(jnp.abs(dq / scale))
        dq = dq * jnp.minimum(1.0, max_step / jnp.maximum(biggest, 1e-300))
        _, _, merit = measure(q, r)

        def ls_cond(ls):
            _, _, tries, good = ls
            return (~good) & (tries < 9)

        def ls_body(ls):
            # Do-while form: one residual evaluation in the graph; α = 1, 1/2, 1/4, ...
            alpha, _, tries, _ = ls
            alpha = jnp.where(tries == 0, 1.0, 0.5 * alpha)
            r_t = residual(q + alpha * dq)
            _, _, merit_t = measure(q + alpha * dq, r_t)
            good = jnp.isfinite(merit_t) & (merit_t <= (1.0 - 2e-4 * alpha) * merit)
            return alpha, r_t, tries + 1, good

        alpha, r_new, _, good = jax.lax.while_loop(ls_cond, ls_body, (1.0, r, 0, False))
        ds = alpha * dq
        inv_dr = _matvec(inv, r_new - r)
        denom = jnp.sum(ds * inv_dr)
        usable = jnp.abs(denom) > 1e-14 * jnp.sqrt(jnp.sum(ds * ds) * jnp.sum(inv_dr * inv_dr))
        ds_inv = jnp.sum(ds[:, None] * inv, axis=0)  # dsᵀ H
        update = (ds - inv_dr)[:, None] * ds_inv[None, :] / jnp.where(usable, denom, 1.0)
        inv_new = jnp.where(usable, inv + update, inv)
        # A failed line search keeps the old point and asks for a fresh Jacobian.
        q_new = jnp.where(good, q + ds, q)
        r_new = jnp.where(good, r_new, r)
        _, ok, _ = measure(q_new, r_new)
        return q_new, r_new, inv_new, k + 1, ok, ~good, restarts + (~good)

    q0 = q0.reshape(n)
    r0 = residual(q0)
    _, ok0, _ = measure(q0, r0)
    if straight_start:
        inv0 = safe_inverse(_straight_jacobian(params, iterations, h))
    else:
        inv0 = safe_inverse(_forward_difference_jacobian(residual, q0, r0, h))
    state = (q0, r0, inv0, 0, ok0, False, 0)
    q, r, _, k, ok, _, _ = jax.lax.while_loop(active, step, state)
    res, _, _ = measure(q, r)
    finite = jnp.all(jnp.isfinite(r))
    status = jnp.where(ok, 0, jnp.where(finite, 1, 2))
    return q.reshape(shape), res, k, status


#: Iterative-refinement steps of the implicit derivative (see `_implicit_solution_jvp`).
IMPLICIT_REFINEMENTS = 1


@partial(jax.custom_jvp, nondiff_argnums=(2,))
def _implicit_solution(q_star, params, iterations):
    """Identity on q*, with the implicit-function-theorem derivative attached."""
    return q_star


@_implicit_solution.defjvp
def _implicit_solution_jvp(iterations, primals, tangents):
    # dq = −J⁻¹ ∂Q/∂p·dp with J = ∂Q/∂q at q*. J is factorised from forward differences
    # (24 batched residuals, ~4x cheaper than an exact 24-tangent jacfwd), and the solve is made
    # exact by iterative refinement with the exact product J·dq (one forward-mode tangent per
    # direction): dq ← dq − J_fd⁻¹ (rhs + J dq). The difference J − J_fd is ~1e-8 relative,
    # so each refinement gains ~8 digits; one reaches ~1e-15 here.
    q_star, params = primals
    _, dparams = tangents
    shape = q_star.shape
    robot = params[0]
    h = (1e-7 / _angle_scale(robot)).reshape(-1)

    def residual(x):
        return _residual(x.reshape(shape), params, iterations).reshape(-1)

    x_star = q_star.reshape(-1)
    jac_fd = _forward_difference_jacobian(residual, x_star, residual(x_star), h)
    factor = jax.scipy.linalg.lu_factor(jax.lax.stop_gradient(jac_fd))
    _, rhs = jax.jvp(lambda p: _residual(q_star, p, iterations), (params,), (dparams,))
    rhs = rhs.reshape(-1)
    dq = -jax.scipy.linalg.lu_solve(factor, rhs)
    for _ in range(IMPLICIT_REFINEMENTS):
        _, j_dq = jax.jvp(residual, (x_star,), (dq,))
        dq = dq - jax.scipy.linalg.lu_solve(factor, rhs + j_dq)
    return q_star, dq.reshape(shape)


def _solve(robot, tensions, s, load, q0, iterations, atol, rtol, max_steps, max_step):
    params = (robot, tensions, s, load)
    straight = q0 is None
    if straight:
        q0 = jnp.zeros((robot.n_disks, 3))
    frozen = jax.lax.stop_gradient((q0, params))
    q_raw, res, k, status = _quasi_newton(
        *frozen, iterations, atol, rtol, max_steps, max_step, straight
    )
    q = _implicit_solution(q_raw, params, iterations)
    kin = forward_kinematics(q, robot.segment_length)
    _, _, seg = cable_state(robot, kin, tensions, s, iterations)
    return StaticsSolution(
        q=q,
        disk_positions=kin.positions[1:],
        disk_rotations=kin.rotations[1:],
        segment_tensions=seg,
        residual=res,
        iterations=k,
        status=status,
    )


_solve_jit = eqx.filter_jit(_solve)


def solve_statics(
    robot: Robot,
    tensions,
    *,
    friction="loading",
    friction_iterations: int | None = None,
    load: ExternalLoad | None = None,
    q0=None,
    atol: float = 1e-12,
    rtol: float = 1e-10,
    max_steps: int = 200,
    max_step: float = 0.5,
    throw: bool = True,
) -> StaticsSolution:
    """Static equilibrium of `robot` under applied base tensions (C,) N.

    **Arguments:**
    - `friction`: "none" | "loading" (s = -1) | "unloading" (s = +1), or s as a number/array.
    - `friction_iterations`: None for the exact limit of the friction fixed point, else the paper's
      iteration count (1 = constant tension, the paper uses 3).
    - `load`: optional `ExternalLoad` (base-frame forces/moments on the disks).
    - `q0`: initial guess (N, 3) or a previous `StaticsSolution` (warm start); default straight.
    - `atol`, `rtol`: stop when max|Q| (N m per rad) <= atol + rtol · max|K q| (same units).
    - `max_steps`: quasi-Newton step limit; `max_step`: largest bend/twist change per step, rad.
    - `throw`: raise `NonConvergenceError` if not converged (use False under `vmap` and read
      `status`).

    **Returns:** a `StaticsSolution`.
    """
    tensions = check_tensions(robot, tensions)
    iters = check_friction_iterations(friction_iterations)
    s = friction_sign(robot, friction)
    q0 = check_configuration(robot, q0)
    # Tolerances and limits are traced (not static), so changing them does not recompile.
    options = (np.float64(atol), np.float64(rtol), np.int32(max_steps), np.float64(max_step))
    sol = _solve_jit(robot, tensions, s, load, q0, iters, *options)
    if throw:
        if isinstance(sol.status, jax.core.Tracer):
            sol = eqx.error_if(sol, sol.status != 0, "statics: the equilibrium solver did not converge")
        elif int(np.max(np.asarray(sol.status))) != 0:
            raise NonConvergenceError(
                f"statics did not converge: {sol.message} after {int(np.max(sol.iterations))} "
                f"steps, residual {float(np.max(sol.residual)):.3e} N m"
            )
    return sol
