"""Derivatives of equilibria (`tip_jacobian(s)`, `parameter_jacobian(s)`): the tip Jacobian
w.r.t. the tensions, and the sensitivities to the robot parameters, each against central
differences of the solver; forward against reverse mode, vmap of jacfwd against single
Jacobians, grad of vmap; the solver settings through every entry point.

Step sizes and tolerances: the solver converges to a relative accuracy of ~1e-10 in q, so a
central difference with relative step h has a round-off error of ~1e-10/h and a truncation error
of ~h² (times third derivatives of order one on relative scales). h = 1e-4 (relative) balances
them at ~1e-6; tolerances are 1e-5 of the largest entry of each Jacobian (10x margin).

Compile budget: the paper robot throughout; one compiled tip Jacobian, one compiled derivative
kernel (shared with the identification tests), one reverse-mode graph; the finite differences
use `solve_statics` and `sweep_statics`, compiled by other tests.
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cr_jax

ROBOT = cr_jax.paper_robot()
T0 = np.array([4.0, 1.5, 0.5])  # all > 0: central differences stay in the admissible set
H_T = 1e-4 * 4.0  # N, relative step 1e-4 of the largest tension
FD_RTOL = 1e-5  # of the largest Jacobian entry (see the module docstring)


def vee(m):
    return 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def tip_pose(robot, tensions, friction="loading"):
    sol = cr_jax.solve_statics(robot, np.asarray(tensions), friction_bound=friction)
    return np.asarray(sol.tip_position), np.asarray(sol.tip_rotation), sol


def assert_close_to_scale(a, b, rtol=FD_RTOL):
    a, b = np.asarray(a), np.asarray(b)
    scale = np.max(np.abs(b))
    assert scale > 0
    assert np.max(np.abs(a - b)) <= rtol * scale, (np.max(np.abs(a - b)) / scale)


@functools.cache
def kernel_at_t0():
    return cr_jax.parameter_jacobian(ROBOT, T0, friction_bound="loading")


@pytest.mark.parametrize("friction", ["loading", "unloading", "none"])
def test_tip_jacobian_matches_central_differences(friction):
    jac = cr_jax.tip_jacobian(ROBOT, T0, friction_bound=friction)
    assert jac.position.shape == (3, 3) and jac.orientation.shape == (3, 3)
    assert jac.rotation.shape == (3, 3, 3)
    _, r0, _ = tip_pose(ROBOT, T0, friction)
    np.testing.assert_allclose(np.asarray(jac.solution.tip_rotation), r0, atol=1e-12)
    fd_pos, fd_rot, fd_mat = np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3, 3))
    for c in range(3):
        e = np.zeros(3)
        e[c] = H_T
        p_plus, r_plus, _ = tip_pose(ROBOT, T0 + e, friction)
        p_minus, r_minus, _ = tip_pose(ROBOT, T0 - e, friction)
        fd_pos[:, c] = (p_plus - p_minus) / (2 * H_T)
        fd_mat[:, :, c] = (r_plus - r_minus) / (2 * H_T)
        fd_rot[:, c] = vee(fd_mat[:, :, c] @ r0.T)
    assert_close_to_scale(jac.position, fd_pos)
    assert_close_to_scale(jac.orientation, fd_rot)
    assert_close_to_scale(jac.rotation, fd_mat)
    # dR Rᵀ of a rotation is skew: the matrix derivative carries no stretch.
    w = np.einsum("abk,cb->ack", np.asarray(jac.rotation), r0)
    assert np.max(np.abs(w + np.swapaxes(w, 0, 1))) < 1e-10 * np.max(np.abs(w))


@jax.jit
def exact_implicit_tip_jacobian(robot, q, tensions, s):
    """∂p_tip/∂q · (-J⁻¹ ∂Q/∂T) (3, C) at q (N, 3), with J = ∂Q/∂q and ∂Q/∂T by autodiff of
    `generalized_forces` (jitted: eagerly the 3N-tangent jacfwd takes ~15 s)."""
    n = q.size

    def forces(q, t):
        return cr_jax.model.generalized_forces(robot, q, t, friction=s).reshape(n)

    def tip(q):
        return cr_jax.model.forward_kinematics(q, robot.segment_length).positions[-1]

    j_q = jax.jacfwd(forces, argnums=0)(q, tensions).reshape(n, n)
    j_t = jax.jacfwd(forces, argnums=1)(q, tensions)
    return jax.jacfwd(tip)(q).reshape(3, n) @ -jnp.linalg.solve(j_q, j_t)


def test_tip_jacobian_is_the_exact_implicit_derivative():
    """The implicit function theorem checked directly, with nothing of the solver's own
    derivative code: at q*, dq*/dT = -J⁻¹ ∂Q/∂T with the exact autodiff Jacobian J = ∂Q/∂q of the
    public `generalized_forces`, and the tip Jacobian is ∂p_tip/∂q · dq*/dT. The central
    differences above allow ~1e-5 relative; an implicit JVP without its refinement step is
    ~1e-8 off, which this catches (observed agreement ~1e-15 relative)."""
    s = cr_jax.model.friction_sign(ROBOT, "loading")
    jac = cr_jax.tip_jacobian(ROBOT, T0, friction_bound="loading")
    exact = exact_implicit_tip_jacobian(ROBOT, jnp.asarray(jac.solution.q), jnp.asarray(T0), s)
    assert_close_to_scale(jac.position, exact, rtol=1e-12)


def test_manipulability_and_the_near_null_common_mode():
    jac = cr_jax.tip_jacobian(ROBOT, T0)
    j = np.asarray(jac.position)
    sv = np.linalg.svd(j, compute_uv=False)
    # Yoshikawa's measure is the product of the singular values (here to round-off).
    np.testing.assert_allclose(float(cr_jax.manipulability(j)), np.prod(sv), rtol=1e-8)
    lateral = np.linalg.svd(j[:2], compute_uv=False)
    np.testing.assert_allclose(float(cr_jax.manipulability(j, rows=(0, 1))), np.prod(lateral),
                               rtol=1e-10)
    # The core is inextensible: the tip of a 3-cable robot moves on a surface, and raising all
    # tensions together changes little. The smallest singular value is orders of magnitude
    # below the others (2e-4 of the largest here); 1e-2 is a loose physical bound.
    assert sv[-1] < 1e-2 * sv[0]
    with pytest.raises(ValueError, match="rows <= columns"):
        cr_jax.manipulability(np.ones((4, 3)))


@pytest.mark.parametrize("leaf", list(cr_jax.PARAMETER_LEAVES))
def test_parameter_jacobian_matches_central_differences(leaf):
    out = kernel_at_t0()
    value = np.asarray(getattr(ROBOT, leaf), dtype=float)
    rng = np.random.default_rng(abs(hash(leaf)) % 2**32)
    direction = rng.uniform(0.5, 1.5, value.shape) * np.where(value != 0, value, 1.0)
    if leaf == "gravity":
        direction = np.array([-1.0, 0.6, 0.3])  # m/s², tilts gravity out of the x0-z0 plane
    h = 1e-4

    def positions(sign):
        robot = eqx.tree_at(lambda r: getattr(r, leaf), ROBOT,
                            jnp.asarray(value + sign * h * direction))
        return np.asarray(cr_jax.solve_statics(robot, T0).disk_positions)

    fd = (positions(+1) - positions(-1)) / (2 * h)
    jac = np.asarray(out.positions[leaf])
    assert jac.shape == (8, 3) + value.shape
    directional = jac.reshape(8, 3, -1) @ direction.reshape(-1) if value.ndim else jac * direction
    assert_close_to_scale(directional, fd)
    # `tip` and `relative` are views of the same numbers.
    np.testing.assert_array_equal(np.asarray(out.tip(leaf)), jac[-1])
    rel = np.asarray(out.relative(ROBOT, leaf))
    expected = (jac.reshape(8, 3, -1) @ value.reshape(-1)) if value.ndim else jac * value
    np.testing.assert_allclose(rel, expected, rtol=1e-12, atol=0)


def test_kernel_tension_columns_equal_the_tip_jacobian():
    out = kernel_at_t0()
    jac = cr_jax.tip_jacobian(ROBOT, T0)
    # Same implicit derivative, two compiled graphs: equal to round-off.
    assert_close_to_scale(out.tip("tensions"), jac.position, rtol=1e-10)
    batch = cr_jax.tip_jacobians(ROBOT, np.stack([T0, [0.0, 3.0, 1.0], [2.0, 0.0, 6.0]]))
    assert batch.position.shape == (3, 3, 3)
    assert_close_to_scale(batch.position[0], jac.position, rtol=1e-10)
    assert_close_to_scale(batch.orientation[0], jac.orientation, rtol=1e-10)
    for k, t in ((1, [0.0, 3.0, 1.0]), (2, [2.0, 0.0, 6.0])):
        single = cr_jax.tip_jacobian(ROBOT, t)
        assert_close_to_scale(batch.position[k], single.position, rtol=1e-10)
        assert_close_to_scale(batch.orientation[k], single.orientation, rtol=1e-10)


@jax.jit
def _batch_objective(youngs_modulus, tensions):
    """Σ_b tip x_b over a traced batch: reverse mode through vmap through the implicit solve."""
    robot = eqx.tree_at(lambda r: r.youngs_modulus, ROBOT, youngs_modulus)
    result = cr_jax.sweep_statics(robot, tensions, friction_bound="loading")
    return jnp.sum(result.tip_position[:, 0])


_batch_gradient = jax.jit(jax.grad(_batch_objective, argnums=(0, 1)))


def test_grad_of_vmap_matches_forward_mode_and_central_differences():
    batch = np.stack([T0, [0.0, 3.0, 1.0], [2.0, 0.0, 6.0], [5.0, 5.0, 0.0]])
    e = np.asarray(ROBOT.youngs_modulus)
    g_e, g_t = (np.asarray(x) for x in _batch_gradient(jnp.asarray(e), jnp.asarray(batch)))
    # Forward mode (vmap of jacfwd, the kernel) for the same quantities.
    out = cr_jax.parameter_jacobians(ROBOT, batch)
    fwd_e = np.sum(np.asarray(out.positions["youngs_modulus"])[:, -1, 0, :], axis=0)
    fwd_t = np.asarray(out.positions["tensions"])[:, -1, 0, :]
    assert_close_to_scale(g_e, fwd_e, rtol=1e-9)
    assert_close_to_scale(g_t, fwd_t, rtol=1e-9)
    # Central differences of the eager (chunked) sweep along a relative change of every E.
    h = 1e-4

    def objective(scale):
        robot = eqx.tree_at(lambda r: r.youngs_modulus, ROBOT, jnp.asarray(e * scale))
        return float(np.sum(np.asarray(cr_jax.sweep_statics(robot, batch).tip_position)[:, 0]))

    fd = (objective(1 + h) - objective(1 - h)) / (2 * h)
    np.testing.assert_allclose(g_e @ e, fd, rtol=FD_RTOL)


def test_non_converged_derivatives_raise_or_report():
    # 500 N folds the robot: no equilibrium within the step limit (quasi-Newton restarts, then
    # a load continuation that runs out of steps).
    with pytest.raises(cr_jax.NonConvergenceError, match="the statics solve"):
        cr_jax.tip_jacobian(ROBOT, [500.0, 0.0, 0.0])
    jac = cr_jax.tip_jacobian(ROBOT, [500.0, 0.0, 0.0], throw=False)
    assert int(jac.solution.status) != 0 and float(jac.solution.residual) > 1e-6
    with pytest.raises(ValueError, match="tensions"):
        cr_jax.tip_jacobian(ROBOT, [1.0, 2.0])
    with pytest.raises(ValueError, match=">= 0"):
        cr_jax.tip_jacobian(ROBOT, [1.0, -2.0, 0.0])


def test_solver_settings_reach_every_derivative_entry_point():
    """`solver=` is used by the solve of every Jacobian: the default given explicitly changes
    nothing, and a step limit too tight for T0 is reported (or raised)."""
    default = cr_jax.StaticsSolver()
    tight = cr_jax.StaticsSolver(max_steps=2)
    jac = cr_jax.tip_jacobian(ROBOT, T0, solver=default)
    np.testing.assert_array_equal(np.asarray(jac.position),
                                  np.asarray(cr_jax.tip_jacobian(ROBOT, T0).position))
    short = cr_jax.tip_jacobian(ROBOT, T0, solver=tight, throw=False)
    assert int(short.solution.status) == 1 and int(short.solution.num_steps) == 2
    with pytest.raises(cr_jax.NonConvergenceError, match="2 steps"):
        cr_jax.tip_jacobian(ROBOT, T0, solver=tight)
    out = cr_jax.parameter_jacobian(ROBOT, T0, friction_bound="loading", solver=default)
    np.testing.assert_array_equal(np.asarray(out.positions["youngs_modulus"]),
                                  np.asarray(kernel_at_t0().positions["youngs_modulus"]))
    short = cr_jax.parameter_jacobian(ROBOT, T0, solver=tight, throw=False)
    assert int(short.solution.status) == 1
    batch = cr_jax.tip_jacobians(ROBOT, np.stack([T0, 2 * T0]), solver=tight, throw=False)
    np.testing.assert_array_equal(np.asarray(batch.solution.status), [1, 1])
    with pytest.raises(cr_jax.NonConvergenceError, match="parameter_jacobians"):
        cr_jax.parameter_jacobians(ROBOT, np.stack([T0, 2 * T0]), solver=tight)
