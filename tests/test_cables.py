"""Cables (eqs. 28-40, docs/model.md §4): routing geometry, contact angles, belt friction, the
friction fixed point (Table II) and the sign of friction."""

from __future__ import annotations

import math

import helpers
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cr_jax
from cr_jax.model import friction_sign

MU = 0.15
TABLE_II = [33.47, 5.059, 0.5028, 3.788e-2, 2.338e-3, 1.241e-4, 5.867e-6, 2.524e-7, 1.049e-8]


def geometry(robot, q):
    return [np.asarray(a) for a in helpers.geometry(robot, jnp.asarray(q))]


def test_straight_robot_routing(paper_robot):
    holes, f, d, eta, length = geometry(paper_robot, jnp.zeros((8, 3)))
    rh = 0.0125
    base = rh * np.array([[1, 0, 0], [-0.5, math.sqrt(3) / 2, 0], [-0.5, -math.sqrt(3) / 2, 0]])
    np.testing.assert_allclose(holes[0], base, atol=1e-17)  # eq. (28) on the base disk
    np.testing.assert_allclose(holes[3], base + [0, 0, 0.09], atol=1e-16)
    np.testing.assert_allclose(f, np.broadcast_to([0.0, 0.0, 1.0], f.shape), atol=1e-15)
    np.testing.assert_allclose(d, 0.03, rtol=1e-14)
    np.testing.assert_allclose(eta, 0.0, atol=1e-15)  # round-off in the hole differences
    np.testing.assert_allclose(length, 0.24, rtol=1e-14)


@pytest.mark.parametrize("cable, kappa", [(0, 9.0), (1, 9.0), (2, -6.0), (0, -12.0)])
def test_planar_arc_cable_length_and_contact_angle(paper_robot, cable, kappa):
    """Equal curvature κ along x: the holes of cable j lie on a circle of radius 1/κ − r cos α_j
    (in the plane y = r sin α_j), so each segment is a chord 2(1/κ − r cos α) sin(θ/2) and the
    cable turns by exactly θ = κ L0 at every disk."""
    q = jnp.zeros((8, 3)).at[:, 0].set(kappa)
    _, _, d, eta, lengths = geometry(paper_robot, q)
    alpha = [0.0, 2 * math.pi / 3, 4 * math.pi / 3][cable]
    theta = kappa * 0.03
    chord = 2 * (1 / kappa - 0.0125 * math.cos(alpha)) * math.sin(theta / 2)
    np.testing.assert_allclose(d[:, cable], chord, rtol=1e-13)
    np.testing.assert_allclose(eta[:, cable], abs(theta), rtol=1e-12)
    length = lengths[cable]
    np.testing.assert_allclose(length, 8 * chord, rtol=1e-13)
    # Bending toward the cable shortens it (cable 1 sits at +x: κ > 0 bends toward it).
    assert (length < 0.24) == (kappa * math.cos(alpha) > 0)


def test_contact_angle_equals_arccos_and_is_differentiable_when_straight(paper_robot):
    rng = np.random.default_rng(2)
    q = helpers.random_q(rng, 8, curvature=15.0)
    _, f, _, eta, _ = geometry(paper_robot, q)
    cos = np.clip(np.sum(f[1:] * f[:-1], -1), -1, 1)
    np.testing.assert_allclose(eta, np.arccos(cos), atol=1e-7)  # arccos itself loses ~√eps
    np.testing.assert_allclose(np.cos(eta), cos, atol=1e-15)

    def total_angle(x):
        return jnp.sum(helpers.geometry(paper_robot, x)[3])

    g0 = np.asarray(jax.grad(total_angle)(jnp.zeros((8, 3))))
    assert np.all(np.isfinite(g0))  # η = |something| has a kink at 0 but never a NaN/inf


def test_cable_tied_to_intermediate_disk(two_segment_robot):
    robot = two_segment_robot
    rng = np.random.default_rng(8)
    q = jnp.asarray(helpers.random_q(rng, 4))
    _, _, d, eta, lengths = geometry(robot, q)
    np.testing.assert_allclose(lengths, [d[:2, 0].sum(), d[:, 1].sum(), d[:2, 2].sum(),
                                         d[:, 3].sum()], rtol=1e-15)
    applied = jnp.array([3.0, 4.0, 5.0, 6.0])
    seg = np.asarray(helpers.segment_tensions(robot, q, applied, friction_sign(robot, "loading")))
    # Cables 1, 3 end at disk 2: tension in segments 1, 2 only, one contact (disk 1) of friction.
    for j in (0, 2):
        np.testing.assert_array_equal(seg[2:, j], 0.0)
        np.testing.assert_allclose(seg[:2, j], applied[j] * np.exp(-MU * np.array(
            [0.0, eta[0, j]])), rtol=1e-13)
    for j in (1, 3):
        np.testing.assert_allclose(
            seg[:, j], applied[j] * np.exp(-MU * np.concatenate([[0.0], np.cumsum(eta[:, j])])),
            rtol=1e-13)


# -- tensions along a cable ---------------------------------------------------------------------


def random_eta(rng, shape, top=0.6):
    return jnp.asarray(rng.uniform(0.0, top, shape))


@pytest.mark.parametrize("s_value", [-1.0, 0.0, 1.0])
def test_exact_tensions_are_the_capstan_law(paper_robot, s_value):
    rng = np.random.default_rng(9)
    eta = random_eta(rng, (7, 3))
    applied = jnp.array([10.0, 2.5, 0.0])
    s = jnp.full((7, 3), s_value)
    seg = np.asarray(helpers.tensions_exact(paper_robot, applied, eta, s))
    # T_i = T_app exp(s μ Σ_{m<i} η_m): eq. (31) (with the corrected direction of friction).
    cum = np.concatenate([np.zeros((1, 3)), np.cumsum(np.asarray(eta), axis=0)])
    expected = np.asarray(applied) * np.exp(s_value * MU * cum)
    np.testing.assert_allclose(seg, expected, rtol=1e-13, atol=0)
    # And it solves the local balance of eq. (33): T_{i+1} - T_i = s (T_i + T_{i+1}) tanh(μη/2).
    lhs = seg[1:] - seg[:-1]
    rhs = s_value * (seg[1:] + seg[:-1]) * np.tanh(0.5 * MU * np.asarray(eta))
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-14)


def test_fractional_friction_factor_interpolates(paper_robot):
    rng = np.random.default_rng(10)
    eta = random_eta(rng, (7, 3))
    s = jnp.asarray(rng.uniform(-1, 1, (7, 3)))
    applied = jnp.array([4.0, 6.0, 8.0])
    seg = np.asarray(helpers.tensions_exact(paper_robot, applied, eta, s))
    t = np.tanh(0.5 * MU * np.asarray(eta))
    ratio = (1 + np.asarray(s) * t) / (1 - np.asarray(s) * t)
    np.testing.assert_allclose(seg[1:] / seg[:-1], ratio, rtol=1e-14)


def errors_per_iteration(robot, applied, eta, s, count):
    exact = np.asarray(helpers.tensions_exact(robot, applied, eta, s))
    its = [np.asarray(helpers.tensions_iterated(robot, applied, eta, s, j))
           for j in range(1, count + 1)]
    return exact, its


@pytest.mark.parametrize("s_value", [-1.0, 1.0])
def test_iteration_single_contact_is_geometric_with_ratio_tanh(s_value):
    """With one contact the fixed-point map is scalar: the error of T_2 is multiplied by exactly
    s·tanh(μη/2) at every iteration (a constant ratio < 1)."""
    robot = cr_jax.paper_robot(n_disks=2)
    eta = jnp.array([[0.3, 0.8, 1.5]])
    s = jnp.full((1, 3), s_value)
    applied = jnp.array([10.0, 5.0, 1.0])
    exact, its = errors_per_iteration(robot, applied, eta, s, 8)
    err = np.array([it[1] - exact[1] for it in its])  # signed error of T_2, (iterations, C)
    t = np.tanh(0.5 * MU * np.asarray(eta[0]))
    for j in range(3):
        live = np.abs(err[:-1, j]) > 1e-9 * float(applied[j])  # above round-off
        assert live.sum() >= 3
        ratio = err[1:, j][live] / err[:-1, j][live]
        # Round-off in the errors is ~1e-15 T, i.e. <= 1e-6 relative while |err| > 1e-9 T.
        np.testing.assert_allclose(ratio, s_value * t[j], rtol=1e-5)
    np.testing.assert_array_equal(np.array([it[0] for it in its]), np.broadcast_to(applied,
                                                                                 (8, 3)))


@pytest.mark.parametrize("s_value", [-1.0, 1.0])
def test_iteration_converges_geometrically_to_exact(paper_robot, s_value):
    rng = np.random.default_rng(13)
    eta = random_eta(rng, (7, 3))
    s = jnp.full((7, 3), s_value)
    applied = jnp.array([10.0, 5.0, 1.0])
    exact, its = errors_per_iteration(robot=paper_robot, applied=applied, eta=eta, s=s, count=14)
    err = np.array([np.max(np.abs(it - exact)) for it in its])
    # The error map is linear: e' = A e with A lower triangular, |A|_∞ <= 2 Σ_m tanh(μη_m/2).
    bound = 2 * np.max(np.sum(np.tanh(0.5 * MU * np.asarray(eta)), axis=0))
    assert bound < 1
    live = err[:-1] > 1e-12 * 10.0  # before round-off (1e-12 of the largest tension)
    assert live.sum() >= 8
    ratios = err[1:][live] / err[:-1][live]
    assert np.all(ratios <= bound), (ratios, bound)
    assert np.all(np.diff(err[: live.sum() + 1]) < 0)
    assert err[-1] <= 1e-13 * 10.0


def table_ii_state():
    sol = helpers.paper_solution((10.0, 0.0, 0.0), "loading")
    robot = cr_jax.paper_robot()
    eta = helpers.geometry(robot, sol.q)[3]
    s = friction_sign(robot, "loading")
    return sol, robot, eta, s


def test_table_ii(paper_robot):
    sol, robot, eta, s = table_ii_state()
    applied = jnp.array([10.0, 0.0, 0.0])
    exact, its = errors_per_iteration(robot, applied, eta, s, 9)
    # The solution's own segment tensions are the exact (capstan) limit at its geometry.
    np.testing.assert_allclose(np.asarray(sol.segment_tensions), exact, rtol=1e-13, atol=1e-15)
    errors, worst = [], []
    for it in its:
        rel = np.abs(it[:, 0] - exact[:, 0]) / exact[:, 0] * 100
        errors.append(rel.max())
        worst.append(int(rel.argmax()))
        np.testing.assert_array_equal(it[:, 1:], 0.0)  # untensioned cables carry nothing
    errors = np.array(errors)
    assert abs(errors[0] - 33.47) < 0.03 * 33.47  # iteration 1: constant tension, ≈ 33 %
    assert errors[2] < 1.0  # the paper's choice of 3 iterations: < 1 %
    assert np.all(np.diff(errors) < 0)
    assert worst == [7] * 9  # "in each case, the maximum error was in subsegment 8"
    # Shape of the whole table: a ~1 % difference in the total contact angle compounds to ~j %
    # at iteration j (error_j ~ (μΣη)^j), so we allow 2 % per iteration.
    for j, (ours, paper) in enumerate(zip(errors, TABLE_II), start=1):
        assert abs(ours / paper - 1) < 0.02 * j, (j, ours, paper)


# -- friction never adds energy -----------------------------------------------------------------


@pytest.mark.parametrize("s_value", [-1.0, 1.0])
def test_friction_tension_change_opposes_sliding(paper_robot, s_value):
    """Loading (s = −1, cable pulled in) the tension falls toward the tip; unloading it rises."""
    rng = np.random.default_rng(14)
    applied = jnp.array([10.0, 5.0, 2.0])
    etas = [random_eta(rng, (7, 3)), table_ii_state()[2]]
    for eta in etas:
        s = jnp.full((7, 3), s_value)
        for tensions in [helpers.tensions_exact(paper_robot, applied, eta, s)] + [
            helpers.tensions_iterated(paper_robot, applied, eta, s, j) for j in (2, 3, 5)
        ]:
            step = np.diff(np.asarray(tensions), axis=0)
            assert np.all(s_value * step >= 0)
            assert np.all(np.asarray(tensions) >= 0)


def segment_length_rates(robot, q, qdot):
    def lengths(x):
        kin = cr_jax.model.forward_kinematics(x, robot.segment_length)
        return cr_jax.model.cable_segments(robot, kin)[1]

    return jax.jvp(lengths, (q,), (qdot,))[1]


segment_length_rates_jit = jax.jit(segment_length_rates)


@pytest.mark.parametrize("robot_name", ["paper_robot", "two_segment_robot"])
def test_friction_power_is_never_positive(request, robot_name):
    """Dynamic friction s = sat(ḋ_dsk/ḋ_sat): the friction part of the cable's generalized force
    does power −Σ_m |F_fr,m| sat(ḋ_dsk,m/ḋ_sat) ḋ_dsk,m <= 0 on every motion (docs/model.md
    §4.3, §6.5). With the sign of eq. 37 as printed (s -> −s) the same motions get power >= 0:
    the printed law would feed energy in, which is why cr_jax corrects it (deviation D7)."""
    robot = request.getfixturevalue(robot_name)
    n, c = robot.n_disks, robot.n_cables
    mask = np.asarray(robot.segment_mask, dtype=float)
    rng = np.random.default_rng(15)
    vsat = float(robot.saturation_speed)
    powers, printed_powers = [], []
    for trial in range(12):
        q = jnp.asarray(helpers.random_q(rng, n))
        qdot = jnp.asarray(helpers.random_q(rng, n, 1.0, 0.02) * 10.0 ** rng.uniform(0, 3))
        applied = jnp.asarray(rng.uniform(0.5, 10.0, c))
        ddot = np.asarray(segment_length_rates_jit(robot, q, qdot)) * mask  # (N, C)
        # ḋ_dsk at disk m: rate of the cable length distal of disk m (eq. 36).
        d_dsk = np.cumsum(ddot[::-1], axis=0)[::-1][1:]  # rows m = 1..N-1
        s = jnp.asarray(np.clip(d_dsk / vsat, -1.0, 1.0))
        q_fric = np.asarray(helpers.cable_forces(robot, q, applied, s))
        q_none = np.asarray(helpers.cable_forces(robot, q, applied, jnp.zeros((n - 1, c))))
        power = float(np.sum((q_fric - q_none) * np.asarray(qdot)))
        # Power balance of straight segments: Q·q̇ = −Σ_i T_i ḋ_i; the friction part is then
        # −Σ_m ΔT_m ḋ_dsk,m with ΔT_m = s_m |F_fr,m|, i.e. −Σ |F_fr| sat(ḋ/ḋ_sat) ḋ <= 0.
        seg = np.asarray(helpers.segment_tensions(robot, q, applied, s))
        expected = -float(np.sum((seg - np.asarray(applied) * mask) * ddot))
        scale = float(np.sum(np.abs(seg * ddot)))
        assert abs(power - expected) <= 1e-12 * scale
        assert power <= 1e-14 * scale, (trial, power)
        powers.append(power / scale)
        q_printed = np.asarray(helpers.cable_forces(robot, q, applied, -s))
        printed = float(np.sum((q_printed - q_none) * np.asarray(qdot)))
        assert printed >= -1e-14 * scale, (trial, printed)
        printed_powers.append(printed / scale)
    assert min(powers) < -1e-3  # the check is not vacuous: friction does dissipate
    assert max(printed_powers) > 1e-3  # and the printed sign does generate energy
