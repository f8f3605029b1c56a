"""Velocities and velocity-product accelerations of the disks along a rate q̇ (the kinematic
half of Kane's equations, paper eqs. 2 and 43), by the O(N) serial recursion."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from . import _vec3 as v3
from ._arcs import arc_coefficients, arc_second_derivatives
from ._kinematics import Kinematics, arc_angle_squared, local_transform, partial_velocities
from ._robot import Robot


def disk_velocities(kin: Kinematics, qd: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Linear (N, 3) m/s and angular (N, 3) rad/s velocities of the disks for rates qd (N, 3)."""
    v, w = partial_velocities(kin)
    return jnp.einsum("ikcx,kc->ix", v, qd), jnp.einsum("ikcx,kc->ix", w, qd)


def shift_down(x: jax.Array) -> jax.Array:
    """Rows (N, ...) -> (0, x_1, ..., x_{N-1}): the value at the proximal disk."""
    return jnp.concatenate([jnp.zeros_like(x[:1]), x[:-1]], axis=0)


def local_rates(q, qd, length, w_lcl, dp_lcl, coefficients=None):
    """Rates of each subsegment's own arc along q̇, in its proximal frame, (N, 3) each:
    ω_rel = w q̇, ṗ_lcl = (∂p_lcl/∂q) q̇, and their derivatives at q̈ = 0, ω̇⁰_rel and p̈⁰_lcl.

    With the rotation vector w = L0 (−γ, β, 0), ẇ = L0 (−γ̇, β̇, 0), c = w·ẇ and
    ω_rel = J_l(w) ẇ + e₂ ε̇ (J_l = I + a W + b W², e₂ = exp(W) ẑ):
    ω̇⁰_rel = 2c (a' w × ẇ + b' (c w − θ² ẇ)) + b (|ẇ|² w − c ẇ) + ε̇ (J_l ẇ) × e₂, and with
    p_lcl = L0 (a w_y, −a w_x, s): ṗ = L0 (ȧ w_y + a ẇ_y, −ȧ w_x − a ẇ_x, ṡ),
    p̈⁰ = L0 (ä w_y + 2ȧ ẇ_y, −ä w_x − 2ȧ ẇ_x, s̈), ȧ = 2c a', ä = 4c² a'' + 2|ẇ|² a',
    s' = (b − a)/2, s'' = (b' − a')/2. (Hand-written: forward mode through `local_transform`
    costs ~4x the transform itself on XLA:CPU.) `coefficients`: the `arc_coefficients` of θ²
    if the caller has them (`chain_motion` shares them with `local_transform`).
    """
    beta, gamma = q[..., 0], q[..., 1]
    bd, gd, ed = qd[..., 0], qd[..., 1], qd[..., 2]
    L = length
    wx, wy = -L * gamma, L * beta
    wxd, wyd = -L * gd, L * bd
    theta2 = arc_angle_squared(q, L)
    if coefficients is None:
        coefficients = arc_coefficients(theta2)
    s, a, b, da = coefficients
    db, dda = arc_second_derivatives(theta2, coefficients)
    c = wx * wxd + wy * wyd
    wd2 = wxd * wxd + wyd * wyd
    w_rel = v3.matvec(w_lcl, qd)
    p_rel = v3.matvec(dp_lcl, qd)
    bend = w_lcl[..., :, 0] * bd[..., None] + w_lcl[..., :, 1] * gd[..., None]  # J_l ẇ
    e2 = w_lcl[..., :, 2]
    zero = jnp.zeros_like(wx)
    w = jnp.stack([wx, wy, zero], -1)
    wd = jnp.stack([wxd, wyd, zero], -1)
    w_x_wd = jnp.stack([zero, zero, wx * wyd - wy * wxd], -1)
    dw_rel = (2.0 * c[..., None] * (da[..., None] * w_x_wd
                                    + db[..., None] * (c[..., None] * w - theta2[..., None] * wd))
              + b[..., None] * (wd2[..., None] * w - c[..., None] * wd)
              + ed[..., None] * v3.cross(bend, e2))
    a_dot = 2.0 * c * da
    a_ddot = 4.0 * c * c * dda + 2.0 * wd2 * da
    s_ddot = 4.0 * c * c * 0.5 * (db - da) + 2.0 * wd2 * 0.5 * (b - a)
    dp_rel = L[..., None] * jnp.stack(
        [a_ddot * wy + 2.0 * a_dot * wyd, -a_ddot * wx - 2.0 * a_dot * wxd, s_ddot], -1)
    return w_rel, p_rel, dw_rel, dp_rel


def chain_motion(q: jax.Array, qd: jax.Array, length: jax.Array):
    """Poses, velocities and accelerations at q̈ = 0 of all disks, by the serial recursion.

    **Returns:** `(kin, vel, omega, acc0, alpha0)`: the `Kinematics` at q (identical to
    `forward_kinematics`), disk velocities ṗ_i and angular velocities ω_i (N, 3), and the
    velocity-product accelerations p̈⁰_i and α⁰_i = vee(R̈_i R_iᵀ) at q̈ = 0 (N, 3), base frame.

    With u_k = R_{k-1} w_k q̇_k (the relative angular velocity of subsegment k) and
    s_k = R_{k-1} p_lcl,k: ω_i = Σ_{k<=i} u_k, p_i = Σ s_k, and at q̈ = 0
    α⁰_i = Σ ω_{k-1} × u_k + R_{k-1} ẇ_k q̇_k, ṗ_i = Σ ṡ_k with
    ṡ_k = ω_{k-1} × s_k + R_{k-1} ṗ_lcl,k,
    p̈⁰_i = Σ α⁰_{k-1} × s_k + ω_{k-1} × (ṡ_k + R_{k-1} ṗ_lcl,k) + R_{k-1} p̈⁰_lcl,k, where only
    the local terms (ẇ_k q̇_k, ṗ_lcl, p̈⁰_lcl: derivatives of the subsegment's own arc along q̇)
    need derivatives of the arc (`local_rates`). Equal to the second directional derivative of
    the pose chain along q̇ (what nested `jax.jvp` of `forward_kinematics` gives) without
    differentiating the serial product of rotations, which was most of the cost of `kane_state`.
    """

    coefficients = arc_coefficients(arc_angle_squared(q, length))  # shared by both
    rot_lcl, pos_lcl, w_lcl, dp_lcl = local_transform(q, length, coefficients)
    w_rel, p_rel, dw_rel, dp_rel = local_rates(q, qd, length, w_lcl, dp_lcl, coefficients)
    n = q.shape[0]
    # Prefix products R_i = R_lcl,1 ⋯ R_lcl,i in ceil(log2 N) batched steps (Hillis–Steele:
    # P_i <- P_{i-d} P_i), not N - 1 dependent 3x3 products: fewer, larger kernels.
    rots = rot_lcl
    eye = jnp.eye(3, dtype=q.dtype)
    d = 1
    while d < n:
        prev = jnp.concatenate([jnp.broadcast_to(eye, (d, 3, 3)), rots[:-d]], axis=0)
        rots = v3.matmul(prev, rots)
        d *= 2
    rotations = jnp.concatenate([eye[None], rots], axis=0)
    prox = rotations[:-1]
    joint_angular = v3.matmul(prox, w_lcl)
    joint_linear = v3.matmul(prox, dp_lcl)
    # One batched rotation of all local vectors into the base frame.
    local_vectors = jnp.stack([pos_lcl, w_rel, p_rel, dw_rel, dp_rel], axis=1)  # (N, 5, 3)
    base = v3.matvec(prox[:, None], local_vectors)
    s, u, sp, sdw, sdp = (base[:, j] for j in range(5))
    steps_omega = jnp.cumsum(jnp.stack([s, u], axis=1), axis=0)
    positions_steps, omega = steps_omega[:, 0], steps_omega[:, 1]
    omega_prev = shift_down(omega)
    s_dot = v3.cross(omega_prev, s) + sp
    rates = jnp.cumsum(jnp.stack([s_dot, v3.cross(omega_prev, u) + sdw], axis=1), axis=0)
    vel, alpha0 = rates[:, 0], rates[:, 1]
    s_ddot = (v3.cross(shift_down(alpha0), s) + v3.cross(omega_prev, s_dot + sp) + sdp)
    acc0 = jnp.cumsum(s_ddot, axis=0)
    positions = jnp.concatenate([jnp.zeros((1, 3), q.dtype), positions_steps])
    kin = Kinematics(rotations, positions, joint_angular, joint_linear)
    return kin, vel, omega, acc0, alpha0


def segment_rates_from(robot: Robot, kin: Kinematics, f: jax.Array, vel: jax.Array,
                       omega: jax.Array) -> jax.Array:
    """ḋ (N, C) m/s of the cable segments: f_ij·(u_ij − u_(i-1)j), u the hole velocities
    ṗ_i + ω_i × R_i r_j (the base holes are fixed)."""
    arms = v3.matvec(kin.rotations[1:, None], robot.hole_vectors[None])  # (N, C, 3)
    hole = vel[:, None, :] + v3.cross(omega[:, None, :], arms)
    return v3.dot(f, hole - shift_down(hole))

