"""Statics with friction history: a sequence of applied tensions solved quasi-statically with the
contacts' friction state carried from one equilibrium to the next (`solve_statics_history`).

`solve_statics` takes the friction factor s of every contact as given (a bound or a value in
[-1, 1]). Which s a real robot holds depends on how it got there: a contact that slid while the
tension rose holds the loading bound, one that has not slid since keeps what it had. Here the
friction state ζ of the "stiction" law (`_model._stiction`, the elasto-plastic law) is an
unknown of each equilibrium, with the law's increment between two equilibria (the law is
rate-independent, so its rate equation holds for increments, taken implicitly):

    Q(q_k; T_k, s(ζ_k)) = 0,
    ζ_k − ζ_{k−1} = F_c/(δ F_0 β) Δd (1 − w(ζ_k/β, Δd)),    Δd = d_dsk(q_k) − d_dsk(q_{k−1}),

with d_dsk the cable length distal of each disk and w = α(|r|) max(sign(Δd) r, 0) the law's
hardening (stick fraction `Robot.stick_fraction`): inside the stick region the increment is
elastic, so an increment and its reverse cancel. This is the quasi-static limit of the dynamics
with that law (no inertia, no damping), so a slow tension history gives the same rest states in
both. Each equilibrium is a Newton solve in (q, ζ) from the previous one: its step limited, the
states of every trial settled on their own increment law (a scalar solve per contact) and the
step halved until the residual falls, because a contact that switches between sticking and
sliding makes plain Newton cycle. The whole sequence is one compiled `lax.scan`.

Derivatives (forward and reverse mode, with respect to the robot, the tensions and the start)
are implicit row by row: with F(x_k; x_{k−1}, T_k, θ) = 0 the equations of row k,
dx_k = −(∂F/∂x_k)⁻¹ (∂F/∂x_{k−1} dx_{k−1} + ∂F/∂T_k dT_k + ∂F/∂θ dθ), one linear solve per row
with the Jacobian at the solution, instead of the derivative of every Newton iterate (which
is as accurate at a converged row but compiles second derivatives of the residual inside the
loop: ~4x the compile time).
"""

from __future__ import annotations

from functools import partial

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model import (
    Robot,
    Stiction,
    cable_segments,
    check_robot,
    contact_angles,
    contact_angles_at,
    forward_kinematics,
    friction_sign,
    friction_state_from_factor,
    presliding_scale,
    sliding_rates,
    static_forces,
    stiction_factor,
    stiction_rates,
)
from .._validation import any_tracer, check_positive_int, check_tension_batch
from ._entry import solve_statics
from ._residual import angle_scale

#: Newton iterations per equilibrium of `solve_statics_history`, and its tolerance on the
#: residuals in state units (rad for the coordinates, via the elastic stiffness; ζ itself).
HISTORY_MAX_ITERATIONS = 40
HISTORY_TOLERANCE = 1e-10
#: Largest Newton step of the coordinates (rad) per iteration.
HISTORY_MAX_STEP = 0.3
#: Iterations of the contacts' own solve per Newton step (`_settle_states`), and the most
#: halvings of a Newton step.
HISTORY_STATE_ITERATIONS = 30
HISTORY_HALVINGS = 8
#: The law whose increments the history takes: the dynamics' "stiction".
_LAW = Stiction()


class HistorySolution(eqx.Module):
    """The equilibria of `solve_statics_history`, one per row of the tension sequence (K rows).

    - `tensions` (K, C) N; `q` (K, N, 3); `disk_positions` (K, N, 3) m, `tip_position` (K, 3) m.
    - `friction_factor` (K, N-1, C): the s each contact holds (-1 loading .. +1 unloading);
      `friction_state` (K, N-1, C): the "stiction" law's ζ (to start `simulate` from,
      `initial_friction=friction_factor[k]`).
    - `residual` (K,): the largest residual left, in state units (rad, or ζ); `iterations`
      (K,); `success` (K,) bool. Row 0 is the start (`solve_statics` with
      `initial_friction`).
    """

    tensions: jax.Array
    q: jax.Array
    disk_positions: jax.Array
    tip_position: jax.Array
    friction_factor: jax.Array
    friction_state: jax.Array
    residual: jax.Array
    iterations: jax.Array
    success: jax.Array

    @property
    def all_success(self) -> bool:
        return bool(np.all(np.asarray(self.success)))


def _distal_lengths(robot: Robot, q: jax.Array) -> jax.Array:
    """Cable length distal of each disk, (N-1, C) m (the integral of `sliding_rates`)."""
    _, d = cable_segments(robot, forward_kinematics(q, robot.segment_length))
    return sliding_rates(robot, d)


def _contacts(robot: Robot, x, previous, tensions):
    """(q (N, 3), ζ, generalized force (N, 3), segment tensions (N, C) N, η, β, Δd (N-1, C) m)
    at the unknowns x of one equilibrium; `previous` = (distal lengths (N-1, C) m, ζ) of the
    previous equilibrium."""
    n, c = robot.n_disks, robot.n_cables
    q = x[: 3 * n].reshape(n, 3) / angle_scale(robot)
    zeta = x[3 * n :].reshape(n - 1, c)
    # One kinematics pass for the contact angles and the distal lengths.
    f, d = cable_segments(robot, forward_kinematics(q, robot.segment_length))
    eta = contact_angles(f)
    beta = presliding_scale(robot, eta, tensions)
    force, seg = static_forces(robot, q, tensions, stiction_factor(robot, zeta, beta))
    return q, zeta, force, seg, eta, beta, sliding_rates(robot, d) - previous[0]


def _residual(robot: Robot, x, previous, tensions):
    """The equations of one equilibrium in state units: (Q·L0-scale/K, ζ increment law);
    `previous` = (distal lengths (N-1, C) m, ζ) of the previous equilibrium."""
    _, zeta, force, seg, eta, beta, slid = _contacts(robot, x, previous, tensions)
    # The law's rate is homogeneous of degree 1 in the sliding rate: its "rate" for the
    # increment Δd is the increment of ζ.
    increment = stiction_rates(robot, zeta, beta, eta, seg, slid, _LAW.hardening).rate
    r_q = force * angle_scale(robot) / robot.stiffness  # the elastic displacement it would cause
    return jnp.concatenate([r_q.reshape(-1), (zeta - previous[1] - increment).reshape(-1)])


def _elastic(robot, ratio, slide):
    """The hardening w = 0 of a purely elastic increment (`_settle_states`)."""
    return jnp.zeros_like(ratio)


def _settle_states(robot: Robot, x, previous, tensions):
    """x with every contact's ζ solved from its own increment law at x's coordinates (and at
    the capstan limits of x's ζ), a scalar equation per contact in r = ζ/β:

        f(r) = r - r_prev - K (1 - w(r)) = 0,    r_prev = ζ_prev/β,  K = F_c Δd/(δ F_0 β²),

    increasing in r (f' = 1 + K w' >= 1) and with its root between r_prev and sign(Δd) (where
    w = 1), found by Newton safeguarded by bisection on that bracket. Newton on the whole
    system alone cycles: w bends sharply between the stick region and the bound (over
    1 - r_ba of the band) while K is many presliding lengths, and a joint step lands on
    either side of the bend in turn."""
    _, zeta, _, seg, eta, beta, slid = _contacts(robot, x, previous, tensions)
    gain = stiction_rates(robot, zeta, beta, eta, seg, slid, _elastic).rate / beta  # K
    start = previous[1] / beta
    lo = jnp.minimum(start, jnp.sign(slid))
    hi = jnp.maximum(start, jnp.sign(slid))

    def law(r):
        return r - start - gain * (1.0 - _LAW.hardening(robot, r, slid))

    def bisected_newton(_, bracket):
        r, lo, hi = bracket
        f, slope = jax.jvp(law, (r,), (jnp.ones_like(r),))
        lo, hi = jnp.where(f <= 0.0, r, lo), jnp.where(f > 0.0, r, hi)
        newton = r - f / slope
        inside = (newton >= lo) & (newton <= hi)
        return jnp.where(inside, newton, 0.5 * (lo + hi)), lo, hi

    r0 = jnp.clip(zeta / beta, lo, hi)
    r, _, _ = jax.lax.fori_loop(0, HISTORY_STATE_ITERATIONS, bisected_newton, (r0, lo, hi))
    return jnp.concatenate([x[: 3 * robot.n_disks], (r * beta).reshape(-1)])


def _newton(robot: Robot, x0, previous, tensions, max_iterations: int):
    """Newton on `_residual` from x0 (the previous equilibrium), its coordinate step limited
    to `HISTORY_MAX_STEP` rad, each trial's states settled on their own increment law
    (`_settle_states`) and the step halved (up to `HISTORY_HALVINGS` times) until the residual
    falls; returns (x, largest residual, iterations)."""
    n3 = 3 * robot.n_disks

    def settled(x):
        x = _settle_states(robot, x, previous, tensions)
        r = _residual(robot, x, previous, tensions)
        return x, r, jnp.sum(r * r)

    def body(carry):
        x, r, k = carry
        jac = jax.jacfwd(lambda z: _residual(robot, z, previous, tensions))(x)
        step = jnp.linalg.solve(jac, -r)
        largest = jnp.max(jnp.abs(step[:n3]))
        step = step * jnp.minimum(1.0, HISTORY_MAX_STEP / jnp.maximum(largest, 1e-300))
        # Where the contacts switch between sticking and sliding, or the clip of s starts or
        # stops to act, the Jacobian of one side predicts the other badly (a full step can
        # carry a stuck contact across its band and back on the next): the step is halved
        # until the residual falls, else the smallest trial is taken.
        merit = jnp.sum(r * r)

        def shorter(trial):
            fraction, _, _, _ = trial
            return (fraction * 0.5, *settled(x + 0.5 * fraction * step))

        def worse(trial):
            fraction, _, _, trial_merit = trial
            return (trial_merit >= merit) & (fraction > 0.5**HISTORY_HALVINGS)

        # The first trial is the full step (fraction 2 halved; one trace of `settled`).
        start = (jnp.asarray(2.0), x, r, jnp.asarray(jnp.inf))
        _, x, r, _ = jax.lax.while_loop(worse, shorter, start)
        return x, r, k + 1

    def going(carry):
        _, r, k = carry
        return (jnp.max(jnp.abs(r)) > HISTORY_TOLERANCE) & (k < max_iterations)

    r0 = _residual(robot, x0, previous, tensions)
    x, r, k = jax.lax.while_loop(going, body, (x0, r0, jnp.zeros((), jnp.int32)))
    return x, jnp.max(jnp.abs(r)), k


@partial(jax.custom_jvp, nondiff_argnums=(4,))
def _equilibrium(robot: Robot, x0, previous, tensions, max_iterations: int):
    """`_newton`, with the implicit derivative of its solution (module docstring); the
    tangent of the initial guess x0 does not enter (the solution does not depend on it)."""
    return _newton(robot, x0, previous, tensions, max_iterations)


@_equilibrium.defjvp
def _equilibrium_jvp(max_iterations, primals, tangents):
    robot, x0, previous, tensions = primals
    d_robot, _, d_previous, d_tensions = tangents
    x, residual, iterations = _newton(robot, x0, previous, tensions, max_iterations)
    _, d_f = jax.jvp(lambda r, p, t: _residual(r, x, p, t), (robot, previous, tensions),
                     (d_robot, d_previous, d_tensions))
    jac = jax.jacfwd(lambda z: _residual(robot, z, previous, tensions))(x)
    d_x = -jnp.linalg.solve(jac, d_f)
    no_tangent = np.zeros(np.shape(iterations), dtype=jax.dtypes.float0)
    return (x, residual, iterations), (d_x, jnp.zeros_like(residual), no_tangent)


def march(robot: Robot, tensions, q0, zeta0, max_iterations: int):
    """The rows after the first: (q (K, N, 3), ζ (K, N-1, C), residual (K,), iterations (K,))
    for tensions (K, C) from row 0's (q0, ζ0), one Newton solve per row in a `lax.scan`."""
    n = robot.n_disks
    scale = angle_scale(robot)

    def step(carry, t):
        q_prev, zeta_prev = carry
        x0 = jnp.concatenate([(q_prev * scale).reshape(-1), zeta_prev.reshape(-1)])
        previous = (_distal_lengths(robot, q_prev), zeta_prev)  # fixed over the Newton solve
        x, residual, iterations = _equilibrium(robot, x0, previous, t, max_iterations)
        q = x[: 3 * n].reshape(n, 3) / scale
        zeta = x[3 * n :].reshape(zeta_prev.shape)
        return (q, zeta), (q, zeta, residual, iterations)

    _, (q, zeta, residual, iterations) = jax.lax.scan(step, (q0, zeta0), tensions)
    return q, zeta, residual, iterations


@eqx.filter_jit
def _history_from_start(robot: Robot, tensions, s0, q_start, start_converged,
                        max_iterations: int) -> HistorySolution:
    # Everything after row 0's `solve_statics`, as one compiled program (eagerly, each small
    # operation would compile on its own: ~100 compilations on a first call).
    zeta0 = friction_state_from_factor(robot, s0, q_start, tensions[0])
    q, zeta, residual, iterations = march(robot, tensions[1:], q_start, zeta0, max_iterations)
    q = jnp.concatenate([q_start[None], q])
    zeta = jnp.concatenate([zeta0[None], zeta])
    residual = jnp.concatenate([jnp.zeros((1,)), residual])
    iterations = jnp.concatenate([jnp.zeros((1,), jnp.int32), iterations])

    def observe(qk, zk, tk):
        beta = presliding_scale(robot, contact_angles_at(robot, qk), tk)
        positions = forward_kinematics(qk, robot.segment_length).positions[1:]
        return positions, stiction_factor(robot, zk, beta)

    positions, factors = jax.vmap(observe)(q, zeta, tensions)
    converged = (residual <= HISTORY_TOLERANCE) & jnp.all(jnp.isfinite(q), axis=(1, 2))
    converged = converged.at[0].set(start_converged)
    return HistorySolution(tensions=tensions, q=q, disk_positions=positions,
                           tip_position=positions[:, -1], friction_factor=factors,
                           friction_state=zeta, residual=residual, iterations=iterations,
                           success=converged)


def solve_statics_history(robot: Robot, tensions, *, initial_friction=None, q0=None,
                          max_iterations: int = HISTORY_MAX_ITERATIONS) -> HistorySolution:
    """Equilibria along a sequence of applied tensions, each contact's friction carried from
    one equilibrium to the next (the quasi-static "stiction" law; module docstring).

    **Arguments:**
    - `tensions` (K, C) N, K >= 1: the applied tensions in the order they are applied (finite,
      >= 0). Steps much larger than the contacts' presliding (`Robot.presliding_length`) are
      fine: the law is taken implicitly.
    - `initial_friction`: the friction factors at the first row, as `solve_statics`' friction
      (None or "none" = unstressed contacts, "loading", "unloading", a number or an (N-1, C)
      array in [-1, 1]); row 0 is `solve_statics(robot, tensions[0], friction_bound=...)`.
    - `q0`: initial guess of row 0 (as in `solve_statics`).
    - `max_iterations`: Newton iterations per row.

    **Returns:** a `HistorySolution`; read `success` (a row that did not converge says so
    with its `residual`, and the rows after it start from it).

    Traceable (jit, vmap) and differentiable (implicit derivatives, module docstring).
    """
    check_robot(robot)
    # Traced tensions (under jit, e.g. the identification's kernel) are used as they are.
    t = tensions if any_tracer(tensions) else check_tension_batch(robot, tensions)
    check_positive_int("max_iterations", max_iterations)
    s0 = friction_sign(robot, "none" if initial_friction is None else initial_friction)
    start = solve_statics(robot, t[0], friction_bound=s0, q0=q0)
    return _history_from_start(robot, jnp.asarray(t), jnp.asarray(s0), start.q, start.success,
                               int(max_iterations))
