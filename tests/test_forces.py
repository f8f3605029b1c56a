"""Generalized active forces (eq. 51, docs/model.md §3): each term against an independent
derivation — potentials by autodiff, cables as −T ∂ℓ/∂q, external loads by the Jacobian."""

from __future__ import annotations

import helpers
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cr_jax
from cr_jax.model import friction_sign


def segment_lengths(robot, q):
    return cr_jax.model.cable_segments(
        robot, cr_jax.model.forward_kinematics(q, robot.segment_length)
    )[1]


segment_length_jacobian = jax.jit(jax.jacfwd(segment_lengths, argnums=1))


@jax.jit
def energy_gradients(robot, q):
    """-∂V_elastic/∂q and -∂V_gravity/∂q by autodiff of the energies."""

    def v_el(x):
        return cr_jax.model.elastic_energy(robot, x)

    def v_gr(x):
        return cr_jax.model.gravity_energy(
            robot, cr_jax.model.forward_kinematics(x, robot.segment_length)
        )

    return -jax.grad(v_el)(q), -jax.grad(v_gr)(q)


@jax.jit
def forces_and_energies(robot, q):
    kin = cr_jax.model.forward_kinematics(q, robot.segment_length)
    return (
        cr_jax.model.elastic_forces(robot, q),
        cr_jax.model.gravity_forces(robot, kin),
        cr_jax.model.elastic_energy(robot, q),
        cr_jax.model.gravity_energy(robot, kin),
        kin.positions,
    )


@pytest.mark.parametrize("robot_name", ["paper_robot", "two_segment_robot"])
def test_elastic_and_gravity_forces_are_minus_gradients(request, robot_name):
    robot = request.getfixturevalue(robot_name)
    rng = np.random.default_rng(21)
    for _ in range(3):
        q = jnp.asarray(helpers.random_q(rng, robot.n_disks))
        fe, fg, ve, vg, pos = (np.asarray(a) for a in forces_and_energies(robot, q))
        ge, gg = (np.asarray(a) for a in energy_gradients(robot, q))
        np.testing.assert_allclose(fe, ge, rtol=1e-14, atol=0)
        # Gravity through the O(N) wrench sum vs reverse-mode autodiff of Σ m g·p.
        np.testing.assert_allclose(fg, gg, rtol=0, atol=1e-13 * np.max(np.abs(gg)))
        # The energies themselves, written out (V_el of docs/model.md §3.2; V_g = −Σ m g·p).
        length = np.asarray(robot.segment_length)
        ei = np.asarray(robot.youngs_modulus * robot.area_moment)
        gj = np.asarray(robot.shear_modulus * robot.polar_moment)
        qn = np.asarray(q)
        v_expected = np.sum(0.5 * ei * length * (qn[:, 0] ** 2 + qn[:, 1] ** 2)
                            + 0.5 * gj * qn[:, 2] ** 2 / length)
        np.testing.assert_allclose(ve, v_expected, rtol=1e-14)
        np.testing.assert_allclose(
            vg,
            -np.sum(np.asarray(robot.disk_mass) * (pos[1:] @ np.asarray(robot.gravity))),
            rtol=1e-14,
        )


def test_gravity_pulls_the_straight_robot_down(paper_robot):
    # Straight horizontal robot, g along −x0: gravity bends every subsegment toward −x (β < 0),
    # with a moment growing toward the base; it neither bends in y nor twists.
    _, fg, _, _, _ = (np.asarray(a) for a in forces_and_energies(paper_robot, jnp.zeros((8, 3))))
    assert np.all(fg[:, 0] < 0)
    assert np.all(np.diff(fg[:, 0]) > 0)
    np.testing.assert_allclose(fg[:, 1:], 0.0, atol=1e-18)
    # Subsegment 1 carries the moment of all disks about the base: Σ m g z_i, times ∂ω/∂β = L0.
    z = 0.03 * np.arange(1, 9)
    np.testing.assert_allclose(fg[0, 0], -0.03 * np.sum(1.669e-3 * 9.81 * (z - 0.015)),
                               rtol=1e-12)


@pytest.mark.parametrize("robot_name", ["paper_robot", "two_segment_robot"])
def test_frictionless_cable_force_is_minus_tension_times_length_gradient(request, robot_name):
    robot = request.getfixturevalue(robot_name)
    n, c = robot.n_disks, robot.n_cables
    mask = np.asarray(robot.segment_mask, dtype=float)
    rng = np.random.default_rng(22)
    zero = jnp.zeros((n - 1, c))
    for trial in range(4):
        q = jnp.asarray(helpers.random_q(rng, n, curvature=25.0, twist=0.6))
        applied = rng.uniform(0.5, 10.0, c)
        if trial == 0:
            applied[1:] = 0.0  # one cable alone
        qc = np.asarray(helpers.cable_forces(robot, q, jnp.asarray(applied), zero))
        # ℓ_j = Σ_{i <= tie_j} d_ij, so −T·∂ℓ/∂q from the Jacobian of the segment lengths.
        dd = np.asarray(segment_length_jacobian(robot, q))  # (N, C, N, 3)
        dl = np.einsum("ic,icka->cka", mask, dd)
        expected = -np.einsum("c,cka->ka", applied, dl)
        scale = np.max(np.abs(expected))
        assert scale > 0
        np.testing.assert_allclose(qc, expected, rtol=0, atol=1e-12 * scale)
        # A cable tied to disk t does not act on the coordinates of subsegments beyond t...
        for j, tie in enumerate(robot.tie_disk):
            if tie < n and applied[j] > 0:
                single = np.zeros(c)
                single[j] = applied[j]
                qj = np.asarray(helpers.cable_forces(robot, q, jnp.asarray(single), zero))
                np.testing.assert_array_equal(qj[tie:], 0.0)
                assert np.max(np.abs(qj[:tie])) > 0


@pytest.mark.parametrize("robot_name", ["paper_robot", "two_segment_robot"])
@pytest.mark.parametrize("mode", ["loading", "unloading", "random"])
def test_cable_force_with_friction_is_sum_over_tensioned_segments(request, robot_name, mode):
    """For any tension distribution, each straight segment acts like a spring of tension T_i:
    Q = −Σ_i T_i ∂d_i/∂q (tensions held fixed). This checks eqs. (39)-(40) with friction,
    including the moment arms, independently of the wrench assembly."""
    robot = request.getfixturevalue(robot_name)
    n, c = robot.n_disks, robot.n_cables
    rng = np.random.default_rng(23)
    if mode == "random":
        s = jnp.asarray(rng.uniform(-1, 1, (n - 1, c)))
    else:
        s = friction_sign(robot, mode)
    for _ in range(3):
        q = jnp.asarray(helpers.random_q(rng, n, curvature=25.0, twist=0.6))
        applied = jnp.asarray(rng.uniform(0.5, 10.0, c))
        qc = np.asarray(helpers.cable_forces(robot, q, applied, s))
        seg = np.asarray(helpers.segment_tensions(robot, q, applied, s))
        dd = np.asarray(segment_length_jacobian(robot, q))
        expected = -np.einsum("ic,icka->ka", seg, dd)
        np.testing.assert_allclose(qc, expected, rtol=0, atol=1e-12 * np.max(np.abs(expected)))
        # Friction really changed the tensions (so the check above is not the frictionless one).
        assert np.max(np.abs(seg - np.asarray(applied) * robot.segment_mask)) > 1e-3


def test_friction_reduces_the_cable_force_when_loading(paper_robot):
    # Planar bend toward cable 1: loading transmits less tension to the distal disks, so the
    # generalized force on every distal subsegment is smaller in magnitude than frictionless.
    q = jnp.zeros((8, 3)).at[:, 0].set(8.0)
    applied = jnp.array([10.0, 0.0, 0.0])
    qn = np.asarray(helpers.cable_forces(paper_robot, q, applied, jnp.zeros((7, 3))))
    ql = np.asarray(helpers.cable_forces(paper_robot, q, applied,
                                         friction_sign(paper_robot, "loading")))
    qu = np.asarray(helpers.cable_forces(paper_robot, q, applied,
                                         friction_sign(paper_robot, "unloading")))
    assert np.all(qn[:, 0] > 0)  # the cable at +x bends toward +x
    assert np.all(ql[1:, 0] < qn[1:, 0]) and np.all(qu[1:, 0] > qn[1:, 0])


@jax.jit
def tip_jacobians(robot, q):
    def tip_pose(x):
        kin = cr_jax.model.forward_kinematics(x, robot.segment_length)
        return kin.positions[-1], kin.rotations[-1]

    (p, r), (jp, jr) = tip_pose(q), jax.jacfwd(tip_pose)(q)
    return p, r, jp, jr


@jax.jit
def external_q(robot, q, load):
    kin = cr_jax.model.forward_kinematics(q, robot.segment_length)
    return cr_jax.model.external_forces(robot, kin, load)


def test_external_tip_load_is_jacobian_transpose(paper_robot):
    rng = np.random.default_rng(24)
    q = jnp.asarray(helpers.random_q(rng, 8))
    _, r, jp, jr = (np.asarray(a) for a in tip_jacobians(paper_robot, q))
    # Angular Jacobian of the tip from ∂R/∂q Rᵀ (independent of the library's partials).
    jw = np.stack([[helpers.vee_np(jr[:, :, k, a] @ r.T) for a in range(3)] for k in range(8)])
    force = np.array([0.3, -1.2, 0.5])
    moment = np.array([0.02, 0.01, -0.03])
    load = cr_jax.ExternalLoad.tip(paper_robot, force=force, moment=moment)
    got = np.asarray(external_q(paper_robot, q, load))
    expected = np.einsum("xka,x->ka", jp, force) + np.einsum("kax,x->ka", jw, moment)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-13 * np.max(np.abs(expected)))
    # A load on disk 3 only acts on subsegments 1..3.
    load3 = cr_jax.ExternalLoad.at_disk(paper_robot, 3, force=force, moment=moment)
    got3 = np.asarray(external_q(paper_robot, q, load3))
    np.testing.assert_array_equal(got3[3:], 0.0)
    zero = np.asarray(external_q(paper_robot, q, cr_jax.ExternalLoad.zero(paper_robot)))
    np.testing.assert_array_equal(zero, 0.0)


@pytest.mark.parametrize("disk", [0, 9, -2])
def test_external_load_rejects_bad_disk(paper_robot, disk):
    with pytest.raises(ValueError, match=r"disk must be in 1..8"):
        cr_jax.ExternalLoad.at_disk(paper_robot, disk, force=(1.0, 0.0, 0.0))


def test_external_load_rejects_bad_shape(paper_robot):
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        cr_jax.ExternalLoad.tip(paper_robot, force=(1.0, 0.0))


@jax.jit
def terms_and_total(robot, q, tensions, s):
    terms = cr_jax.model.force_terms(robot, q, tensions, friction=s)
    return terms, cr_jax.model.generalized_forces(robot, q, tensions, friction=s)


def test_force_terms_add_up(paper_robot):
    rng = np.random.default_rng(25)
    q = jnp.asarray(helpers.random_q(rng, 8))
    applied = jnp.array([3.0, 1.0, 7.0])
    s = friction_sign(paper_robot, "loading")
    terms, total = terms_and_total(paper_robot, q, applied, s)
    np.testing.assert_allclose(np.asarray(terms.total), np.asarray(total), rtol=0,
                               atol=1e-14 * float(jnp.max(jnp.abs(total))))
    np.testing.assert_allclose(np.asarray(terms.cables),
                               np.asarray(helpers.cable_forces(paper_robot, q, applied, s)),
                               rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(np.asarray(terms.segment_tensions),
                               np.asarray(helpers.segment_tensions(paper_robot, q, applied, s)),
                               rtol=1e-14)
    np.testing.assert_array_equal(np.asarray(terms.external), 0.0)


def _paper_torsion_forces(robot, q):
    """Generalized forces of the paper's torsion moments (eq. 25): ±G Jzz ε_i / L_i about the
    axes ẑ_{i-1} (on disk i-1) and ẑ_i (on disk i) of the two disks of subsegment i."""
    kin = cr_jax.model.forward_kinematics(q, robot.segment_length)
    z = kin.rotations[:, :, 2]  # (N+1, 3): disk axes, base disk 0 first
    tau = (robot.torsional_stiffness / robot.segment_length * q[:, 2])[:, None]  # (N, 1) N m
    moments = -tau * z[1:]  # on disk i, about its own axis
    moments = moments.at[:-1].add(tau[1:] * z[1:-1])  # the reaction on disk i-1 (i >= 2)
    return cr_jax.model.generalized_forces_from_wrenches(kin, jnp.zeros_like(moments), moments)


def test_paper_torsion_moments_are_not_conservative(small_robot):
    """Deviation D5 (docs/model.md §3.2): for a straight twisted robot the torsion moments of
    eq. 25 equal −∂V/∂q, but once a twisted subsegment bends their generalized force has a
    non-symmetric Jacobian (no potential has one) and the pair exerts a net moment
    G Jzz ε (ẑ_{i-1} − ẑ_i)/L on the robot, while cr_jax's −K q is a gradient."""
    robot = small_robot
    n = robot.n_disks
    twist = jnp.zeros((n, 3)).at[:, 2].set(jnp.array([0.2, -0.15, 0.1, 0.25]))
    k_twist = robot.stiffness[:, 2] * twist[:, 2]
    np.testing.assert_allclose(_paper_torsion_forces(robot, twist)[:, 2], -k_twist,
                               rtol=1e-12)
    np.testing.assert_allclose(_paper_torsion_forces(robot, twist)[:, :2], 0.0, atol=1e-18)
    bent = twist.at[:, 0].set(10.0).at[:, 1].set(jnp.array([0.0, 3.0, -4.0, 2.0]))
    # jit: one compilation instead of one per eager operation.
    jac = jax.jit(jax.jacfwd(_paper_torsion_forces, argnums=1))(robot, bent).reshape(3 * n, 3 * n)
    # Compare in radian units of the coordinates (L0 β, L0 γ, ε), where a gradient field has a
    # symmetric Jacobian.
    scale = jnp.stack([robot.segment_length, robot.segment_length, jnp.ones(n)], -1).reshape(-1)
    jac = jac / scale[:, None] / scale[None, :]
    asymmetry = float(jnp.max(jnp.abs(jac - jac.T)) / jnp.max(jnp.abs(jac)))
    assert asymmetry > 1e-2, asymmetry
    elastic = jax.jit(jax.jacfwd(cr_jax.model.elastic_forces, argnums=1))(robot, bent)
    elastic = elastic.reshape(3 * n, 3 * n)
    elastic = elastic / scale[:, None] / scale[None, :]
    assert float(jnp.max(jnp.abs(elastic - elastic.T))) == 0.0
    kin = cr_jax.model.forward_kinematics(bent, robot.segment_length)
    z = kin.rotations[:, :, 2]
    tau = robot.torsional_stiffness / robot.segment_length * bent[:, 2]
    net = jnp.sum(tau[:, None] * (z[:-1] - z[1:]), axis=0)  # over all pairs, base included
    assert float(jnp.linalg.norm(net)) > 0.1 * float(jnp.max(jnp.abs(tau)))
