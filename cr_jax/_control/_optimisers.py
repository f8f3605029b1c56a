"""The two optimisers of `optimise_trajectory`, on the knot values z (K-1, C) N of a
piecewise-linear tension profile within the box 0 <= z <= T_max:

- `levenberg_marquardt`: projected Levenberg-Marquardt on the stacked residual r(z) (tip errors
  at the sample times, rate penalty), with the Jacobian dr/dz by forward mode (`jax.jacfwd`
  through diffrax's `ForwardMode`: one tangent per knot value, carried along the one
  integration);
- `adam`: projected Adam on the scalar cost |r|², its gradient by reverse mode (diffrax's
  `RecursiveCheckpointAdjoint`: one backward pass whatever the number of knots).

Both run their loop on the host around compiled evaluations, so that the cost history, the
step count and the status come out as plain numbers. A non-finite residual (an integration that
failed) counts as an infinite cost: the step is rejected (Levenberg-Marquardt raises its
damping; Adam halves its step and tries again).
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from .._status import CODES

#: Damping of the first Levenberg-Marquardt step, relative to diag(JᵀJ).
LM_DAMPING0 = 1e-3
#: Damping beyond which no step lowers the cost: the iterate is stationary within the box.
LM_DAMPING_MAX = 1e8
ADAM_BETAS = (0.9, 0.999)


class Outcome(NamedTuple):
    """z (K-1, C) at the end, the cost after each step (the first entry the guess's) and the
    wall time (s, `time.perf_counter`) it was known at, the steps taken, the status code and
    the reason it stopped."""

    z: np.ndarray
    history: list
    clock: list
    steps: int
    status: int
    reason: str


def _cost(r) -> float:
    r = np.asarray(r)
    c = float(r @ r)
    return c if np.isfinite(c) else np.inf


def _free(z, g, upper) -> np.ndarray:
    """Variables the gradient `g` does not push out of the box (those at a bound pushed
    outwards are held)."""
    return ~(((z <= 0.0) & (g > 0)) | ((z >= upper) & (g < 0)))


def _lm_step(jtj, g, free, lam, z, upper) -> np.ndarray:
    """The projected, damped Gauss-Newton step from `z` (flat) on the free variables."""
    idx = np.flatnonzero(free)
    a = jtj[np.ix_(idx, idx)]
    d = np.diag(a).copy()
    a = a + lam * np.diag(np.maximum(d, 1e-12 * max(float(d.max(initial=0.0)), 1e-300)))
    step = np.zeros_like(z)
    try:
        step[idx] = np.linalg.solve(a, -g[idx])
    except np.linalg.LinAlgError:
        step[idx] = -g[idx] / np.maximum(np.diag(a), 1e-300)
    return np.clip(z + step, 0.0, upper)


def levenberg_marquardt(jacobian, value, z0, upper, max_steps, tolerance) -> Outcome:
    """Projected Levenberg-Marquardt: `jacobian(z) -> (r (M,), J (M, P))`, `value(z) -> r`.

    Stops when an accepted step lowers the cost by less than `tolerance` relative to it
    (converged), when no step within the damping limit lowers it (stationary in the box:
    converged), or after `max_steps` Jacobians (step limit)."""
    shape = np.shape(z0)
    z = np.asarray(z0, dtype=np.float64).ravel()
    r, jac = (np.asarray(a) for a in jacobian(z.reshape(shape)))
    cost = _cost(r)
    if not np.isfinite(cost):
        return Outcome(z.reshape(shape), [cost], [time.perf_counter()], 0,
                       CODES["integration_failed"], "the integration fails at the initial guess")
    history, clock, lam = [cost], [time.perf_counter()], LM_DAMPING0
    for step in range(1, max_steps + 1):
        jac = jac.reshape(r.size, -1)
        g, jtj = jac.T @ r, jac.T @ jac
        free = _free(z, g, upper)
        while True:
            trial = _lm_step(jtj, g, free, lam, z, upper)
            new = _cost(value(trial.reshape(shape)))
            if new < cost:
                break
            lam *= 4.0
            if lam > LM_DAMPING_MAX:
                return Outcome(z.reshape(shape), history, clock, step - 1, CODES["successful"],
                               "no step lowers the cost (stationary within the bounds)")
        lam = max(lam / 3.0, 1e-9)
        drop = (cost - new) / cost
        z, cost = trial, new
        history.append(cost)
        clock.append(time.perf_counter())
        if drop < tolerance:
            return Outcome(z.reshape(shape), history, clock, step, CODES["successful"],
                           f"relative cost decrease {drop:.2g} < tolerance {tolerance:g}")
        r, jac = (np.asarray(a) for a in jacobian(z.reshape(shape)))
    return Outcome(z.reshape(shape), history, clock, max_steps, CODES["max_steps_reached"],
                   f"step limit ({max_steps} Jacobians) reached")


def adam(value_and_grad, z0, upper, max_steps, tolerance, learning_rate) -> Outcome:
    """Projected Adam (optax's `scale_by_adam`, the step length `learning_rate` applied here):
    `value_and_grad(z) -> (cost, dcost/dz)`; after each step the knots are clipped into the
    box. Stops when the cost, averaged over the last 10 steps, falls by less than `tolerance`
    relative to the 10 before (converged) or after `max_steps` gradients."""
    import optax  # (imported here: most callers of cr_jax never need it)

    z = np.asarray(z0, dtype=np.float64)
    moments = optax.scale_by_adam(*ADAM_BETAS, eps=1e-12)
    state = moments.init(z)
    lr = float(learning_rate)
    cost, grad = value_and_grad(z)
    cost, grad = float(cost), np.asarray(grad)
    if not np.isfinite(cost):
        return Outcome(z, [np.inf], [time.perf_counter()], 0, CODES["integration_failed"],
                       "the integration fails at the initial guess")
    history, clock = [cost], [time.perf_counter()]
    for step in range(1, max_steps + 1):
        direction, state = moments.update(grad, state)
        direction = np.asarray(direction)
        while True:
            trial = np.clip(z - lr * direction, 0.0, upper)
            new, new_grad = value_and_grad(trial)
            new = float(new)
            if np.isfinite(new):
                break
            lr *= 0.5
            if lr < 1e-12 * float(learning_rate):
                return Outcome(z, history, clock, step - 1, CODES["integration_failed"],
                               "every step tried makes the integration fail")
        z, cost, grad = trial, new, np.asarray(new_grad)
        history.append(cost)
        clock.append(time.perf_counter())
        if step >= 20:
            recent, before = np.mean(history[-10:]), np.mean(history[-20:-10])
            if before - recent < tolerance * before:
                return Outcome(z, history, clock, step, CODES["successful"],
                               f"cost stalled (relative decrease < {tolerance:g} over 10 steps)")
    return Outcome(z, history, clock, max_steps, CODES["max_steps_reached"],
                   f"step limit ({max_steps} gradients) reached")
