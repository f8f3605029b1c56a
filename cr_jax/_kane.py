"""Kane's equations of motion (paper eqs. 42-48, as corrected in MODEL_NOTES §3-4).

For coordinates q (N, 3) = (β [1/m], γ [1/m], ε [rad]) per subsegment and rates q̇ (N, 3),

    M_wgt(q) q̈ = V_wgt(q, q̇),

    M_kl = Σ_i m_i v_{i,k}·v_{i,l} + ω_{i,k}·I_i ω_{i,l},       I_i = R_i diag(Ixx, Ixx, Izz) R_iᵀ,
    V_k  = Σ_i ω_{i,k}·(M_i − I_i α⁰_i − ω_i × I_i ω_i) + v_{i,k}·(F_i − m_i a⁰_i),

with a⁰, α⁰ the disk accelerations at q̈ = 0 (the velocity-product terms of eq. 43): the second
directional derivative of the pose chain along q̇, a⁰ = p̈ and α⁰ = vee(R̈ Rᵀ) at q̈ = 0, computed
by the serial velocity/acceleration recursion of `chain_motion`. The partial velocities are the
true ones of `partial_velocities` (not eq. 12), which makes these equations identical to
Lagrange's for conservative loads (tested). `kane_state` forms M from composite inertias
(`mass_matrix_composite`, equal to the sum above) and never the O(N²) partial velocities: the
vector field of `simulate` is dominated by the number of small XLA kernels, not by flops.

Active loads (N, 3 generalized or as disk wrenches):

- elastic −K q (`Robot.stiffness`, the gradient of the strain energy, MODEL_NOTES §3);
- Kelvin–Voigt damping −(C_b L0 β̇, C_b L0 γ̇, C_t ε̇) (Rayleigh function
  ½ C_b L0 (β̇² + γ̇²) + ½ C_t ε̇²; equals eqs. 52-54 in the plane);
- gravity m g at the disk centres; external loads (`ExternalLoad`);
- cables with dynamic belt friction: across contact i of cable j the tension changes as
  T_{i+1} = T_i (1 + s t)/(1 − s t), t = tanh(μη/2), with s = sat(ḋ_dsk,i,j / ḋ_sat)
  (eqs. 34-38 with the sign of eq. 37 corrected, MODEL_NOTES §3). ḋ_dsk,i,j is the rate of
  change of cable j's length distal of disk i, the sum of ḋ over segments i+1..tie (eq. 36);
  it is negative while the cable is pulled in, which gives s < 0 ("loading", tension falls
  toward the tip) — the convention of the statics. sat(x) = clip(x, −1, 1) as in eq. 38.

Power bookkeeping (all in W, exact identities of the model, used by the energy outputs):

- actuator power P_cable = −Σ_j T_app,j ℓ̇_j (ℓ_j the cable's path length base→tie);
- the power of the cable wrenches on the disks is Q_cable·q̇ = −Σ_{i,j} T_ij ḋ_ij, so the
  friction power P_fric = Q_cable·q̇ − P_cable = −Σ_{contacts} ΔT · ḋ_dsk ≤ 0 (ΔT = s |F_fr| has
  the sign of ḋ_dsk);
- damping power P_damp = Q_damp·q̇ ≤ 0; external power P_ext = Σ F_ext·ṗ + M_ext·ω.

Then d/dt (T_kin + V_elastic + V_gravity) = P_cable + P_fric + P_damp + P_ext.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._cables import cable_segments, cable_wrenches, contact_angles
from ._cables import segment_tensions_exact, segment_tensions_iterated
from ._forces import ExternalLoad, elastic_energy, gravity_energy
from . import _vec3 as v3
from ._kinematics import (
    _SMALL_THETA2,
    _TERMS,
    Kinematics,
    _series,
    arc_coefficients,
    forward_kinematics,
    generalized_forces_from_wrenches,
    local_transform,
    partial_velocities,
    vee,
)
from ._robot import Robot

FRICTION_LAWS = ("sat", "smooth", "none")
# Half-width of the rounded corner of the "smooth" saturation, in units of ḋ_sat.
SMOOTH_CORNER = 0.1


def saturation(x: jax.Array) -> jax.Array:
    """sat(x) = clip(x, -1, 1) (eq. 38 with x = ḋ/ḋ_sat); 0 at rest, slope 1 inside the band."""
    return jnp.clip(x, -1.0, 1.0)


def smooth_saturation(x: jax.Array, corner: float = SMOOTH_CORNER) -> jax.Array:
    """C¹ version of `saturation`: identical except on 1 - c < |x| < 1 + c, where a parabola
    joins slope 1 to slope 0 (max deviation c/4 at |x| = 1). The kink of clip makes implicit
    solvers' Newton iterations and error estimates stumble every time a contact enters or
    leaves the saturated range."""
    ax = jnp.abs(x)
    lo, hi = 1.0 - corner, 1.0 + corner
    sign = jnp.sign(x)
    mid = sign * (ax - (ax - lo) ** 2 / (4.0 * corner))
    # The linear branch is x itself (not sign·|x|), so the slope at rest is 1, not 0.
    return jnp.where(ax <= lo, x, jnp.where(ax >= hi, sign, mid))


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


def disk_velocities(kin: Kinematics, qd: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Linear (N, 3) m/s and angular (N, 3) rad/s velocities of the disks for rates qd (N, 3)."""
    v, w = partial_velocities(kin)
    return jnp.einsum("ikcx,kc->ix", v, qd), jnp.einsum("ikcx,kc->ix", w, qd)


def _shift_down(x: jax.Array) -> jax.Array:
    """Rows (N, ...) -> (0, x_1, ..., x_{N-1}): the value at the proximal disk."""
    return jnp.concatenate([jnp.zeros_like(x[:1]), x[:-1]], axis=0)


# Series of b' = db/dθ² and a'' = d²a/d(θ²)² (see `arc_coefficients`), same switch and length.
_DB_COEF = [(-1) ** (k + 1) * (k + 1) / math.factorial(2 * k + 5) for k in range(_TERMS)]
_DDA_COEF = [(-1) ** (k + 2) * (k + 2) * (k + 1) / math.factorial(2 * k + 6) for k in range(_TERMS)]


def _arc_second_derivatives(theta2: jax.Array) -> tuple[jax.Array, jax.Array]:
    """b' = db/dθ² = (a − 3b)/(2θ²) and a'' = d²a/d(θ²)² = (s' − 4a')/(2θ²) with s' = (b − a)/2,
    entire in θ² (series below `_SMALL_THETA2`, closed forms above, "double where" as in
    `arc_coefficients`)."""
    small = theta2 < _SMALL_THETA2
    s, a, b, da = arc_coefficients(theta2)
    t2 = jnp.where(small, 1.0, theta2)
    db_big = (a - 3.0 * b) / (2.0 * t2)
    dda_big = (0.5 * (b - a) - 4.0 * da) / (2.0 * t2)
    x = jnp.where(small, theta2, 0.0)
    return (jnp.where(small, _series(x, _DB_COEF), db_big),
            jnp.where(small, _series(x, _DDA_COEF), dda_big))


def _local_rates(q, qd, length, w_lcl, dp_lcl):
    """Rates of each subsegment's own arc along q̇, in its proximal frame, (N, 3) each:
    ω_rel = w q̇, ṗ_lcl = (∂p_lcl/∂q) q̇, and their derivatives at q̈ = 0, ω̇⁰_rel and p̈⁰_lcl.

    With the rotation vector w = L0 (−γ, β, 0), ẇ = L0 (−γ̇, β̇, 0), c = w·ẇ and
    ω_rel = J_l(w) ẇ + e₂ ε̇ (J_l = I + a W + b W², e₂ = exp(W) ẑ):
    ω̇⁰_rel = 2c (a' w × ẇ + b' (c w − θ² ẇ)) + b (|ẇ|² w − c ẇ) + ε̇ (J_l ẇ) × e₂, and with
    p_lcl = L0 (a w_y, −a w_x, s): ṗ = L0 (ȧ w_y + a ẇ_y, −ȧ w_x − a ẇ_x, ṡ),
    p̈⁰ = L0 (ä w_y + 2ȧ ẇ_y, −ä w_x − 2ȧ ẇ_x, s̈), ȧ = 2c a', ä = 4c² a'' + 2|ẇ|² a',
    s' = (b − a)/2, s'' = (b' − a')/2. (Hand-written: forward mode through `local_transform`
    costs ~4x the transform itself on XLA:CPU.)
    """
    beta, gamma = q[..., 0], q[..., 1]
    bd, gd, ed = qd[..., 0], qd[..., 1], qd[..., 2]
    L = length
    wx, wy = -L * gamma, L * beta
    wxd, wyd = -L * gd, L * bd
    theta2 = wx * wx + wy * wy
    s, a, b, da = arc_coefficients(theta2)
    db, dda = _arc_second_derivatives(theta2)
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
    α⁰_i = Σ ω_{k-1} × u_k + R_{k-1} ẇ_k q̇_k, ṗ_i = Σ ṡ_k with ṡ_k = ω_{k-1} × s_k + R_{k-1} ṗ_lcl,k,
    p̈⁰_i = Σ α⁰_{k-1} × s_k + ω_{k-1} × (ṡ_k + R_{k-1} ṗ_lcl,k) + R_{k-1} p̈⁰_lcl,k, where only
    the local terms (ẇ_k q̇_k, ṗ_lcl, p̈⁰_lcl: derivatives of the subsegment's own arc along q̇)
    need derivatives of the arc (`_local_rates`). Equal to the second directional derivative of the pose chain
    along q̇ (what nested `jax.jvp` of `forward_kinematics` gives) without differentiating
    the serial product of rotations, which was most of the cost of `kane_state`.
    """

    rot_lcl, pos_lcl, w_lcl, dp_lcl = local_transform(q, length)
    w_rel, p_rel, dw_rel, dp_rel = _local_rates(q, qd, length, w_lcl, dp_lcl)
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
    omega_prev = _shift_down(omega)
    s_dot = v3.cross(omega_prev, s) + sp
    rates = jnp.cumsum(jnp.stack([s_dot, v3.cross(omega_prev, u) + sdw], axis=1), axis=0)
    vel, alpha0 = rates[:, 0], rates[:, 1]
    s_ddot = (v3.cross(_shift_down(alpha0), s) + v3.cross(omega_prev, s_dot + sp) + sdp)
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
    return v3.dot(f, hole - _shift_down(hole))


def kinetic_energy(robot: Robot, q: jax.Array, qd: jax.Array) -> jax.Array:
    """T = ½ Σ m_i |v_i|² + ½ ω_i·I_i ω_i, J."""
    kin = forward_kinematics(q, robot.segment_length)
    vel, omega = disk_velocities(kin, qd)
    inertia = disk_inertias(robot, kin)
    return 0.5 * jnp.sum(robot.disk_mass * jnp.sum(vel * vel, -1)) + 0.5 * jnp.einsum(
        "ia,iab,ib->", omega, inertia, omega
    )


def potential_energy(robot: Robot, q: jax.Array) -> jax.Array:
    """Elastic plus gravitational potential energy, J."""
    kin = forward_kinematics(q, robot.segment_length)
    return elastic_energy(robot, q) + gravity_energy(robot, kin)


class KaneState(eqx.Module):
    """Everything the equations of motion compute at one state (q, q̇, applied tensions).

    - `mass_matrix` (3N, 3N); `forcing` (N, 3): V_wgt (eq. 48), generalized-force units.
    - `kinematics`: the `Kinematics` at q; `disk_velocities`, `disk_angular_velocities` (N, 3).
    - `segment_tensions` (N, C) N; `friction_factor` s (N-1, C) in [-1, 1] (0 where no contact);
      `sliding_rate` ḋ_dsk (N-1, C) m/s; `segment_rates` ḋ (N, C) m/s.
    - `kinetic` J; `power_cable`, `power_friction`, `power_damping`, `power_external` W.
    """

    mass_matrix: jax.Array
    forcing: jax.Array
    kinematics: Kinematics
    disk_velocities: jax.Array
    disk_angular_velocities: jax.Array
    segment_tensions: jax.Array
    friction_factor: jax.Array
    sliding_rate: jax.Array
    segment_rates: jax.Array
    kinetic: jax.Array
    power_cable: jax.Array
    power_friction: jax.Array
    power_damping: jax.Array
    power_external: jax.Array

    def accelerations(self) -> jax.Array:
        """q̈ = M⁻¹ V, (N, 3) (Cholesky: M is symmetric positive definite)."""
        n3 = self.mass_matrix.shape[0]
        return spd_solve(self.mass_matrix, self.forcing.reshape(n3)).reshape(self.forcing.shape)


@jax.custom_jvp
def spd_solve(a: jax.Array, b: jax.Array) -> jax.Array:
    """x = a⁻¹ b for symmetric positive definite a (n, n) and b (n,), by Cholesky."""
    return jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(a), b)


@spd_solve.defjvp
def _spd_solve_jvp(primals, tangents):
    # dx = a⁻¹ (db − da x) reuses the factorization of the primal a. JAX's own rule
    # differentiates the factorization, and under `jacfwd` (the implicit solvers' Jacobians)
    # that becomes a batch of triangular solves which is ~1000x slower on CPU than one solve
    # with many right-hand sides.
    a, b = primals
    da, db = tangents
    factor = jax.scipy.linalg.cho_factor(a)
    x = jax.scipy.linalg.cho_solve(factor, b)
    return x, jax.scipy.linalg.cho_solve(factor, db - da @ x)


def damping_forces(robot: Robot, qd: jax.Array) -> jax.Array:
    """Kelvin–Voigt generalized damping −(C_b L0 β̇, C_b L0 γ̇, C_t ε̇), (N, 3)."""
    cb = robot.bending_damping * robot.segment_length
    ct = jnp.broadcast_to(robot.torsion_damping, cb.shape)
    return -jnp.stack([cb, cb, ct], -1) * qd


def sliding_rates(robot: Robot, seg_rates: jax.Array) -> jax.Array:
    """ḋ_dsk (N-1, C) m/s: rate of change of each cable's length distal of disk i (eq. 36).

    Row i-1 (disk i) is Σ_{k=i+1}^{tie} ḋ_k; it is 0 at and beyond the tie disk.
    """
    masked = seg_rates * robot.segment_mask
    distal = jnp.cumsum(masked[::-1], axis=0)[::-1]  # row r: Σ_{rows >= r}
    return distal[1:] * robot.contact_mask


def dynamic_tensions(robot: Robot, applied: jax.Array, f: jax.Array, seg_rates: jax.Array,
                     friction: str, friction_iterations: int | None):
    """Segment tensions with dynamic belt friction (eqs. 33-38).

    `applied` (C,) N at the base; `f` (N, C, 3) segment directions; `seg_rates` ḋ (N, C) m/s;
    `friction` in `FRICTION_LAWS`. Returns (ḋ_dsk (N-1, C) m/s, s (N-1, C), tensions (N, C) N).
    """
    slide = sliding_rates(robot, seg_rates)
    if friction == "none":
        s = jnp.zeros_like(slide)
    elif friction == "smooth":
        s = smooth_saturation(slide / robot.saturation_speed) * robot.contact_mask
    else:
        s = saturation(slide / robot.saturation_speed) * robot.contact_mask
    eta = contact_angles(f)
    if friction_iterations is None:
        seg = segment_tensions_exact(robot, applied, eta, s)
    else:
        seg = segment_tensions_iterated(robot, applied, eta, s, friction_iterations)
    return slide, s, seg


def kane_state(
    robot: Robot,
    q: jax.Array,
    qd: jax.Array,
    tensions: jax.Array,
    *,
    friction: str = "sat",
    damping: bool = True,
    friction_iterations: int | None = None,
    load: ExternalLoad | None = None,
) -> KaneState:
    """Mass matrix, forcing vector and power terms at (q, q̇) for applied tensions (C,) N.

    **Arguments:**
    - `q`, `qd` (N, 3); `tensions` (C,) N at the base (negative values count as a slack cable).
    - `friction`: "sat" (dynamic belt friction with sat(ḋ_dsk/ḋ_sat), eqs. 33-38), "smooth"
      (the same with the C¹ `smooth_saturation`) or "none".
    - `damping`: include the Kelvin–Voigt damping of the robot.
    - `friction_iterations`: None for the exact limit of the friction fixed point, or the paper's
      iteration count (static int, >= 1).
    - `load`: optional `ExternalLoad` (base-frame forces at the disk centres, moments).
    """
    if friction not in FRICTION_LAWS:
        raise ValueError(f"friction must be one of {FRICTION_LAWS}, got {friction!r}")
    length = robot.segment_length
    applied = jnp.maximum(jnp.asarray(tensions, dtype=q.dtype), 0.0)

    # Velocities (ṗ, ω) and the accelerations at q̈ = 0 (p̈⁰, α⁰): the velocity-product terms
    # of eq. 43, by the O(N) recursion of `chain_motion` (never the O(N²) partial velocities).
    kin, vel, omega, acc0, alpha0 = chain_motion(q, qd, length)
    f, _ = cable_segments(robot, kin)
    d_rate = segment_rates_from(robot, kin, f, vel, omega)  # ḋ (eq. 35)

    mass = mass_matrix_composite(robot, kin)
    # I_i x = R_i diag(I) R_iᵀ x, as 3-vector products (no tiny dot kernels).
    inertia_diag = jnp.stack(
        [robot.disk_inertia_radial, robot.disk_inertia_radial, robot.disk_inertia_axial], -1)

    def inertia_times(x):
        return v3.matvec(rot, inertia_diag * v3.tmatvec(rot, x))

    rot = kin.rotations[1:]
    i_omega = inertia_times(omega)

    # Cable tensions with the dynamic friction factor.
    slide, s, seg = dynamic_tensions(robot, applied, f, d_rate, friction, friction_iterations)
    fc, mc = cable_wrenches(robot, kin, f, seg)

    # All disk wrenches at q̈ = 0: inertial (eq. 45), gravity (eq. 27), cables, external.
    f_inr = -robot.disk_mass[:, None] * acc0
    m_inr = -inertia_times(alpha0) - v3.cross(omega, i_omega)
    forces = f_inr + robot.disk_mass[:, None] * robot.gravity[None, :] + fc
    moments = m_inr + mc
    if load is not None:
        forces = forces + load.forces
        moments = moments + load.moments
        p_ext = jnp.sum(load.forces * vel) + jnp.sum(load.moments * omega)
    else:
        p_ext = jnp.zeros((), q.dtype)
    q_damp = damping_forces(robot, qd) if damping else jnp.zeros_like(q)
    forcing = (generalized_forces_from_wrenches(kin, forces, moments) + q_damp
               - robot.stiffness * q)

    kinetic = 0.5 * jnp.sum(robot.disk_mass * jnp.sum(vel * vel, -1)) + 0.5 * jnp.sum(
        omega * i_omega
    )
    # Power of the cable wrenches on the disks (= Q_cable·q̇ by virtual power) minus the power
    # the actuators put in, −Σ T_app ℓ̇: what friction takes out.
    p_on_disks = jnp.sum(fc * vel) + jnp.sum(mc * omega)
    length_rate = jnp.sum(d_rate * robot.segment_mask, axis=0)
    p_cable = -jnp.sum(applied * length_rate)
    return KaneState(
        mass_matrix=mass,
        forcing=forcing,
        kinematics=kin,
        disk_velocities=vel,
        disk_angular_velocities=omega,
        segment_tensions=seg,
        friction_factor=s,
        sliding_rate=slide,
        segment_rates=d_rate,
        kinetic=kinetic,
        power_cable=p_cable,
        power_friction=p_on_disks - p_cable,
        power_damping=jnp.sum(q_damp * qd),
        power_external=p_ext,
    )


class Observables(eqx.Module):
    """What an output sample reports, without the equations of motion (cheap to evaluate).

    `positions` (N, 3) m, `rotations` (N, 3, 3); `segment_tensions` (N, C) N; `friction_factor`
    (N-1, C); `kinetic`, `elastic`, `gravity` J; `power_cable`, `power_friction`,
    `power_damping` W (as in `KaneState`, with P_fric = −Σ (T_ij − T_app,j) ḋ_ij, the same
    quantity as Q_cable·q̇ − P_cable).
    """

    positions: jax.Array
    rotations: jax.Array
    segment_tensions: jax.Array
    friction_factor: jax.Array
    kinetic: jax.Array
    elastic: jax.Array
    gravity: jax.Array
    power_cable: jax.Array
    power_friction: jax.Array
    power_damping: jax.Array


def observables(robot: Robot, q: jax.Array, qd: jax.Array, tensions: jax.Array, *,
                friction: str = "sat", damping: bool = True,
                friction_iterations: int | None = None) -> Observables:
    """Poses, tensions, energies and powers at (q, q̇) — one first-order forward-mode pass."""
    length = robot.segment_length
    applied = jnp.maximum(jnp.asarray(tensions, dtype=q.dtype), 0.0)

    def geometry(x):
        kin = forward_kinematics(x, length)
        f, d = cable_segments(robot, kin)
        return kin, f, d

    (kin, f, _), (dkin, _, d_rate) = jax.jvp(geometry, (q,), (qd,))
    rot = kin.rotations[1:]
    vel = dkin.positions[1:]
    omega = vee(jnp.einsum("nab,ncb->nac", dkin.rotations[1:], rot))
    _, s, seg = dynamic_tensions(robot, applied, f, d_rate, friction, friction_iterations)
    inertia = disk_inertias(robot, kin)
    kinetic = 0.5 * jnp.sum(robot.disk_mass * jnp.sum(vel * vel, -1)) + 0.5 * jnp.einsum(
        "ia,iab,ib->", omega, inertia, omega)
    masked_rate = d_rate * robot.segment_mask
    q_damp = damping_forces(robot, qd) if damping else jnp.zeros_like(q)
    return Observables(
        positions=kin.positions[1:],
        rotations=rot,
        segment_tensions=seg,
        friction_factor=s,
        kinetic=kinetic,
        elastic=elastic_energy(robot, q),
        gravity=gravity_energy(robot, kin),
        power_cable=-jnp.sum(applied * jnp.sum(masked_rate, axis=0)),
        power_friction=-jnp.sum((seg - applied[None, :] * robot.segment_mask) * masked_rate),
        power_damping=jnp.sum(q_damp * qd),
    )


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


def friction_damping_matrix(robot: Robot, dmat: jax.Array, seg: jax.Array, eta: jax.Array,
                            s: jax.Array, slope: jax.Array) -> jax.Array:
    """C_fric = −∂Q_cable/∂q̇ (3N, 3N) of the dynamic friction at fixed q.

    `dmat` (N, C, 3N) from `segment_length_jacobian`; `seg` (N, C) tensions; `eta`, `s` (N-1, C);
    `slope` (N-1, C) = ∂s/∂ḋ_dsk (1/ḋ_sat inside the band, 0 where saturated). With
    T_k = T_app Π_{i<k} (1 + s_i t_i)/(1 − s_i t_i):
    ∂T_k/∂s_i = T_k 2 t_i/(1 − s_i² t_i²) for k > i.
    """
    n = seg.shape[0]
    t = jnp.tanh(0.5 * robot.friction_coefficient * eta) * robot.contact_mask
    st = s * t
    dlog = 2.0 * t / (1.0 - st * st)  # (N-1, C): ∂ log T_k / ∂ s_i for every k > i
    # distal[k, i] = 1 if segment row k lies distal of contact row i (k >= i + 1).
    distal = jnp.asarray(np.tri(n, n - 1, -1))
    b = seg[:, None, :] * distal[:, :, None] * dlog[None, :, :]  # (N, N-1, C): ∂T_k/∂s_i
    p = distal.T[:, :, None] * robot.segment_mask[None, :, :]  # (N-1, N, C): ∂ḋ_dsk,i/∂ḋ_k
    wmat = jnp.einsum("kic,ic,ilc->ckl", b, slope, p)  # (C, N, N)
    return jnp.einsum("kca,ckl,lcb->ab", dmat, wmat, dmat)


def jacobian_blocks(
    robot: Robot,
    q: jax.Array,
    qd: jax.Array,
    tensions: jax.Array,
    *,
    friction: str = "sat",
    damping: bool = True,
    friction_iterations: int | None = None,
    load: ExternalLoad | None = None,
) -> tuple[jax.Array, jax.Array]:
    """Approximation of ∂q̈/∂q and ∂q̈/∂q̇ (3N, 3N each) for implicit solvers' Newton steps.

    ∂q̈/∂q ≈ M⁻¹ ∂(Q_static − M q̈)/∂q at fixed q̈ = q̈(q, q̇), with Q_static = −K q + gravity +
    cables (friction factor s frozen) + external loads; both are O(N) wrench evaluations
    (M(q) q̈ is the generalized force of the inertial wrench of the accelerations J q̈), so the
    forward-mode Jacobian over q is cheap. ∂q̈/∂q̇ ≈ −M⁻¹(C_damp + C_fric), analytic
    (Kelvin–Voigt and the 1/ḋ_sat slope of the friction). Dropped: the velocity-product terms
    and ∂s/∂q, small beside the stiff elastic and friction terms at the speeds of this robot.
    It only steers Newton's iterations; the residual they drive to zero is the exact equation
    of motion.
    """
    length = robot.segment_length
    applied = jnp.maximum(jnp.asarray(tensions, dtype=q.dtype), 0.0)
    state = kane_state(robot, q, qd, tensions, friction=friction, damping=damping,
                       friction_iterations=friction_iterations, load=load)
    qdd = jax.lax.stop_gradient(state.accelerations())
    kin = state.kinematics
    v, w = partial_velocities(kin)
    mass = state.mass_matrix
    n3 = mass.shape[0]
    if damping:
        damp = jnp.diag(-damping_forces(robot, jnp.ones_like(q)).reshape(n3))
    else:
        damp = jnp.zeros((n3, n3), q.dtype)
    f, _ = cable_segments(robot, kin)
    if friction != "none":
        eta = contact_angles(f)
        dmat = segment_length_jacobian(robot, kin, v, w, f)
        seg_rate = jnp.einsum("ijk,k->ij", dmat, qd.reshape(n3))
        x = sliding_rates(robot, seg_rate) / robot.saturation_speed
        sat_fn = smooth_saturation if friction == "smooth" else saturation
        s, dsdx = jax.jvp(sat_fn, (x,), (jnp.ones_like(x),))
        s = s * robot.contact_mask
        seg = segment_tensions_exact(robot, applied, eta, s)
        slope = dsdx * robot.contact_mask / robot.saturation_speed
        damp = damp + friction_damping_matrix(robot, dmat, seg, eta, s, slope)
    else:
        s = jnp.zeros((robot.n_disks - 1, robot.n_cables), q.dtype)

    def static_force(x):
        # Q_static(x) − M(x) q̈: the inertial wrench of accelerations J(x) q̈ comes from one
        # forward-mode pass of the kinematics (a_i = ∂p_i/∂q q̈, α_i = vee(∂R_i/∂q q̈ R_iᵀ)).
        kx, dk = jax.jvp(lambda z: forward_kinematics(z, length), (x,), (qdd,))
        rot = kx.rotations[1:]
        alpha = vee(jnp.einsum("nab,ncb->nac", dk.rotations[1:], rot))
        fx, _ = cable_segments(robot, kx)
        ex = contact_angles(fx)
        if friction_iterations is None:
            tx = segment_tensions_exact(robot, applied, ex, s)
        else:
            tx = segment_tensions_iterated(robot, applied, ex, s, friction_iterations)
        fc, mc = cable_wrenches(robot, kx, fx, tx)
        inertia = disk_inertias(robot, kx)
        forces = (fc + robot.disk_mass[:, None] * robot.gravity[None, :]
                  - robot.disk_mass[:, None] * dk.positions[1:])
        moments = mc - jnp.einsum("iab,ib->ia", inertia, alpha)
        if load is not None:
            forces, moments = forces + load.forces, moments + load.moments
        return generalized_forces_from_wrenches(kx, forces, moments) - robot.stiffness * x

    stiff = -jax.jacfwd(static_force)(q).reshape(n3, n3)
    factor = jax.scipy.linalg.cho_factor(mass)
    a_q = -jax.scipy.linalg.cho_solve(factor, stiff)
    a_qd = -jax.scipy.linalg.cho_solve(factor, damp)
    return a_q, a_qd


def forcing_vector(robot: Robot, q, qd, tensions, **options) -> jax.Array:
    """V_wgt(q, q̇) (N, 3) of eq. 48; keyword options as in `kane_state`."""
    return kane_state(robot, q, qd, tensions, **options).forcing


def accelerations(robot: Robot, q, qd, tensions, **options) -> jax.Array:
    """q̈ (N, 3) solving M_wgt q̈ = V_wgt; keyword options as in `kane_state`."""
    return kane_state(robot, q, qd, tensions, **options).accelerations()
