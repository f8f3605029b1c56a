"""Kinematics of the chain of constant-curvature subsegments (paper eqs. 5-20, corrected as
described in docs/model.md).

Generalized coordinates `q` have shape (N, 3): per subsegment (β, γ, ε) — two curvatures in 1/m
and the twist in rad. Subsegment i maps frame i-1 to frame i by

    R_lcl = exp(hat(L0 (-γ, β, 0))) · Rz(ε),      p_lcl = (L0² a β, L0² a γ, L0 s),

with s = sin θ/θ, a = (1 - cos θ)/θ², θ² = L0² (β² + γ²). This equals the paper's
Rz(φ) Ry(θ) Rz(ε - φ) with a right-handed Ry (eq. 9 has the sign of Ry misprinted), and it is an
entire function of q: no k = |κ| or φ = atan2(γ, β) is ever computed.

The partial angular velocities are the true ones, ω_k = vee(∂R/∂q_k Rᵀ) (not eq. 12, which is
exact only in the plane). For the serial chain they take the form of a geometric Jacobian: the
coordinate (k, c) rotates every disk i >= k about the axis `joint_angular[k, :, c]` (base frame)
through the pivot p_k, and translates them by `joint_linear[k, :, c]`.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from . import _vec3 as v3
from ._arcs import arc_coefficients


def hat(w: jax.Array) -> jax.Array:
    """Skew matrix of a vector, (..., 3) -> (..., 3, 3), with hat(w) x = w × x."""
    z = jnp.zeros_like(w[..., 0])
    return jnp.stack(
        [
            jnp.stack([z, -w[..., 2], w[..., 1]], -1),
            jnp.stack([w[..., 2], z, -w[..., 0]], -1),
            jnp.stack([-w[..., 1], w[..., 0], z], -1),
        ],
        -2,
    )


def vee(m: jax.Array) -> jax.Array:
    """Inverse of `hat` for the skew part of a (..., 3, 3) matrix."""
    return 0.5 * jnp.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1
    )


def _columns(*cols: jax.Array) -> jax.Array:
    """Matrix (..., 3, 3) from three column vectors (..., 3)."""
    return jnp.stack(cols, -1)


def local_position(q: jax.Array, length: jax.Array) -> jax.Array:
    """Arc end point in the proximal frame, (..., 3) m, for q (..., 3) and L0 (...)."""
    beta, gamma = q[..., 0], q[..., 1]
    s, a, _, _ = arc_coefficients(length**2 * (beta**2 + gamma**2))
    l2a = length**2 * a
    return jnp.stack([l2a * beta, l2a * gamma, length * s], -1)


def local_transform(q: jax.Array, length: jax.Array, coefficients=None):
    """Local pose of each subsegment and its derivatives with respect to its own coordinates.

    **Arguments:** `q` (N, 3) [(β, γ, ε)], `length` (N,) m; `coefficients`: the
    `arc_coefficients` of θ² = L0²(β² + γ²) (`arc_angle_squared`) if the caller has them.

    **Returns:** `(R, p, w, dp)`: rotations R_lcl (N, 3, 3); positions p_lcl (N, 3) m; local
    partial angular velocities `w` (N, 3, 3) with `w[i, :, c]` = vee(∂R_lcl/∂q_c R_lclᵀ) in frame
    i-1 (rad per unit of q_c); local partial linear velocities `dp` (N, 3, 3) = ∂p_lcl/∂q_c.
    """
    beta, gamma, eps = q[..., 0], q[..., 1], q[..., 2]
    L = length
    # Rotation vector w = L (-γ, β, 0); everything below is written out in its components.
    wx, wy = -L * gamma, L * beta
    theta2 = arc_angle_squared(q, L)
    s, a, b, da = arc_coefficients(theta2) if coefficients is None else coefficients
    zero = jnp.zeros_like(beta)
    # exp(hat(w)) = I + s W + a W², with W² = w wᵀ - θ² I.
    e0 = jnp.stack([1 - a * wy * wy, a * wx * wy, -s * wy], -1)
    e1 = jnp.stack([a * wx * wy, 1 - a * wx * wx, s * wx], -1)
    e2 = jnp.stack([s * wy, -s * wx, 1 - a * theta2], -1)
    ce, se = jnp.cos(eps)[..., None], jnp.sin(eps)[..., None]
    rot = _columns(ce * e0 + se * e1, ce * e1 - se * e0, e2)
    pos = jnp.stack([L * a * wy, -L * a * wx, L * s], -1)
    # Left Jacobian J_l = I + a W + b W²: ∂exp/∂w_m · expᵀ = hat(J_l e_m).
    omega_beta = L[..., None] * jnp.stack([b * wx * wy, 1 - b * wx * wx, a * wx], -1)
    omega_gamma = -L[..., None] * jnp.stack([1 - b * wy * wy, b * wx * wy, -a * wy], -1)
    w_partial = _columns(omega_beta, omega_gamma, e2)
    # ∂p/∂(β, γ) with ds/dθ² = (b - a)/2 and da/dθ²; the twist does not move the arc end.
    L2 = L * L
    ds = 0.5 * (b - a)
    dxb = L2 * (a + 2 * L2 * beta * beta * da)
    dxg = 2 * L2 * L2 * da * beta * gamma
    dyg = L2 * (a + 2 * L2 * gamma * gamma * da)
    dzb = 2 * L2 * L * ds * beta
    dzg = 2 * L2 * L * ds * gamma
    dp = _columns(jnp.stack([dxb, dxg, dzb], -1), jnp.stack([dxg, dyg, dzg], -1),
                  jnp.stack([zero, zero, zero], -1))
    return rot, pos, w_partial, dp


def arc_angle_squared(q: jax.Array, length: jax.Array) -> jax.Array:
    """θ² (N,) of each subsegment's arc, θ = L0 √(β² + γ²) rad (as `local_transform` has it)."""
    wx, wy = -length * q[..., 1], length * q[..., 0]
    return wx * wx + wy * wy


class Kinematics(eqx.Module):
    """Poses of all disks and the chain's partial velocities, all in the base frame.

    - `rotations` (N+1, 3, 3): R_i, with R_0 = I (the base).
    - `positions` (N+1, 3) m: disk centres p_i, with p_0 = 0.
    - `joint_angular` (N, 3, 3): Ω[k-1, :, c], the partial angular velocity of every disk i >= k
      with respect to coordinate (k, c); zero for i < k.
    - `joint_linear` (N, 3, 3): A[k-1, :, c] = R_{k-1} ∂p_lcl,k/∂q_{k,c}. A point x fixed to disk
      i >= k has partial linear velocity A + Ω × (x - p_k).
    """

    rotations: jax.Array
    positions: jax.Array
    joint_angular: jax.Array
    joint_linear: jax.Array

    @property
    def n_disks(self) -> int:
        return self.joint_angular.shape[0]


def forward_kinematics(q: jax.Array, length: jax.Array) -> Kinematics:
    """Disk poses and partial velocities for coordinates q (N, 3) and lengths (N,) m
    (eqs. 13-14)."""
    rot_lcl, pos_lcl, w_lcl, dp_lcl = local_transform(q, length)
    n = q.shape[0]
    # The serial product is unrolled: N is static and small, and XLA fuses the 3x3 products
    # far better than it runs a scan's loop.
    rots = [rot_lcl[0]]
    for i in range(1, n):
        rots.append(v3.matmul(rots[-1], rot_lcl[i]))
    rotations = jnp.stack([jnp.eye(3, dtype=q.dtype)] + rots)
    prox = rotations[:-1]
    steps = v3.matvec(prox, pos_lcl)
    positions = jnp.concatenate([jnp.zeros((1, 3), q.dtype), jnp.cumsum(steps, axis=0)])
    joint_angular = v3.matmul(prox, w_lcl)
    joint_linear = v3.matmul(prox, dp_lcl)
    return Kinematics(rotations, positions, joint_angular, joint_linear)


def partial_velocities(kin: Kinematics) -> tuple[jax.Array, jax.Array]:
    """Partial linear and angular velocities of every disk centre (eq. 2).

    **Returns:** `(v, w)`, each (N, N, 3, 3): `v[i-1, k-1, c, :]` = ∂ṗ_i/∂q̇_{k,c} (m per unit of
    q̇) and `w[i-1, k-1, c, :]` = ∂ω_i/∂q̇_{k,c}, zero where k > i.
    """
    n = kin.n_disks
    p = kin.positions[1:]
    lower = jnp.tril(jnp.ones((n, n), dtype=p.dtype))[:, :, None, None]  # [i, k]: k <= i
    omega = jnp.swapaxes(kin.joint_angular, -1, -2)  # (k, c, xyz)
    lin = jnp.swapaxes(kin.joint_linear, -1, -2)
    rel = p[:, None, :] - p[None, :, :]  # p_i - p_k, (i, k, 3)
    v = lin[None] + v3.cross(omega[None], rel[:, :, None, :])
    w = jnp.broadcast_to(omega[None], (n, n, 3, 3))
    return v * lower, w * lower


def generalized_forces_from_wrenches(
    kin: Kinematics, forces: jax.Array, moments: jax.Array
) -> jax.Array:
    """Generalized forces Q (N, 3) of forces (N, 3) N at the disk centres and moments (N, 3) N m.

    Q_{k,c} = Σ_i v_{i,(k,c)}·F_i + ω_{i,(k,c)}·M_i (eq. 51), evaluated in O(N) by summing the
    wrench on the distal part of the chain about each pivot p_k. Units: N m² for the curvature
    coordinates, N m for the twist.
    """
    p = kin.positions[1:]
    # Reverse cumulative sums: the total wrench on disks k..N.
    f_dist = jnp.cumsum(forces[::-1], axis=0)[::-1]
    m_origin = jnp.cumsum((moments + v3.cross(p, forces))[::-1], axis=0)[::-1]
    m_pivot = m_origin - v3.cross(p, f_dist)
    return v3.tmatvec(kin.joint_linear, f_dist) + v3.tmatvec(kin.joint_angular, m_pivot)
