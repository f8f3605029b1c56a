"""Cheap analytic approximation of the Jacobian of Kane's accelerations, for the Newton
matrices of implicit integrators (`jacobian_blocks`)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ._cables import cable_segments, cable_wrenches, contact_angles, friction_tensions
from ._forces import disk_wrenches
from ._friction import sliding_rates
from ._inertia import disk_inertias
from ._kane import damping_forces, kane_state
from ._kinematics import (
    Kinematics,
    forward_kinematics,
    generalized_forces_from_wrenches,
    partial_velocities,
    vee,
)
from ._linalg import cholesky_solve, cholesky_upper
from ._options import ModelOptions, model_options
from ._robot import Robot


def segment_length_jacobian(robot: Robot, kin: Kinematics, v: jax.Array, w: jax.Array,
                            f: jax.Array) -> jax.Array:
    """D = ∂d/∂q (N, C, 3N): how each cable segment's length changes with the coordinates.

    ḋ_ij = f_ij·(u_ij − u_(i-1)j) with u the velocity of the hole (v_i + ω_i × R_i r_j); it is
    also the cables' virtual work: Q_cable = −Σ_ij T_ij ∂d_ij/∂q.
    """
    n, c = f.shape[0], f.shape[1]
    arms = jnp.einsum("nab,cb->nca", kin.rotations[1:], robot.hole_vectors)  # (N, C, 3)
    hole = v[:, :, :, None, :] + jnp.cross(w[:, :, :, None, :], arms[:, None, None, :, :])
    prev = jnp.concatenate([jnp.zeros_like(hole[:1]), hole[:-1]], axis=0)  # base hole is fixed
    dmat = jnp.einsum("ijx,ikcjx->ijkc", f, hole - prev)
    return dmat.reshape(n, c, 3 * n)


def tension_sensitivity(robot: Robot, seg: jax.Array, eta: jax.Array, s: jax.Array) -> jax.Array:
    """∂T_k/∂s_i (N, N-1, C) of the exact friction tensions: with
    T_k = T_app Π_{i<k} (1 + s_i t_i)/(1 − s_i t_i), ∂T_k/∂s_i = T_k 2 t_i/(1 − s_i² t_i²) for
    k > i, 0 otherwise. `seg` (N, C) tensions; `eta`, `s` (N-1, C)."""
    n = seg.shape[0]
    t = jnp.tanh(0.5 * robot.friction_coefficient * eta) * robot.contact_mask
    st = s * t
    dlog = 2.0 * t / (1.0 - st * st)  # (N-1, C): ∂ log T_k / ∂ s_i for every k > i
    # distal[k, i] = 1 if segment row k lies distal of contact row i (k >= i + 1).
    distal = jnp.asarray(np.tri(n, n - 1, -1))
    return seg[:, None, :] * distal[:, :, None] * dlog[None, :, :]


def distal_sum(robot: Robot) -> jax.Array:
    """(N-1, N, C) 0/1: ∂ḋ_dsk,i/∂ḋ_k, contact row i sums the segment rates distal of it."""
    n = robot.n_disks
    distal = jnp.asarray(np.tri(n, n - 1, -1))
    return distal.T[:, :, None] * robot.segment_mask[None, :, :]


def friction_damping_matrix(robot: Robot, dmat: jax.Array, seg: jax.Array, eta: jax.Array,
                            s: jax.Array, slope: jax.Array) -> jax.Array:
    """C_fric = −∂Q_cable/∂q̇ (3N, 3N) of the dynamic friction at fixed q.

    `dmat` (N, C, 3N) from `segment_length_jacobian`; `seg` (N, C) tensions; `eta`, `s` (N-1, C);
    `slope` (N-1, C) = ∂s/∂ḋ_dsk (1/ḋ_sat inside the band, 0 where saturated); see
    `tension_sensitivity`. (For the "stiction" law the same form with `slope` = ∂s/∂ζ ∂ζ̇/∂ḋ_dsk
    is the presliding stiffness, `PreslidingCoupling`.)
    """
    b = tension_sensitivity(robot, seg, eta, s)
    wmat = jnp.einsum("kic,ic,ilc->ckl", b, slope, distal_sum(robot))  # (C, N, N)
    return jnp.einsum("kca,ckl,lcb->ab", dmat, wmat, dmat)


def velocity_damping_matrix(robot: Robot, kin: Kinematics, qd: jax.Array, applied: jax.Array,
                            options: ModelOptions) -> tuple[jax.Array, jax.Array]:
    """C = −∂Q/∂q̇ (3N, 3N) at fixed q: Kelvin–Voigt damping (if `options.damping`) plus, for
    a `rate_dependent` friction law, the slope of its friction factors (`factor_slope`, 1/ḋ_sat
    inside the band, `friction_damping_matrix`; zero where saturated).

    `kin` at q; `qd` (N, 3); `applied` (C,) N, non-negative. Returns (C, s) with s (N-1, C) the
    friction factors at (q, q̇) (zeros without friction).
    """
    n3 = 3 * robot.n_disks
    if options.damping:
        damp = jnp.diag(-damping_forces(robot, jnp.ones_like(qd)).reshape(n3))
    else:
        damp = jnp.zeros((n3, n3), qd.dtype)
    law = options.friction
    if not law.rate_dependent:  # no friction, or a state's ("stiction": no viscous band)
        return damp, jnp.zeros((robot.n_disks - 1, robot.n_cables), qd.dtype)
    v, w = partial_velocities(kin)
    f, _ = cable_segments(robot, kin)
    eta = contact_angles(f)
    dmat = segment_length_jacobian(robot, kin, v, w, f)
    seg_rate = jnp.einsum("ijk,k->ij", dmat, qd.reshape(n3))
    s, slope = law.factor_slope(robot, sliding_rates(robot, seg_rate))
    seg = friction_tensions(robot, applied, eta, s, None)
    return damp + friction_damping_matrix(robot, dmat, seg, eta, s, slope), s


def jacobian_blocks(
    robot: Robot,
    q: jax.Array,
    qd: jax.Array,
    tensions: jax.Array,
    options: ModelOptions | None = None,
    *,
    friction_state: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array]:
    """Approximation of ∂q̈/∂q and ∂q̈/∂q̇ (3N, 3N each) for implicit solvers' Newton steps.

    ∂q̈/∂q ≈ M⁻¹ ∂(Q_static − M q̈)/∂q at fixed q̈ = q̈(q, q̇), with Q_static = −K q + gravity +
    cables (friction factor s frozen) + external loads; both are O(N) wrench evaluations
    (M(q) q̈ is the generalized force of the inertial wrench of the accelerations J q̈), so the
    forward-mode Jacobian over q is cheap. ∂q̈/∂q̇ ≈ −M⁻¹(C_damp + C_fric), analytic
    (Kelvin–Voigt and the 1/ḋ_sat slope of the friction). Dropped: the velocity-product terms
    and ∂s/∂q, small beside the stiff elastic and friction terms at the speeds of this robot.
    It only steers Newton's iterations; the residual they drive to zero is the exact equation
    of motion. `options` and `friction_state` as in `kane_state`
    (the "stiction" law's presliding state is held fixed: its coupling is not in the blocks).
    """
    options = model_options(options)
    load = options.load
    friction_iterations = options.friction_iterations
    length = robot.segment_length
    applied = jnp.maximum(jnp.asarray(tensions, dtype=q.dtype), 0.0)
    state = kane_state(robot, q, qd, tensions, options, friction_state=friction_state)
    qdd = jax.lax.stop_gradient(state.accelerations())
    mass = state.mass_matrix
    n3 = mass.shape[0]
    damp, s = velocity_damping_matrix(robot, state.kinematics, qd, applied, options)
    if options.friction.state_size:  # s is the state's, not a function of the rates
        s = state.friction_factor

    def static_force(x):
        # Q_static(x) − M(x) q̈: the inertial wrench of accelerations J(x) q̈ comes from one
        # forward-mode pass of the kinematics (a_i = ∂p_i/∂q q̈, α_i = vee(∂R_i/∂q q̈ R_iᵀ)).
        kx, dk = jax.jvp(lambda z: forward_kinematics(z, length), (x,), (qdd,))
        rot = kx.rotations[1:]
        alpha = vee(jnp.einsum("nab,ncb->nac", dk.rotations[1:], rot))
        fx, _ = cable_segments(robot, kx)
        ex = contact_angles(fx)
        tx = friction_tensions(robot, applied, ex, s, friction_iterations)
        fc, mc = cable_wrenches(robot, kx, fx, tx)
        inertia = disk_inertias(robot, kx)
        forces, moments = disk_wrenches(robot, fc, mc, load)
        forces = forces - robot.disk_mass[:, None] * dk.positions[1:]
        moments = moments - jnp.einsum("iab,ib->ia", inertia, alpha)
        return generalized_forces_from_wrenches(kx, forces, moments) - robot.stiffness * x

    stiff = -jax.jacfwd(static_force)(q).reshape(n3, n3)
    factor = cholesky_upper(mass)
    a_q = -cholesky_solve(factor, stiff)
    a_qd = -cholesky_solve(factor, damp)
    return a_q, a_qd

