"""The compiled kernel of `plan_path`: rows of a tip path planned one after the other through the
history step of the statics, a `lax.scan` over a chunk of rows.

Row k starts from the previous row's equilibrium x_{k-1} = (q_{k-1}, ζ_{k-1}) and its tensions
T_{k-1}. Its equilibrium x_k(T) is the history step (`_statics.march` of one row: the Newton
solve in (q, ζ) with the stick-slip law's implicit increment), a function of this row's
tensions T alone once the previous state is fixed, with the tip Jacobian from the step's
implicit derivative (`jax.jacfwd`: one linear solve per cable at the solution). The row's
tensions minimise

    ½ |P p(x_k(T)) − p*_k|² + ½ ρ² |T|²,    0 <= T <= T_max,

(P picks the matched tip coordinates) by projected Levenberg-Marquardt: the step on the free
tensions (those the gradient does not push out of the box) from (JᵀJ + λ diag JᵀJ) δ = −Jᵀr,
projected onto the box (`_step`), accepted where the objective falls (λ / 10) and else
retried with λ · 10. The row starts at T_{k-1} without a solve (its equilibrium is the
previous one; the previous row's Jacobian stands in for its own, `_start_point`); its first
trial is the previous row's increment repeated (on a smooth path close to the answer; only
after a row on target), then
Levenberg-Marquardt steps, each one statics solve with its Jacobian.

A row stops when its next step, hardly damped, would change no tension by more than
`STEP_TOLERANCE` (stationary: the redundant tensions have settled too), when its tip is within
`tolerance / 10` and a step is rejected, when the objective no longer falls at any damping
(λ past `MAX_DAMPING`), when every tension is held at a bound, or after `max_steps` trials. A
row that stops off target is the closest point found (a local minimum: the target may be out
of reach).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .._model import Robot, forward_kinematics
from .._statics import HISTORY_MAX_ITERATIONS, HISTORY_TOLERANCE, march

#: N: the largest change of a tension in the last accepted step of a converged row.
STEP_TOLERANCE = 1e-6
#: The damping λ of the first Levenberg-Marquardt step, and the λ past which a row stops.
FIRST_DAMPING = 1e-6
MAX_DAMPING = 1e8
#: How a row's trials ended (`PathPlan.steps` counts them): converged, no further decrease (the
#: closest point), every tension at a bound, the step limit.
CONVERGED, STALLED, HELD, STEP_LIMIT = 0, 1, 2, 3


def _evaluate(robot: Robot, axes, previous, tensions, target, regularization):
    """The row's equilibrium at `tensions` (C,) from `previous` = (q (N, 3), ζ (N-1, C)):
    a dict with the residual r = [P p − p*; ρ T] (m), its Jacobian J (m/N), the objective
    ½|r|² (inf where the step failed), the tip (3,) m and the state. A failed step keeps the
    previous state, and zeros for its Jacobian, so that nothing non-finite is carried."""
    q_prev, zeta_prev = previous
    index = jnp.asarray(axes)

    def tip(t):
        q, zeta, residual, _ = march(robot, t[None], q_prev, zeta_prev,
                                     HISTORY_MAX_ITERATIONS)
        p = forward_kinematics(q[0], robot.segment_length).positions[-1]
        return p[index], (p, q[0], zeta[0], residual[0])

    jac, (p, q, zeta, residual) = jax.jacfwd(tip, has_aux=True)(tensions)
    ok = ((residual <= HISTORY_TOLERANCE) & jnp.all(jnp.isfinite(q))
          & jnp.all(jnp.isfinite(zeta)) & jnp.all(jnp.isfinite(jac)))
    c = tensions.shape[0]
    error = p[index] - target
    r = jnp.concatenate([jnp.where(ok, error, 0.0), regularization * tensions])
    j = jnp.concatenate([jnp.where(ok, jac, 0.0), regularization * jnp.eye(c)])
    return dict(tensions=tensions, residual=r, jacobian=j,
                cost=jnp.where(ok, 0.5 * jnp.sum(r * r), jnp.inf),
                tip=jnp.where(ok, p, jnp.zeros(3)), q=jnp.where(ok, q, q_prev),
                zeta=jnp.where(ok, zeta, zeta_prev), ok=ok,
                distance=jnp.where(ok, jnp.linalg.norm(error), jnp.inf))


def _step(point, damping, max_tension):
    """The projected, damped Gauss-Newton step (C,) N, and whether every tension is held at a
    bound. The step is solved on the free tensions (those the gradient does not push out of
    the box); where it would carry a free tension across a bound, that tension is moved to
    the bound and the step of the others solved again with it fixed (a projection that keeps
    the step on the target, where clipping each tension would not)."""
    j, r, t = point["jacobian"], point["residual"], point["tensions"]
    g = j.T @ r
    held = ((t <= 0.0) & (g > 0.0)) | ((t >= max_tension) & (g < 0.0))
    h = j.T @ j
    a = h + damping * jnp.diag(jnp.diag(h))

    def solve(free, fixed_step):
        both = free[:, None] & free[None, :]
        m = jnp.where(both, a, 0.0) + jnp.diag(jnp.where(free, 0.0, 1.0))
        rhs = jnp.where(free, g + a @ fixed_step, 0.0)
        return jnp.where(free, -jnp.linalg.solve(m, rhs), fixed_step)

    step = solve(~held, jnp.zeros_like(t))
    low, high = t + step < 0.0, t + step > max_tension
    crossing = ~held & (low | high)
    fixed = jnp.where(low & crossing, -t, jnp.where(high & crossing, max_tension - t, 0.0))
    step = jnp.where(jnp.any(crossing), solve(~held & ~crossing, fixed), step)
    return step, jnp.all(held)


def _start_point(axes, carry, target, regularization):
    """The row's start, T_{k-1}, without a solve: its equilibrium is the previous one (the
    tensions do not change, so neither does anything else), its Jacobian the previous row's
    (a better predictor of a finite step than the derivative at T_{k-1} itself, which is
    that of contacts that stick); `ok` False on the first row, which has none."""
    q, zeta, t, _, tip, jac, has_jacobian = carry
    error = tip[jnp.asarray(axes)] - target
    r = jnp.concatenate([error, regularization * t])
    j = jnp.concatenate([jac, regularization * jnp.eye(t.shape[0])])
    return dict(tensions=t, residual=r, jacobian=j,
                cost=jnp.where(has_jacobian, 0.5 * jnp.sum(r * r), jnp.inf), tip=tip, q=q,
                zeta=zeta, ok=has_jacobian,
                distance=jnp.where(has_jacobian, jnp.linalg.norm(error), jnp.inf))


def _plan_row(robot: Robot, axes, settings, carry, target):
    """One row: the carry of the previous row (q, ζ, T, ΔT, tip (3,), Jacobian (A, C), whether
    it has one) -> the row's carry and its outputs (`plan_chunk`)."""
    tolerance, regularization, max_tension, max_steps = settings
    t_prev, increment = carry[2], carry[3]
    stop = 0.1 * tolerance

    def body(state):
        point, step, damping, k, _, _ = state
        valid = point["ok"]
        extrapolate = (k == 0) & valid & jnp.any(increment != 0.0)
        trial_t = jnp.where(extrapolate, t_prev + increment,
                            jnp.where(valid, point["tensions"] + step, t_prev))
        trial = _evaluate(robot, axes, carry[:2], jnp.clip(trial_t, 0.0, max_tension),
                          target, regularization)
        better = trial["cost"] < point["cost"]
        new = jax.tree_util.tree_map(lambda a, b: jnp.where(better, a, b), trial, point)
        # λ follows the damped steps only (not the extrapolation, not the first solve).
        damped = jnp.where(better, jnp.maximum(damping / 10, 1e-12), damping * 10)
        damping = jnp.where(extrapolate | ~valid, damping, damped)
        step, held = _step(new, damping, max_tension)
        # Stationary: the next step, hardly damped (λ <= 1: at least half the Gauss-Newton
        # step), changes no tension by more than STEP_TOLERANCE.
        moved = jnp.max(jnp.abs(jnp.clip(new["tensions"] + step, 0.0, max_tension)
                                - new["tensions"]))
        stationary = new["ok"] & (moved <= STEP_TOLERANCE) & (damping <= 1.0)
        stalled = stationary | (damping > MAX_DAMPING)
        close = new["distance"] <= stop
        rejected = valid & ~extrapolate & ~better
        done = stalled | held | (close & rejected) | (k + 1 >= max_steps)
        reason = jnp.where(close, CONVERGED, jnp.where(stalled, STALLED,
                                                       jnp.where(held, HELD, STEP_LIMIT)))
        return new, step, damping, k + 1, done, reason

    start = _start_point(axes, carry, target, regularization)
    step, _ = _step(start, jnp.asarray(FIRST_DAMPING), max_tension)
    init = (start, step, jnp.asarray(FIRST_DAMPING), jnp.asarray(0), jnp.asarray(False),
            jnp.asarray(STEP_LIMIT))
    point, _, _, steps, _, reason = jax.lax.while_loop(lambda s: ~s[4], body, init)
    a = len(axes)
    # The next row repeats this row's increment only if this row reached its target.
    on_target = point["distance"] <= tolerance
    carry = (point["q"], point["zeta"], point["tensions"],
             jnp.where(on_target, point["tensions"] - t_prev, 0.0), point["tip"],
             point["jacobian"][:a], point["ok"] | carry[6])
    outputs = (point["tensions"], point["tip"], point["jacobian"][:a], point["distance"],
               point["ok"], steps, reason)
    return carry, outputs


@eqx.filter_jit
def plan_chunk(robot: Robot, axes: tuple[int, ...], settings, carry, targets):
    """The rows `targets` (R, A) m one after the other from `carry` = (q (N, 3), ζ (N-1, C),
    T (C,) N, ΔT (C,) N, tip (3,) m, Jacobian (A, C) m/N, whether it has one) of the row
    before: (the carry after the last row, (tensions (R, C), tips (R, 3), Jacobians
    (R, A, C), distances (R,), ok (R,), solves (R,), how each row ended (R,)))."""
    return jax.lax.scan(lambda c, p: _plan_row(robot, axes, settings, c, p), carry, targets)
