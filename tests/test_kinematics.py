"""Kinematics (eqs. 5-20, docs/model.md §2): closed forms, the corrected eq. (9), smoothness at zero
curvature, and the partial velocities against finite differences."""

from __future__ import annotations

import math

import helpers
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cr_jax
from cr_jax.model import arc_coefficients, generalized_forces_from_wrenches, hat, vee

LENGTHS = jnp.array([0.030, 0.025, 0.035, 0.020])  # 4 subsegments, non-uniform on purpose
N = 4


def flat_kinematics(q):
    """Every output of forward_kinematics in one vector (so one Jacobian covers them all)."""
    k = cr_jax.model.forward_kinematics(q, LENGTHS)
    return jnp.concatenate([k.positions.ravel(), k.rotations.ravel(),
                            k.joint_angular.ravel(), k.joint_linear.ravel()])


flat_jit = jax.jit(flat_kinematics)
jac_fwd = jax.jit(jax.jacfwd(flat_kinematics))
jac_rev = jax.jit(jax.jacrev(flat_kinematics))

_W = np.random.default_rng(7).standard_normal(((N + 1) * 12,))


def weighted(q):
    """A scalar mixing all disk positions and rotations with fixed random weights."""
    k = cr_jax.model.forward_kinematics(q, LENGTHS)
    return jnp.dot(jnp.asarray(_W), jnp.concatenate([k.positions.ravel(), k.rotations.ravel()]))


grad_weighted = jax.jit(jax.grad(weighted))
hess_weighted = jax.jit(jax.hessian(weighted))


def sample_points():
    rng = np.random.default_rng(11)
    return {
        "zero": np.zeros((N, 3)),
        "tiny": 1e-7 * rng.standard_normal((N, 3)),
        "random": helpers.random_q(rng, N, curvature=25.0, twist=0.6),
        "planar": np.array([[10.0, 0, 0], [-5.0, 0, 0], [20.0, 0, 0], [3.0, 0, 0]]),
    }


# -- local transform ---------------------------------------------------------------------------


def random_local(rng, count):
    """Non-small local coordinates: |κ| in [5, 40] 1/m (θ up to 1.4 rad), any bending plane."""
    k = rng.uniform(5.0, 40.0, count)
    phi = rng.uniform(-math.pi, math.pi, count)
    eps = rng.uniform(-1.0, 1.0, count)
    return np.stack([k * np.cos(phi), k * np.sin(phi), eps], -1)


def test_local_transform_matches_closed_forms():
    rng = np.random.default_rng(3)
    q = random_local(rng, 16)
    lengths = rng.uniform(0.01, 0.04, 16)
    rot, pos, _, _ = (np.asarray(a) for a in helpers.local_transform(jnp.asarray(q),
                                                                     jnp.asarray(lengths)))
    for i in range(16):
        p_ref, r_ref, tangent = helpers.arc_closed_form(*q[i], lengths[i])
        # Eq. (8), and the end tangent of the arc: R_lcl ẑ.
        np.testing.assert_allclose(pos[i], p_ref, rtol=0, atol=1e-15)
        np.testing.assert_allclose(rot[i][:, 2], tangent, rtol=0, atol=1e-14)
        # Eq. (9) with a right-handed Ry: Rz(φ) Ry(θ) Rz(ε − φ).
        np.testing.assert_allclose(rot[i], r_ref, rtol=0, atol=1e-14)
        # ...and the paper's printed (left-handed) middle factor is indeed *not* it.
        k = math.hypot(q[i, 0], q[i, 1])
        phi, theta = math.atan2(q[i, 1], q[i, 0]), k * lengths[i]
        misprint = helpers.rot_z(phi) @ helpers.rot_y(-theta) @ helpers.rot_z(q[i, 2] - phi)
        assert np.max(np.abs(misprint - rot[i])) > 1e-3


def test_local_transform_exponential_form_and_straight_limit():
    # R_lcl = exp(hat(L0 (-γ, β, 0))) Rz(ε) (docs/model.md §2.3), Rodrigues formula in numpy.
    rng = np.random.default_rng(4)
    q = random_local(rng, 6)
    lengths = np.full(6, 0.03)
    rot = np.asarray(helpers.local_transform(jnp.asarray(q), jnp.asarray(lengths))[0])
    for i in range(6):
        w = lengths[i] * np.array([-q[i, 1], q[i, 0], 0.0])
        th = np.linalg.norm(w)
        k = np.asarray(hat(jnp.asarray(w / th)))
        expw = np.eye(3) + math.sin(th) * k + (1 - math.cos(th)) * k @ k
        np.testing.assert_allclose(rot[i], expw @ helpers.rot_z(q[i, 2]), atol=1e-14)
    # Straight, twisted: p = (0, 0, L0), R = Rz(ε).
    rot0, pos0, _, _ = helpers.local_transform(jnp.array([[0.0, 0.0, 0.3]]), jnp.array([0.03]))
    np.testing.assert_allclose(np.asarray(pos0[0]), [0.0, 0.0, 0.03], atol=1e-18)
    np.testing.assert_allclose(np.asarray(rot0[0]), helpers.rot_z(0.3), atol=1e-16)


@pytest.mark.parametrize("which", ["random", "zero", "tiny"])
def test_local_partial_velocities_match_finite_differences(which):
    q = jnp.asarray(sample_points()[which])
    _, _, w, dp = (np.asarray(a) for a in helpers.local_transform(q, LENGTHS))
    h = 1e-5

    def rot_pos(x):
        r, p, _, _ = helpers.local_transform(jnp.asarray(x), LENGTHS)
        return np.asarray(r), np.asarray(p)

    r0, _ = rot_pos(q)
    for c in range(3):
        e = np.zeros((N, 3))
        e[:, c] = h  # each subsegment only depends on its own coordinates
        rp, pp = rot_pos(np.asarray(q) + e)
        rm, pm = rot_pos(np.asarray(q) - e)
        for i in range(N):
            w_fd = helpers.vee_np((rp[i] - rm[i]) / (2 * h) @ r0[i].T)
            # CD truncation ~h² |∂³R| ~ 1e-10·L0³ and round-off ~1e-16/h: both < 1e-10.
            np.testing.assert_allclose(w[i, :, c], w_fd, atol=1e-10)
            np.testing.assert_allclose(dp[i, :, c], (pp[i] - pm[i]) / (2 * h), atol=1e-10)


# -- the chain -----------------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["random", "zero", "tiny", "planar"])
def test_rotations_orthonormal_and_chain_matches_eqs_13_14(which):
    q = sample_points()[which]
    kin = helpers.fk(jnp.asarray(q), LENGTHS)
    rots, pos = np.asarray(kin.rotations), np.asarray(kin.positions)
    assert rots.shape == (N + 1, 3, 3) and pos.shape == (N + 1, 3)
    assert kin.joint_angular.shape == (N, 3, 3) and kin.joint_linear.shape == (N, 3, 3)
    for r in rots:
        np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-14)
        assert abs(np.linalg.det(r) - 1.0) < 1e-14
    np.testing.assert_array_equal(rots[0], np.eye(3))
    np.testing.assert_array_equal(pos[0], np.zeros(3))
    if which != "random":
        return
    r_ref, p_ref = helpers.chain_closed_form(q, np.asarray(LENGTHS))
    np.testing.assert_allclose(rots, r_ref, atol=1e-14)
    np.testing.assert_allclose(pos, p_ref, atol=1e-15)


def test_straight_robot_and_planar_arc():
    kin = helpers.fk(jnp.zeros((N, 3)), LENGTHS)
    np.testing.assert_allclose(np.asarray(kin.positions[:, 2]),
                               np.concatenate([[0.0], np.cumsum(np.asarray(LENGTHS))]), atol=1e-17)
    # Equal curvature everywhere: all disks lie on one circle of radius 1/κ in the x-z plane,
    # centred at (1/κ, 0, 0), and the tip is bent by κ·ΣL.
    kappa = 7.0
    q = jnp.zeros((N, 3)).at[:, 0].set(kappa)
    kin = helpers.fk(q, LENGTHS)
    p = np.asarray(kin.positions)
    np.testing.assert_allclose(np.hypot(p[:, 0] - 1 / kappa, p[:, 2]), 1 / kappa, rtol=1e-14)
    np.testing.assert_allclose(p[:, 1], 0.0, atol=1e-18)
    total = kappa * float(np.sum(np.asarray(LENGTHS)))
    tip_z = np.asarray(kin.rotations[-1])[:, 2]
    np.testing.assert_allclose(tip_z, [math.sin(total), 0.0, math.cos(total)], atol=1e-15)


@pytest.mark.parametrize("which", ["random", "zero", "tiny", "planar"])
def test_forward_and_reverse_jacobians_match_central_differences(which):
    q = sample_points()[which]
    jf = np.asarray(jac_fwd(jnp.asarray(q)))
    jr = np.asarray(jac_rev(jnp.asarray(q)))
    assert np.all(np.isfinite(jf)) and np.all(np.isfinite(jr))
    # Both are exact derivatives of the same float program: agreement to round-off.
    np.testing.assert_allclose(jf, jr, rtol=0, atol=1e-14)
    # Central differences, h = 1e-5 1/m (θ step 3e-7 rad): truncation ~h²·|f'''|/6 ≈ 2e-11 for
    # these outputs (measured from the h² scaling), round-off ~1e-16/h = 1e-11.
    cd = helpers.central_jacobian(lambda x: flat_jit(jnp.asarray(x)), q, 1e-5)
    np.testing.assert_allclose(jf, cd, rtol=0, atol=2e-10)


def test_second_derivatives_finite_and_continuous_at_zero():
    pts = sample_points()
    direction = np.random.default_rng(12).standard_normal((N, 3))

    def hess(q):
        return np.asarray(hess_weighted(jnp.asarray(q))).reshape(3 * N, 3 * N)

    h0, h_rand = hess(pts["zero"]), hess(pts["random"])
    h_near = {t: hess(t * direction) for t in (1e-7, 1e-5)}
    for h in (h0, h_rand, *h_near.values()):
        assert np.all(np.isfinite(h))
        np.testing.assert_allclose(h, h.T, rtol=0, atol=1e-13 * np.max(np.abs(h)))
    # No jump at q = 0: H(t u) - H(0) is linear in t (smooth third derivatives), so the change at
    # t = 1e-7 is 1e-2 of the change at t = 1e-5 (factor-2 slack, plus a round-off floor).
    d7 = np.max(np.abs(h_near[1e-7] - h0))
    d5 = np.max(np.abs(h_near[1e-5] - h0))
    assert d5 > 0
    assert d7 <= 2e-2 * d5 + 1e-14 * np.max(np.abs(h0)), (d7, d5)
    # And it is the derivative of the gradient: CD with h = 1e-4 1/m, truncation ~h² |4th
    # derivative| ≈ 3e-9 (measured h² scaling), round-off ~1e-16 |g| / h ~ 1e-12.
    for q, h in ((pts["zero"], h0), (pts["random"], h_rand)):
        cd = helpers.central_jacobian(lambda x: np.asarray(grad_weighted(jnp.asarray(x))),
                                      q, 1e-4)
        np.testing.assert_allclose(h, cd.reshape(h.shape), rtol=0, atol=3e-8)


# -- arc_coefficients ---------------------------------------------------------------------------

_SWITCH = cr_jax.model.SERIES_SWITCH_THETA2  # θ² where series give way to closed forms


def _arc_derivative(order):
    fn = lambda x: jnp.stack(arc_coefficients(x)[:3])  # noqa: E731  (s, a, b)
    for _ in range(order):
        fn = jax.jacfwd(fn)
    return jax.jit(fn)


ARC = [_arc_derivative(k) for k in range(3)]
ARC_POINTS = sorted({0.0, 1e-12, 1e-6, 1e-3, 5e-3, 1e-2 * (1 - 1e-12), 1e-2, 1e-2 * (1 + 1e-12),
                      0.02, 0.05, 0.1, 0.3, 1.0, 2.5, 9.0,
                      _SWITCH * (1 - 1e-12), _SWITCH, _SWITCH * (1 + 1e-12)})


@pytest.mark.parametrize("order, rtol", [
    # Tolerances: the reference (exact-coefficient power series) is good to a few ulp. s, a, b and
    # their x-derivatives are well conditioned (entire, O(1) near 0), so a stable evaluation loses
    # at most a few digits; the implementation's own comment promises ~1e-12 in second
    # derivatives, and we allow 10x that.
    (0, 1e-13),
    (1, 1e-12),
    (2, 1e-11),
])
def test_arc_coefficients_match_series_on_both_sides_of_switch(order, rtol):
    worst = []
    for x in ARC_POINTS:
        got = np.asarray(ARC[order](jnp.asarray(x)))
        ref = np.array(helpers.arc_series(x, order))
        assert np.all(np.isfinite(got))
        rel = np.abs(got - ref) / np.abs(ref)
        worst += [(float(e), x, name) for e, name in zip(rel, "sab")]
    bad = [w for w in worst if w[0] > rtol]
    assert not bad, f"relative errors above {rtol} (error, θ², coefficient): {bad}"


def test_arc_coefficients_continuous_across_switch():
    below, above = _SWITCH * (1 - 1e-13), _SWITCH * (1 + 1e-13)
    for order, rtol in ((0, 1e-13), (1, 1e-12), (2, 1e-11)):  # as above
        lo = np.asarray(ARC[order](jnp.asarray(below)))
        hi = np.asarray(ARC[order](jnp.asarray(above)))
        # The true functions move by ~|f'|·2e-15 between the two points: negligible.
        np.testing.assert_allclose(hi, lo, rtol=rtol, err_msg=f"derivative order {order}")


# -- partial velocities (eq. 2) ------------------------------------------------------------------


@pytest.mark.parametrize("which", ["random", "zero", "planar"])
def test_partial_velocities_match_finite_differences(which):
    q = sample_points()[which]
    kin = helpers.fk(jnp.asarray(q), LENGTHS)
    v, w = (np.asarray(a) for a in helpers.partial_velocities(kin))
    assert v.shape == (N, N, 3, 3) and w.shape == (N, N, 3, 3)
    rots = np.asarray(kin.rotations)
    h = 1e-5
    for k in range(N):
        for c in range(3):
            e = np.zeros((N, 3))
            e[k, c] = h
            kp = helpers.fk(jnp.asarray(q + e), LENGTHS)
            km = helpers.fk(jnp.asarray(q - e), LENGTHS)
            dr = (np.asarray(kp.rotations) - np.asarray(km.rotations)) / (2 * h)
            dp = (np.asarray(kp.positions) - np.asarray(km.positions)) / (2 * h)
            for i in range(1, N + 1):
                w_fd = helpers.vee_np(dr[i] @ rots[i].T)
                # Truncation ~h²|f'''| ≲ 2e-11, round-off ~1e-16/h = 1e-11 (as above).
                np.testing.assert_allclose(w[i - 1, k, c], w_fd, rtol=0, atol=1e-10)
                np.testing.assert_allclose(v[i - 1, k, c], dp[i], rtol=0, atol=1e-10)
                if k + 1 > i:  # a coordinate distal of disk i does not move it
                    assert np.all(v[i - 1, k, c] == 0) and np.all(w[i - 1, k, c] == 0)


def test_angular_velocity_differs_from_eq_12_out_of_plane_only():
    """ω·t = ε̇ (eq. 11) holds in the plane but not out of it (docs/model.md §2.5): the true partial
    angular velocity of ε is R_lcl's exp-factor applied to ẑ, and the φ̇ part adds (1 − cos θ)."""
    q = jnp.array([[20.0, 15.0, 0.2]])
    length = jnp.array([0.03])
    rot, _, w, _ = (np.asarray(a) for a in helpers.local_transform(q, length))
    t = rot[0][:, 2]
    # Move along the bending-plane angle φ at constant |κ|: dq = (-γ, β, 0) dφ.
    w_phi = w[0] @ np.array([-15.0, 20.0, 0.0])
    theta = 25.0 * 0.03
    np.testing.assert_allclose(w_phi @ t, -(1 - math.cos(theta)), rtol=1e-12)


def test_generalized_forces_from_wrenches_equal_direct_sum():
    rng = np.random.default_rng(5)
    q = helpers.random_q(rng, N)
    kin = helpers.fk(jnp.asarray(q), LENGTHS)
    v, w = (np.asarray(a) for a in helpers.partial_velocities(kin))
    forces = rng.standard_normal((N, 3))
    moments = 0.05 * rng.standard_normal((N, 3))
    q_fast = np.asarray(generalized_forces_from_wrenches(kin, jnp.asarray(forces),
                                                         jnp.asarray(moments)))
    q_direct = np.einsum("ikcx,ix->kc", v, forces) + np.einsum("ikcx,ix->kc", w, moments)
    np.testing.assert_allclose(q_fast, q_direct, rtol=1e-12, atol=1e-16)


def test_hat_vee():
    x = jnp.array([0.3, -1.2, 2.0])
    y = jnp.array([-0.7, 0.1, 0.4])
    np.testing.assert_allclose(np.asarray(hat(x) @ y), np.cross(np.asarray(x), np.asarray(y)),
                               atol=1e-15)
    np.testing.assert_allclose(np.asarray(vee(hat(x))), np.asarray(x), atol=0)
