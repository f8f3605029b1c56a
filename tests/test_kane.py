"""Kane's equations (cr_jax._kane): mass matrix, forcing vector, power bookkeeping.

The references are independent of the code under test: the kinetic energy is built from the
disk poses alone (forward-mode velocities of `forward_kinematics`, ω = vee(Ṙ Rᵀ)), the
potential from the strain energy, the disk heights and the cable path lengths, and Lagrange's
equations are obtained from them by automatic differentiation.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cr_jax
from cr_jax.model import vee


def _random_state(robot, seed, q_scale=(4.0, 4.0, 0.2), rate_scale=(40.0, 40.0, 2.0)):
    """A bent, twisted, moving state: curvatures of a few 1/m (~0.1 rad per subsegment)."""
    rng = np.random.default_rng(seed)
    n = robot.n_disks
    q = rng.normal(size=(n, 3)) * np.asarray(q_scale)
    qd = rng.normal(size=(n, 3)) * np.asarray(rate_scale)
    return jnp.asarray(q), jnp.asarray(qd)


def _kinetic_reference(robot, q, qd):
    """½ Σ m |ṗ|² + ½ ωᵀ I ω from the poses only (no partial velocities)."""
    kin, dkin = jax.jvp(
        lambda x: cr_jax.model.forward_kinematics(x, robot.segment_length), (q,), (qd,)
    )
    rot, drot = kin.rotations[1:], dkin.rotations[1:]
    omega = vee(jnp.einsum("nab,ncb->nac", drot, rot))
    body = jnp.einsum("nba,nb->na", rot, omega)
    diag = jnp.stack([robot.disk_inertia_radial, robot.disk_inertia_radial,
                      robot.disk_inertia_axial], -1)
    lin = jnp.sum(robot.disk_mass * jnp.sum(dkin.positions[1:] ** 2, -1))
    return 0.5 * lin + 0.5 * jnp.sum(diag * body * body)


def _potential_reference(robot, q, tensions, tip_force):
    """Elastic + gravity + constant frictionless cable tensions (T·ℓ) + constant tip force."""
    kin = cr_jax.model.forward_kinematics(q, robot.segment_length)
    stiff = robot.stiffness
    elastic = 0.5 * jnp.sum(stiff * q * q)
    gravity = -jnp.sum(robot.disk_mass * (kin.positions[1:] @ robot.gravity))
    cables = jnp.sum(tensions * cr_jax.model.cable_lengths(robot, kin))
    return elastic + gravity + cables - jnp.dot(tip_force, kin.positions[-1])


def _lagrange_forcing(robot, q, qd, tensions, tip_force):
    """V from Lagrange: M q̈ = ∂L/∂q − (∂²L/∂q̇∂q) q̇ for L = T − V (conservative loads)."""
    n3 = q.size

    def lagrangian(x, xd):
        return _kinetic_reference(robot, x, xd) - _potential_reference(robot, x, tensions,
                                                                       tip_force)

    dl_dq = jax.grad(lagrangian, 0)(q, qd)
    mixed = jax.jacfwd(jax.grad(lagrangian, 1), 0)(q, qd).reshape(n3, n3)
    return dl_dq.reshape(n3) - mixed @ qd.reshape(n3)


# Jitted once per robot shape and shared by the tests (eager autodiff would re-dispatch every
# primitive; jit keeps the module at a few compilations).
_mass = eqx.filter_jit(cr_jax.model.mass_matrix)
_hess_kinetic = eqx.filter_jit(jax.hessian(_kinetic_reference, argnums=2))
_lagrange = eqx.filter_jit(_lagrange_forcing)


@eqx.filter_jit
def _forcing(robot, q, qd, tensions, friction="sat", damping=True, load=None):
    return cr_jax.model.forcing_vector(
        robot, q, qd, tensions, cr_jax.ModelOptions(friction=friction, damping=damping, load=load)
    )


@eqx.filter_jit
def _state(robot, q, qd, tensions, friction="sat", damping=True):
    return cr_jax.model.kane_state(
        robot, q, qd, tensions, cr_jax.ModelOptions(friction=friction, damping=damping)
    )


@pytest.fixture(scope="module")
def tiny_robot():
    """3 disks of the paper robot: the smallest chain with a middle disk (keeps compiles short)."""
    return cr_jax.paper_robot(n_disks=3)


@pytest.fixture(scope="module", params=["tiny", "two_segment"])
def robot(request, tiny_robot, two_segment_robot):
    return tiny_robot if request.param == "tiny" else two_segment_robot


def test_mass_matrix_symmetric_positive_definite(robot):
    for seed in range(3):
        q, _ = _random_state(robot, seed)
        m = np.asarray(_mass(robot, q))
        np.testing.assert_array_equal(m, m.T)
        eig = np.linalg.eigvalsh(m)
        # The smallest eigenvalue is a twist of the last disk, ~Izz = 1.6e-7 kg m² (in the
        # radian scale); in curvature units ~ Ixx L0² ~ 1e-11. Both are far above roundoff.
        assert eig.min() > 1e-6 * eig.max() > 0
    m0 = np.asarray(_mass(robot, jnp.zeros((robot.n_disks, 3))))
    assert np.all(np.isfinite(m0)) and np.linalg.eigvalsh(m0).min() > 0


def test_mass_matrix_is_hessian_of_kinetic_energy(tiny_robot):
    robot = tiny_robot
    n3 = 3 * robot.n_disks
    for seed in range(3):
        q, qd = _random_state(robot, seed)
        hess = _hess_kinetic(robot, q, qd).reshape(n3, n3)
        m = _mass(robot, q)
        # Both are exact; the difference is roundoff of O(N) products (~1e-15 relative).
        np.testing.assert_allclose(m, hess, rtol=0, atol=1e-12 * float(jnp.max(jnp.abs(m))))
        t = cr_jax.model.kinetic_energy(robot, q, qd)
        np.testing.assert_allclose(t, 0.5 * qd.reshape(n3) @ m @ qd.reshape(n3), rtol=1e-12)
        np.testing.assert_allclose(t, _kinetic_reference(robot, q, qd), rtol=1e-12)


def test_kane_equals_lagrange_for_conservative_loads(two_segment_robot):
    """Kane's V_wgt (velocity products, elasticity, gravity, frictionless cables, a constant tip
    force) equals Lagrange's equations from autodiff of L = T − V, to roundoff. The two-segment
    robot (non-uniform, cables tied to disks 2 and 4) exercises every routing case."""
    robot = two_segment_robot
    c = robot.n_cables
    tensions = jnp.linspace(1.0, 4.0, c)
    tip_force = jnp.array([0.05, -0.03, 0.02])
    load = cr_jax.ExternalLoad.tip(robot, force=tip_force)
    for seed in range(3):
        q, qd = _random_state(robot, seed)
        kane = _forcing(robot, q, qd, tensions, friction="none", damping=False,
                        load=load).reshape(-1)
        lagrange = _lagrange(robot, q, qd, tensions, tip_force)
        scale = float(jnp.max(jnp.abs(lagrange)))
        # Two exact formulations of the same equations: agreement to ~1e-13 of the largest term.
        np.testing.assert_allclose(kane, lagrange, rtol=0, atol=1e-11 * scale)


def test_velocity_products_are_quadratic_in_rates():
    """At zero load V(q, q̇) − V(q, 0) is the velocity-product term: homogeneous of degree 2."""
    robot = cr_jax.paper_robot(n_disks=3, gravity=(0.0, 0.0, 0.0), bending_damping=0.0,
                               torsion_damping=0.0)
    q, qd = _random_state(robot, 7)
    zero_t = jnp.zeros(robot.n_cables)

    def vp(x):
        return _forcing(robot, q, x, zero_t, friction="none") - _forcing(
            robot, q, 0 * x, zero_t, friction="none"
        )

    np.testing.assert_allclose(vp(3.0 * qd), 9.0 * vp(qd), rtol=1e-10,
                               atol=1e-14 * float(jnp.max(jnp.abs(vp(qd)))))


def test_damping_forces_and_power(tiny_robot):
    robot = tiny_robot
    q, qd = _random_state(robot, 3)
    zero = jnp.zeros(robot.n_cables)
    st = _state(robot, q, qd, zero, friction="none")
    with_damping = _forcing(robot, q, qd, zero, friction="none")
    without = _forcing(robot, q, qd, zero, friction="none", damping=False)
    length = np.asarray(robot.segment_length)
    cb, ct = float(robot.bending_damping), float(robot.torsion_damping)
    expected = -np.stack([cb * length * qd[:, 0], cb * length * qd[:, 1],
                          ct * np.ones_like(length) * qd[:, 2]], -1)
    # The difference of two forcing vectors ~1e-2 carries their roundoff (~1e-18).
    np.testing.assert_allclose(with_damping - without, expected, rtol=0,
                               atol=1e-12 * float(jnp.max(jnp.abs(with_damping))))
    rayleigh = -np.sum(cb * length * (qd[:, 0] ** 2 + qd[:, 1] ** 2) + ct * qd[:, 2] ** 2)
    np.testing.assert_allclose(st.power_damping, rayleigh, rtol=1e-12)
    assert float(st.power_damping) < 0


def test_friction_power_never_positive(two_segment_robot):
    """With sat friction the cables' power on the disks minus the actuators' power (an
    independent path: disk wrenches vs. path lengths) is ≤ 0 at every state, and equals the
    contact-by-contact sum −Σ ΔT·ḋ_dsk with ΔT = s |F_fr|."""
    robot = two_segment_robot
    c = robot.n_cables
    tensions = jnp.linspace(2.0, 6.0, c)
    worst = -np.inf
    for seed in range(8):
        # Slow states too (|ḋ| < ḋ_sat: the viscous range of sat) and fast ones (saturated).
        rate_scale = (0.5, 0.5, 0.05) if seed % 2 else (60.0, 60.0, 3.0)
        q, qd = _random_state(robot, 100 + seed, rate_scale=rate_scale)
        for law in ("sat", "smooth"):
            st = _state(robot, q, qd, tensions, friction=law)
            p = float(st.power_friction)
            seg = np.asarray(st.segment_tensions)
            jump = seg[1:] - seg[:-1]  # ΔT across each contact
            contact_sum = -np.sum(jump * np.asarray(st.sliding_rate) * robot.contact_mask)
            np.testing.assert_allclose(p, contact_sum, rtol=1e-9, atol=1e-15)
            worst = max(worst, p)
    assert worst <= 1e-15


def test_friction_damping_matrix_is_exact_rate_jacobian(two_segment_robot):
    """The analytic C_fric used for Newton matrices equals −∂Q_cable/∂q̇ (autodiff)."""
    robot = two_segment_robot
    c = robot.n_cables
    tensions = jnp.linspace(2.0, 6.0, c)
    q, qd = _random_state(robot, 5, rate_scale=(0.3, 0.3, 0.02))
    n3 = q.size
    zero = jnp.zeros(c)

    @jax.jit
    def both(x):
        def q_cable(z):  # forcing(T) − forcing(0) removes everything but the cable force
            return cr_jax.model.forcing_vector(
                robot, q, z, tensions, cr_jax.ModelOptions(friction="sat", damping=False)
            ) - cr_jax.model.forcing_vector(
                robot, q, z, zero, cr_jax.ModelOptions(friction="sat", damping=False)
            )

        _, a_qd = cr_jax.model.jacobian_blocks(
            robot, q, x, tensions, cr_jax.ModelOptions(friction="sat", damping=False)
        )
        return -jax.jacfwd(q_cable)(x).reshape(n3, n3), a_qd, cr_jax.model.mass_matrix(robot, q)

    exact, a_qd, m = both(qd)
    np.testing.assert_allclose(-m @ a_qd, exact, rtol=0,
                               atol=1e-9 * float(jnp.max(jnp.abs(exact))))


@eqx.filter_jit
def _acc_and_jacobians(robot, q, qd, tensions, friction="sat"):
    """q̈, its exact Jacobians (forward mode), the approximate Newton blocks and Kane's terms
    (`kane_state`) of one friction law, one compile."""
    options = cr_jax.ModelOptions(friction=friction)

    def acc(x, xd):
        return cr_jax.model.accelerations(robot, x, xd, tensions, options)

    return (
        acc(q, qd),
        jax.jacfwd(acc, 0)(q, qd),
        jax.jacfwd(acc, 1)(q, qd),
        *cr_jax.model.jacobian_blocks(robot, q, qd, tensions, options),
        cr_jax.model.kane_state(robot, q, qd, tensions, options),
    )


def test_jacobian_blocks_exact_at_rest(tiny_robot):
    """At q̇ = 0 the approximate Newton blocks are the exact Jacobian of q̈ (the terms they drop
    vanish there)."""
    robot = tiny_robot
    q, _ = _random_state(robot, 11)
    n3 = q.size
    _, exact_q, exact_qd, a_q, a_qd, _ = _acc_and_jacobians(robot, q, jnp.zeros_like(q),
                                                            jnp.array([3.0, 1.0, 0.0]))
    for exact, approx in ((exact_q, a_q), (exact_qd, a_qd)):
        exact = exact.reshape(n3, n3)
        np.testing.assert_allclose(approx, exact, rtol=0,
                                   atol=1e-8 * float(jnp.max(jnp.abs(exact))))


def test_finite_and_smooth_at_straight_robot(tiny_robot):
    """q = 0, q̇ = 0, zero tension: everything finite, including first derivatives."""
    robot = tiny_robot
    z = jnp.zeros((robot.n_disks, 3))
    t0 = jnp.zeros(robot.n_cables)
    out = _acc_and_jacobians(robot, z, z, t0)
    assert all(bool(jnp.all(jnp.isfinite(a))) for a in jax.tree_util.tree_leaves(out))
    for law in ("smooth", "none"):
        assert bool(jnp.all(jnp.isfinite(_forcing(robot, z, z, t0, friction=law))))
    # Straight and unloaded but for gravity (along −x0): the motion starts in the x0-z0 plane,
    # the base subsegment bending down (β̈_1 < 0).
    acc = np.asarray(out[0])
    assert acc[0, 0] < 0 and np.allclose(acc[:, 1:], 0.0, atol=1e-9 * np.abs(acc).max())


def test_smooth_saturation():
    x = jnp.linspace(-2.0, 2.0, 4001)
    s = cr_jax.model.smooth_saturation(x)
    c = cr_jax.model.SMOOTH_CORNER
    inside = np.abs(np.asarray(x)) <= 1 - c
    outside = np.abs(np.asarray(x)) >= 1 + c
    np.testing.assert_allclose(s[inside], x[inside], rtol=0, atol=1e-15)
    np.testing.assert_allclose(s[outside], np.sign(x[outside]), rtol=0, atol=1e-15)
    assert float(jnp.max(jnp.abs(s - cr_jax.model.saturation(x)))) <= c / 4 + 1e-12
    ds = jax.jit(jax.vmap(jax.grad(cr_jax.model.smooth_saturation)))(x)
    assert float(jnp.max(jnp.abs(jnp.diff(ds)))) < 0.01  # C¹: no jump in the slope
    assert math.isclose(float(jax.grad(cr_jax.model.smooth_saturation)(0.0)), 1.0)


def test_local_rates_match_forward_mode():
    """The hand-written arc rates of `chain_motion` equal forward mode through
    `local_transform`, on both sides of the series/closed-form switch (θ² = 1) and at θ = 0."""
    from cr_jax.model import chain_motion, local_transform

    length = jnp.full((6,), 0.03)
    # θ² = L0² (β² + γ²): 0, tiny, just below/above the switch, large.
    theta = np.array([0.0, 1e-4, 0.999, 1.001, 2.5, 4.0])
    rng = np.random.default_rng(3)
    phi = rng.uniform(0, 2 * np.pi, size=6)
    kappa = theta / 0.03
    q = jnp.asarray(np.stack([kappa * np.cos(phi), kappa * np.sin(phi),
                              rng.normal(size=6) * 0.3], -1))
    qd = jnp.asarray(rng.normal(size=(6, 3)) * np.array([30.0, 30.0, 2.0]))

    def local(x):
        _, _, w, dp = local_transform(x, length)
        return jnp.einsum("nab,nb->na", w, qd), jnp.einsum("nab,nb->na", dp, qd)

    primal, tangent = jax.jit(lambda x, dx: jax.jvp(local, (x,), (dx,)))(q, qd)

    # Each subsegment alone (a one-subsegment chain: its proximal frame is the base frame), so
    # chain_motion returns exactly its local rates: ω = w q̇, ṗ, α⁰ and p̈⁰.
    def alone(qi, qdi, li):
        _, vel, omega, acc0, alpha0 = chain_motion(qi[None], qdi[None], li[None])
        return omega[0], vel[0], alpha0[0], acc0[0]

    got = jax.jit(jax.vmap(alone))(q, qd, length)
    for g, want in zip(got, primal + tangent):
        np.testing.assert_allclose(np.asarray(g), np.asarray(want), rtol=1e-12,
                                   atol=1e-12 * float(jnp.max(jnp.abs(want))))


def test_chain_motion_matches_nested_forward_mode(two_segment_robot):
    """Velocities and q̈ = 0 accelerations of the recursion equal the first and second
    directional derivatives of `forward_kinematics` along q̇; the composite-inertia mass
    matrix equals the one from the partial velocities. On the two-segment robot (non-uniform
    disks and subsegments: the general case of the recursion; one compile)."""
    robot = two_segment_robot
    q, qd = _random_state(robot, 7)
    length = robot.segment_length

    def pose(x):
        kin = cr_jax.model.forward_kinematics(x, length)
        return kin.positions[1:], kin.rotations[1:]

    def rates(x):
        return jax.jvp(pose, (x,), (qd,))

    @jax.jit  # one compilation instead of one per eager operation
    def both(q, qd):
        ref_kin = cr_jax.model.forward_kinematics(q, length)
        motion = cr_jax.model.chain_motion(q, qd, length)
        v, w = cr_jax.model.partial_velocities(ref_kin)
        masses = (
            cr_jax.model.mass_matrix_from(robot, ref_kin, v, w),
            cr_jax.model.mass_matrix_composite(robot, motion[0]),
        )
        return jax.jvp(rates, (q,), (qd,)), motion, ref_kin, masses

    (((p, rot), (dp, drot)), (_, (ddp, ddrot))), motion, ref_kin, (m_ref, m) = both(q, qd)
    kin, vel, omega, acc0, alpha0 = motion
    for a, b in zip(jax.tree_util.tree_leaves(kin), jax.tree_util.tree_leaves(ref_kin)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-13, atol=1e-15)
    tol = dict(rtol=1e-11)
    np.testing.assert_allclose(np.asarray(vel), np.asarray(dp), atol=1e-12, **tol)
    np.testing.assert_allclose(np.asarray(omega),
                               np.asarray(vee(jnp.einsum("nab,ncb->nac", drot, rot))),
                               atol=1e-12, **tol)
    np.testing.assert_allclose(np.asarray(acc0), np.asarray(ddp), atol=1e-10, **tol)
    np.testing.assert_allclose(np.asarray(alpha0),
                               np.asarray(vee(jnp.einsum("nab,ncb->nac", ddrot, rot))),
                               atol=1e-10, **tol)
    np.testing.assert_allclose(np.asarray(m), np.asarray(m_ref), rtol=1e-12,
                               atol=1e-13 * float(jnp.max(jnp.abs(m_ref))))
    np.testing.assert_array_equal(np.asarray(m), np.asarray(m.T))


class _ClipLaw(cr_jax.AbstractRateLaw):
    """A friction law defined outside cr_jax: the paper's clip, in one method."""

    def saturation(self, x):
        return jnp.clip(x, -1.0, 1.0)


def test_a_friction_law_is_one_class(tiny_robot):
    """A user's `AbstractRateLaw` with the paper's clip is a complete law: Kane's terms, q̈ and
    its Jacobians and the Newton blocks equal those of `SaturatedFriction` to the bit; laws
    compare by type."""
    robot = tiny_robot
    q, qd = _random_state(robot, 11)
    tensions = jnp.array([4.0, 1.0, 2.0])
    assert cr_jax.ModelOptions(friction=_ClipLaw()) == cr_jax.ModelOptions(friction=_ClipLaw())
    assert cr_jax.ModelOptions(friction=_ClipLaw()) != cr_jax.ModelOptions(friction="sat")
    ours = _acc_and_jacobians(robot, q, qd, tensions, _ClipLaw())
    paper = _acc_and_jacobians(robot, q, qd, tensions, "sat")
    ours, paper = jax.tree_util.tree_leaves(ours), jax.tree_util.tree_leaves(paper)
    assert len(ours) == len(paper)
    for a, b in zip(ours, paper):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
