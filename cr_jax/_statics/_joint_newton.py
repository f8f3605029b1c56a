"""The quasi-Newton solve of displacement statics: the joint unknowns x = (q (3N,), T (C,))
of `_stretch.py`'s residual F(x) = (Q(q, T), ψ(T, k g)), g = Λ − Δ − λ(q, T).

F is the smooth map G(x) = (Q, λ) followed by the complementarity ψ, which bends sharply
where a cable goes slack or taut. So the solve keeps a model of the Jacobian of G alone and
assembles that of F from it at every step with ψ's exact slopes at the current point
(`complementarity_slopes`): the kink is never approximated by a secant. The model is the
Jacobian at the start pose as an affine function of the tensions (`tension_model`: the
geometric stiffness of the cables, which changes most as they take up tension, is in it
exactly) plus a Broyden secant correction (rank one per step, one residual per step). The
exact Jacobian of G (3N + C forward-mode columns, 27 for the paper's robot) is needed only
after a failed line search. At the straight robot with the pre-tension (the default start)
the model depends on neither the displacements nor the pre-tension, so under `vmap` over
those it is computed once for the whole batch (a batch over friction factors pays one per
member); and rebuilds, which a batch pays whenever
any member needs one, are rare (a batch of the paper's robot: one member in 200).

Steps are capped at `max_step` rad of bend or twist per subsegment, with the tension solve's
Armijo line search on ½‖F‖² (F scaled to N m). A failed line search rebuilds the exact
Jacobian of G and switches to Levenberg–Marquardt steps (damping ×10 per failure, /10 per
success, down to plain Newton steps again); more than `MAX_RESTARTS` failures end the solve
with status `RESTART_LIMIT`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .._model import solve
from ._broyden import MAX_RESTARTS, line_search, matvec
from ._options import StaticsSolver
from ._residual import angle_scale
from ._solution import CONVERGED, INVALID_INPUT, NON_FINITE, RESTART_LIMIT, STEP_LIMIT
from ._stretch import (
    complementarity_slopes,
    joint_scale,
    rest_lengths,
    slack_complementarity,
    smooth_residual,
)

#: Levenberg–Marquardt damping after a failed line search (relative to diag(JᵀJ)), and below
#: which it is dropped again (plain Newton steps).
FIRST_DAMPING, LEAST_DAMPING = 1e-6, 1e-9


def tension_model(x0, robot, s, load, iterations):
    """∂G/∂x at the pose of x0 as an affine function of the tensions: `(J0 (m, m), D (C, m,
    m), T0 (C,))` with ∂G/∂x(q0, T) ≈ J0 + Σ_j (T_j − T0_j) D_j (exact for the equilibrium
    rows, whose forces are linear in the applied tensions at a fixed pose, and to first order in the
    tendon compliance for λ). It seeds Broyden's method, so forward differences (steps of
    1e-7 rad of bend or twist, 1e-6 N) at T0 and T0 + 1 N e_j are accurate enough: C + 1
    Jacobians from (C + 1)(m + 1) residuals in one vectorised evaluation."""
    n, c = robot.n_coordinates, robot.n_cables
    bases = jnp.concatenate([jnp.broadcast_to(x0[:n], (c + 1, n)),
                             x0[n:] + jnp.concatenate([jnp.zeros((1, c)), jnp.eye(c)])], 1)
    jacs = smooth_jacobians(bases, robot, s, load, iterations)
    return jacs[0], jacs[1:] - jacs[0], x0[n:]


def smooth_jacobians(points, robot, s, load, iterations):
    """∂G/∂x (P, m, m) of `smooth_residual` at points (P, m) by forward differences (steps of
    1e-7 rad of bend or twist, 1e-6 N): P (m + 1) residuals in one vectorised evaluation."""
    n, c = robot.n_coordinates, robot.n_cables
    m = n + c
    h = jnp.concatenate([1e-7 * angle_scale(robot).reshape(n), jnp.full(c, 1e-6)])
    # Row (i, 0) is point i, row (i, 1 + k) it plus h_k e_k.
    steps = jnp.concatenate([jnp.zeros((1, m)), jnp.diag(h)])
    shifted = (points[:, None, :] + steps[None]).reshape(-1, m)
    values = jax.vmap(lambda x: smooth_residual(x, robot, s, load, iterations))(shifted)
    values = values.reshape(points.shape[0], m + 1, m)
    return jnp.swapaxes((values[:, 1:] - values[:, :1]) / h[None, :, None], 1, 2)


def joint_quasi_newton(x0, params, iterations, solver: StaticsSolver, skip, max_steps, *,
                       model=None, correction=None, max_restarts=MAX_RESTARTS):
    """The solve of the module docstring from x0 (3N + C,), of at most `max_steps` steps and
    `max_restarts` failed line searches; `skip` (a traced bool) takes no step (a member of a
    batch with invalid input). `model`: a `tension_model` to use (default: at x0);
    `correction` (m, m): the secant correction to start from (default 0), e.g. the one a
    previous solve of a nearby problem ended with.

    **Returns:** `(x, residual () N m, steps (), status (), correction (m, m))` with the codes
    of `_solution.py`.
    """
    robot, displacements, pretension, s, load = params
    n = robot.n_coordinates
    scale = joint_scale(robot)
    stiff = robot.stiffness.reshape(n)
    free_length = rest_lengths(robot, pretension) - displacements  # Λ − Δ (C,) m

    def evaluate(x):
        # (F, G) stacked (2 (3N + C),): the line search measures F, the secant update uses G.
        g = smooth_residual(x, robot, s, load, iterations)
        psi = slack_complementarity(x[n:], free_length - g[n:])
        return jnp.concatenate([g[:n], psi, g])

    def measure(x, z):
        rs = z[:scale.size] * scale
        res = jnp.max(jnp.abs(rs))
        ref = jnp.max(jnp.abs(stiff * x[:n] * scale[:n]))
        return res, res <= solver.atol + solver.rtol * ref, 0.5 * jnp.sum(rs * rs)

    # At the default start (straight, with the pre-tension) the model depends on neither the
    # displacements nor the pre-tension: under `vmap` over those, one for the whole batch.
    tensions_model = tension_model(x0, robot, s, load, iterations) if model is None else model

    def model(x):
        return model_at(tensions_model, x, n)

    def refresh(state):
        # A new Jacobian of G at x. The barrier ties x to the loop's carry: computed from the
        # loop-invariant x alone, XLA would hoist it out of this loop, into every step.
        x, _ = jax.lax.optimization_barrier((state[0], state[5]))
        jac = smooth_jacobians(x[None], robot, s, load, iterations)[0]
        return (state[0], state[1], jac - model(x), *state[3:5], False, *state[6:])

    def active(state):
        _, z, _, k, ok, _, restarts, _ = state
        return ((~ok) & (k < max_steps) & (restarts <= max_restarts)
                & jnp.all(jnp.isfinite(z)) & ~skip)

    def step(state):
        # Under `vmap` the step runs for every member while any is active; one that is not
        # rebuilds no Jacobian and tries no step (else it would keep the batch's loops going).
        live = active(state)
        state = jax.lax.while_loop(lambda c: c[5], refresh,
                                   (*state[:5], state[5] & live, *state[6:]))
        x, z, jac_g, k, _, _, restarts, damping = state
        m = scale.size
        gap = free_length - z[m + n:]
        dx = newton_direction(model(x) + jac_g, x[n:], gap, z[:m], scale, damping)
        biggest = jnp.max(jnp.abs(dx[:n] / scale[:n]))  # rad of bend or twist
        dx = dx * jnp.minimum(1.0, solver.max_step / jnp.maximum(biggest, 1e-300))
        dx = jnp.where(live, dx, 0.0)
        alpha, z_new, good = line_search(evaluate, measure, x, z, dx, ~live)
        good = good & live
        ds = alpha * dx
        # The secant update of the Jacobian model(x + ds) + jac_g, kept as the correction to
        # the model at the new point.
        jac_g = secant_update(jac_g, model_times(tensions_model, x + ds, n, ds)
                              + matvec(jac_g, ds), ds,
                              z_new[scale.size:] - z[scale.size:])
        # A failed line search keeps the point and asks for the exact Jacobian, damped more.
        x = jnp.where(good, x + alpha * dx, x)
        z = jnp.where(good, z_new, z)
        _, ok, _ = measure(x, z)
        calmer = jnp.where(damping / 10 < LEAST_DAMPING, 0.0, damping / 10)
        damping = jnp.where(good, calmer, jnp.maximum(10 * damping, FIRST_DAMPING))
        return x, z, jac_g, k + 1, ok, ~good & ~ok, restarts + (~good), damping

    z0 = evaluate(x0)
    _, ok0, _ = measure(x0, z0)
    correction = jnp.zeros_like(tensions_model[0]) if correction is None else correction
    state = (x0, z0, correction, 0, ok0, jnp.asarray(False), 0, jnp.zeros(()))
    x, z, correction, k, ok, _, restarts, _ = jax.lax.while_loop(active, step, state)
    res, _, _ = measure(x, z)
    finite = jnp.all(jnp.isfinite(z))
    failed = jnp.where(restarts > max_restarts, RESTART_LIMIT, STEP_LIMIT)
    status = jnp.where(ok, CONVERGED, jnp.where(finite, failed, NON_FINITE))
    status = jnp.where(skip, INVALID_INPUT, status)
    return x, jnp.where(skip, jnp.inf, res), k, status, correction


def newton_direction(jac_g, tensions, gap, r, scale, damping):
    """The step (m,) for the joint residual r (m,) from the Jacobian of G (m, m): that of F
    is G's rows for Q, and for ψ its slopes at (T (C,), g (C,) m) times those of (T, g).
    With `damping` > 0 a Levenberg–Marquardt step instead, on the scaled Js = diag(scale) J:
    (JsᵀJs + λ diag(JsᵀJs)) dx = −Jsᵀ diag(scale) r."""
    m, c = r.shape[0], tensions.shape[0]
    slope_t, slope_g = complementarity_slopes(tensions, gap)
    rows = jnp.eye(m)[m - c:] * slope_t[:, None] - slope_g[:, None] * jac_g[m - c:]
    jac = jnp.concatenate([jac_g[:m - c], rows])
    newton = -solve(jac, r)

    def damped(carry):
        # A loop of at most one trip: under `vmap` computed only while some member is damped.
        scaled = jac * scale[:, None]
        normal = scaled.T @ scaled
        diag = jnp.diag(normal)
        lam = jnp.maximum(damping, LEAST_DAMPING)
        step = -solve(normal + lam * jnp.diag(diag + 1e-12 * jnp.max(diag)),
                      scaled.T @ (scale * r))
        return jnp.where(jnp.isfinite(step), step, 0.0), False

    dx, _ = jax.lax.while_loop(lambda c: c[1], damped,
                               (jnp.where(jnp.isfinite(newton), newton, 0.0), damping > 0))
    return dx


def model_at(model, x, n):
    """The Jacobian model (m, m) of a `tension_model` (jac0, slopes, t0) at x (m,), n = 3N: a
    contraction (one matrix product under `vmap`), not a broadcast sum, which would build a
    (C, m, m) array per member and step."""
    jac0, slopes, t0 = model
    return jac0 + jnp.einsum("c,cij->ij", x[n:] - t0, slopes)


def model_times(model, x, n, v):
    """`model_at`(model, x, n) v (m,) without forming the matrix."""
    jac0, slopes, t0 = model
    return matvec(jac0, v) + jnp.einsum("c,cij,j->i", x[n:] - t0, slopes, v)


def secant_update(correction, jac_ds, ds, dg):
    """Broyden's rank-one update of a Jacobian J after a step ds that changed G by dg,
    J + (dg − J ds) dsᵀ / (dsᵀ ds), applied to a correction of J (m, m) (J minus a model
    that is not updated) from J ds (m,); kept for a vanishing step."""
    norm2 = jnp.sum(ds * ds)
    usable = norm2 > 0
    update = (dg - jac_ds)[:, None] * ds[None, :] / jnp.where(usable, norm2, 1.0)
    return jnp.where(usable, correction + update, correction)
