"""Inertia of the disks: inertia tensors in the base frame and the generalized mass matrix
M_wgt(q) of Kane's equations (paper eqs. 23, 44, 48)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from . import _vec3 as v3
from ._kinematics import Kinematics, forward_kinematics
from ._robot import Robot


def disk_inertias(robot: Robot, kin: Kinematics) -> jax.Array:
    """Inertia tensors I_i = R_i diag(Ixx, Ixx, Izz) R_iᵀ (eq. 23) in the base frame, (N, 3, 3)."""
    rot = kin.rotations[1:]
    diag = jnp.stack(
        [robot.disk_inertia_radial, robot.disk_inertia_radial, robot.disk_inertia_axial], -1
    )
    return jnp.einsum("nab,nb,ncb->nac", rot, diag, rot)


def mass_matrix_from(robot: Robot, kin: Kinematics, v: jax.Array, w: jax.Array) -> jax.Array:
    """M_wgt (3N, 3N) from the partial velocities (eq. 48 with eq. 44). Units follow q: kg m⁴
    between two curvatures, kg m² between two twists."""
    n = v.shape[0]
    jv = v.reshape(n, 3 * n, 3)  # [disk, coordinate 3k + c, xyz]
    jw = w.reshape(n, 3 * n, 3)
    rot = kin.rotations[1:]
    body = jnp.sum(jw[:, :, :, None] * rot[:, None, :, :], axis=2)  # R_iᵀ ω_{i,k}: body frame
    inertia = jnp.stack(
        [robot.disk_inertia_radial, robot.disk_inertia_radial, robot.disk_inertia_axial], -1
    )
    # M = Gᵀ G with G stacking √m v and √I (body-frame ω): one (6N x 3N) product, no
    # small per-disk contractions.
    g = jnp.concatenate(
        [jnp.sqrt(robot.disk_mass)[:, None, None] * jv, jnp.sqrt(inertia)[:, None, :] * body],
        axis=-1,
    )  # (N, 3N, 6)
    g = jnp.swapaxes(g, 0, 1).reshape(3 * n, 6 * n)
    m = g @ g.T
    return 0.5 * (m + m.T)  # exact symmetry for Cholesky


def mass_matrix_composite(robot: Robot, kin: Kinematics) -> jax.Array:
    """M_wgt (3N, 3N) by composite inertias, equal to `mass_matrix_from` without the O(N²)
    partial velocities.

    Coordinate (k, c) moves disks i >= k with the twist ξ = (Ω, v_O) about the base origin,
    v_O = A − Ω × p_k (`Kinematics`). With Φ_i the spatial inertia of disk i about the origin
    (ξ_aᵀ Φ_i ξ_b = m (v_a + ω_a × p_i)·(v_b + ω_b × p_i) + ω_a·I_i ω_b), M_(k,c),(l,d) =
    ξ_kcᵀ Φc_max(k,l) ξ_ld with Φc_j = Σ_{i>=j} Φ_i: one reverse cumulative sum of the disks'
    (J_O = I + m(|p|² − p pᵀ), m p, m), one (3N x 6)(6 x 3N) product.
    """
    n = kin.joint_angular.shape[0]
    rot = kin.rotations[1:]
    p = kin.positions[1:]
    m = robot.disk_mass
    diag = jnp.stack(
        [robot.disk_inertia_radial, robot.disk_inertia_radial, robot.disk_inertia_axial], -1)
    inertia = jnp.sum(rot[:, :, None, :] * diag[:, None, None, :] * rot[:, None, :, :], -1)
    eye = jnp.eye(3, dtype=p.dtype)
    j_origin = inertia + m[:, None, None] * (v3.dot(p, p)[:, None, None] * eye
                                             - p[:, :, None] * p[:, None, :])
    per_disk = jnp.concatenate([j_origin.reshape(n, 9), m[:, None] * p, m[:, None]], axis=1)
    comp = jnp.cumsum(per_disk[::-1], axis=0)[::-1]  # row j: Σ_{i >= j}
    j_c, h_c, m_c = comp[:, :9].reshape(n, 3, 3), comp[:, 9:12], comp[:, 12]
    om = jnp.swapaxes(kin.joint_angular, -1, -2)  # (k, c, xyz)
    v_o = jnp.swapaxes(kin.joint_linear, -1, -2) - v3.cross(om, p[:, None, :])
    f_om = v3.matvec(j_c[:, None], om) + v3.cross(h_c[:, None], v_o)  # Φc_k ξ_kc
    f_v = m_c[:, None, None] * v_o - v3.cross(h_c[:, None], om)
    xi = jnp.concatenate([om, v_o], -1).reshape(3 * n, 6)
    phi_xi = jnp.concatenate([f_om, f_v], -1).reshape(3 * n, 6)
    prod = xi @ phi_xi.T  # [(k, c), (l, d)] = ξ_kcᵀ Φc_l ξ_ld: M above the diagonal blocks
    blk = np.repeat(np.arange(n), 3)
    upper = blk[:, None] < blk[None, :]
    lower = blk[:, None] > blk[None, :]
    return jnp.where(upper, prod, jnp.where(lower, prod.T, 0.5 * (prod + prod.T)))


def mass_matrix(robot: Robot, q: jax.Array) -> jax.Array:
    """Generalized mass matrix M_wgt(q), (3N, 3N), row/column index 3(k-1) + c for (k, c)."""
    return mass_matrix_composite(robot, forward_kinematics(q, robot.segment_length))

