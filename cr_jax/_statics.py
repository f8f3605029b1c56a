"""Static equilibria Q(q) = 0 (paper eqs. 50-51) by globalised Newton, differentiable implicitly.

Newton uses the forward-mode Jacobian of the O(N) generalized-force evaluation, a step limit of
`max_step` rad of bend or twist per subsegment, and an Armijo backtracking line search on
½‖Q‖² (Q scaled to N m per radian). Derivatives of the equilibrium with respect to the robot,
the tensions and the loads come from the implicit function theorem (dq = -J⁻¹ ∂Q/∂θ dθ), never
from unrolling Newton, so `jacfwd`, `jacrev`, `grad` and `vmap` all work through `solve_statics`.
"""

from __future__ import annotations

from functools import partial

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._cables import friction_sign
from ._forces import ExternalLoad, active_wrenches, elastic_forces
from ._kinematics import forward_kinematics, generalized_forces_from_wrenches
from ._robot import Robot

STATUS_MESSAGES = {
    0: "converged",
    1: "maximum number of Newton steps reached",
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
    kin = forward_kinematics(q, robot.segment_length)
    forces, moments, _ = active_wrenches(robot, kin, tensions, s, iterations, load)
    return elastic_forces(robot, q) + generalized_forces_from_wrenches(kin, forces, moments)


def _residual_and_jacobian(q, params, iterations):
    def f(x):
        r = _residual(x, params, iterations)
        return r, r

    jac, r = jax.jacfwd(f, has_aux=True)(q)
    n = q.size
    return r, jac.reshape(n, n)


def _newton(q0, params, iterations, atol, rtol, max_steps, max_step):
    robot = params[0]
    scale = 1.0 / _angle_scale(robot)  # Q per coordinate -> N m per radian
    angle = _angle_scale(robot)
    stiff = robot.stiffness

    def measure(q, r):
        rs = r * scale
        res = jnp.max(jnp.abs(rs))
        ref = jnp.max(jnp.abs(stiff * q * scale))
        return res, res <= atol + rtol * ref, 0.5 * jnp.sum(rs * rs)

    r0, j0 = _residual_and_jacobian(q0, params, iterations)
    res0, ok0, _ = measure(q0, r0)

    def cond(state):
        _, r, _, k, ok = state
        finite = jnp.all(jnp.isfinite(r))
        return (~ok) & (k < max_steps) & finite

    def body(state):
        q, r, jac, k, _ = state
        dq = -jnp.linalg.solve(jac, r.reshape(-1)).reshape(q.shape)
        # A singular Jacobian (rare: exact buckling points) falls back to a Picard step K⁻¹Q.
        dq = jnp.where(jnp.all(jnp.isfinite(dq)), dq, r / stiff)
        biggest = jnp.max(jnp.abs(dq * angle))
        dq = dq * jnp.minimum(1.0, max_step / jnp.maximum(biggest, 1e-300))
        _, _, merit = measure(q, r)

        def ls_cond(ls):
            alpha, _, r_t, _, tries = ls
            _, _, merit_t = measure(q + alpha * dq, r_t)
            good = jnp.isfinite(merit_t) & (merit_t <= (1.0 - 2e-4 * alpha) * merit)
            return (~good) & (tries < 12)

        def ls_body(ls):
            alpha, _, _, _, tries = ls
            alpha = 0.5 * alpha
            q_t = q + alpha * dq
            r_t, j_t = _residual_and_jacobian(q_t, params, iterations)
            return alpha, q_t, r_t, j_t, tries + 1

        q1 = q + dq
        r1, j1 = _residual_and_jacobian(q1, params, iterations)
        _, q_new, r_new, j_new, _ = jax.lax.while_loop(ls_cond, ls_body, (1.0, q1, r1, j1, 0))
        _, ok, _ = measure(q_new, r_new)
        return q_new, r_new, j_new, k + 1, ok

    q, r, _, k, ok = jax.lax.while_loop(cond, body, (q0, r0, j0, 0, ok0))
    res, _, _ = measure(q, r)
    finite = jnp.all(jnp.isfinite(r))
    status = jnp.where(ok, 0, jnp.where(finite, 1, 2))
    return q, res, k, status


@partial(jax.custom_jvp, nondiff_argnums=(2,))
def _implicit_solution(q_star, params, iterations):
    """Identity on q*, with the implicit-function-theorem derivative attached."""
    return q_star


@_implicit_solution.defjvp
def _implicit_solution_jvp(iterations, primals, tangents):
    q_star, params = primals
    _, dparams = tangents
    _, jac = _residual_and_jacobian(q_star, params, iterations)
    _, rhs = jax.jvp(lambda p: _residual(q_star, p, iterations), (params,), (dparams,))
    dq = -jnp.linalg.solve(jac, rhs.reshape(-1)).reshape(q_star.shape)
    return q_star, dq


def _solve(robot, tensions, s, load, q0, iterations, atol, rtol, max_steps, max_step):
    params = (robot, tensions, s, load)
    frozen = jax.lax.stop_gradient((q0, params))
    q_raw, res, k, status = _newton(*frozen, iterations, atol, rtol, max_steps, max_step)
    q = _implicit_solution(q_raw, params, iterations)
    kin = forward_kinematics(q, robot.segment_length)
    _, _, seg = active_wrenches(robot, kin, tensions, s, iterations, None)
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


def check_tensions(robot: Robot, tensions) -> jax.Array:
    """Validate applied tensions: shape (C,), finite, >= 0 (newtons)."""
    t = jnp.asarray(tensions, dtype=jnp.float64)
    if t.shape != (robot.n_cables,):
        raise ValueError(
            f"tensions: expected shape ({robot.n_cables},) (one per cable), got {t.shape}"
        )
    if isinstance(t, jax.core.Tracer):
        return eqx.error_if(t, jnp.any(~jnp.isfinite(t) | (t < 0)),
                            "tensions must be finite and >= 0 (cables cannot push)")
    v = np.asarray(t)
    if not np.all(np.isfinite(v)):
        raise ValueError(f"tensions must be finite, got {v}")
    if np.any(v < 0):
        raise ValueError(f"tensions must be >= 0 (cables cannot push), got {v}")
    return t


def _initial_guess(robot: Robot, q0) -> jax.Array:
    if q0 is None:
        return jnp.zeros((robot.n_disks, 3))
    if isinstance(q0, StaticsSolution):
        q0 = q0.q
    q0 = jnp.asarray(q0, dtype=jnp.float64)
    if q0.shape != (robot.n_disks, 3):
        raise ValueError(f"q0: expected shape ({robot.n_disks}, 3), got {q0.shape}")
    return q0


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
    max_steps: int = 50,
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
    - `max_steps`: Newton step limit; `max_step`: largest bend/twist change per step, rad.
    - `throw`: raise `NonConvergenceError` if not converged (use False under `vmap` and read
      `status`).

    **Returns:** a `StaticsSolution`.
    """
    tensions = check_tensions(robot, tensions)
    if friction_iterations is not None and int(friction_iterations) < 1:
        raise ValueError(f"friction_iterations must be >= 1 or None, got {friction_iterations}")
    s = friction_sign(robot, friction)
    q0 = _initial_guess(robot, q0)
    iters = None if friction_iterations is None else int(friction_iterations)
    sol = _solve_jit(robot, tensions, s, load, q0, iters, atol, rtol, max_steps, max_step)
    if throw:
        if isinstance(sol.status, jax.core.Tracer):
            sol = eqx.error_if(sol, sol.status != 0, "statics: Newton did not converge")
        elif int(np.max(np.asarray(sol.status))) != 0:
            raise NonConvergenceError(
                f"statics did not converge: {sol.message} after {int(np.max(sol.iterations))} "
                f"steps, residual {float(np.max(sol.residual)):.3e} N m"
            )
    return sol
