"""Statics (eqs. 50-51, docs/model.md §5): equilibria against an independent energy minimisation,
friction ordering, symmetry, robustness of the Newton solver, and implicit derivatives."""

from __future__ import annotations

import math

import equinox as eqx
import helpers
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cr_jax
from cr_jax.model import friction_sign

MODES = ("none", "loading", "unloading")


def solve(tensions, friction="loading", robot=None, **kw):
    robot = cr_jax.paper_robot() if robot is None else robot
    return cr_jax.solve_statics(
        robot, jnp.asarray(tensions, dtype=jnp.float64), friction_bound=friction, **kw
    )


def q_distance(a, b, robot) -> float:
    """Largest difference of two configurations in radians of bend/twist per subsegment."""
    return float(np.max(np.abs((np.asarray(a) - np.asarray(b)) * helpers.angle_scale(robot))))


def check_equilibrium(robot, sol, tensions, mode):
    """converged, small reported residual, and Q(q*) ≈ 0 re-evaluated independently."""
    assert bool(sol.success), sol.message
    angle = helpers.angle_scale(robot)
    stiffness_q = np.max(np.abs(np.asarray(robot.stiffness) * np.asarray(sol.q) / angle))
    tol = 1e-12 + 1e-10 * stiffness_q  # the solver's own stopping rule (N m per rad)
    assert float(sol.residual) <= tol
    s = friction_sign(robot, mode)
    q_res = np.asarray(helpers.generalized_forces(robot, sol.q, jnp.asarray(tensions), s))
    # Same quantity evaluated outside the solver: agreement up to round-off (the forces that
    # cancel are ~stiffness_q, so allow 1e-14 of that) on top of the tolerance.
    assert np.max(np.abs(q_res / angle)) <= tol + 1e-14 * stiffness_q


# -- potential energy -------------------------------------------------------------------------


def test_gravity_equilibrium_minimises_potential_energy(paper_robot):
    sol = helpers.paper_solution((0.0, 0.0, 0.0), "loading")
    check_equilibrium(paper_robot, sol, (0.0, 0.0, 0.0), "loading")
    q_min = helpers.minimise_potential(paper_robot, jnp.zeros(3))
    # Both converge quadratically to ~1e-12 of the bend: compare at 1e-9 rad.
    assert q_distance(sol.q, q_min, paper_robot) < 1e-9
    # The robot droops toward −x0 (gravity), in the x-z plane, untwisted.
    q = np.asarray(sol.q)
    assert np.all(q[:, 0] < 0)
    np.testing.assert_allclose(q[:, 1:], 0.0, atol=1e-12)
    assert float(sol.tip_position[0]) < 0
    hess = helpers.potential_hessian(paper_robot, sol.q.reshape(-1), jnp.zeros(3))
    assert np.linalg.eigvalsh(hess)[0] > 0  # a minimum, not a saddle
    # Without cable tension the friction mode cannot matter.
    for mode in ("none", "unloading"):
        other = helpers.paper_solution((0.0, 0.0, 0.0), mode)
        assert q_distance(other.q, sol.q, paper_robot) < 1e-12


@pytest.mark.parametrize("tensions", [(5.0, 0.0, 0.0), (0.0, 7.0, 0.0), (3.0, 7.0, 10.0)])
def test_frictionless_equilibrium_minimises_potential_plus_cable_work(paper_robot, tensions):
    sol = helpers.paper_solution(tensions, "none")
    check_equilibrium(paper_robot, sol, tensions, "none")
    t = jnp.asarray(tensions)
    _, grad = (np.asarray(a) for a in helpers.potential_and_gradient(
        paper_robot, sol.q.reshape(-1), t))
    hess = helpers.potential_hessian(paper_robot, sol.q.reshape(-1), t)
    # Stationary: ∂(V + T·ℓ)/∂q = −Q = 0, in N m per rad like the solver's residual. The solver
    # stops at 1e-10 of |K q|; the energy gradient is a different computation (reverse-mode
    # autodiff of V), so allow 10x that.
    stiff = np.max(np.abs(np.asarray(paper_robot.stiffness * sol.q)
                          / helpers.angle_scale(paper_robot)))
    assert np.max(np.abs(grad.reshape(8, 3) / helpers.angle_scale(paper_robot))) < 1e-9 * stiff
    assert np.linalg.eigvalsh(hess)[0] > 0
    q_min = helpers.minimise_potential(paper_robot, t)
    assert q_distance(sol.q, q_min, paper_robot) < 1e-9


# -- friction ----------------------------------------------------------------------------------


def planar_bend(sol) -> float:
    """Total bend angle toward +x of an in-plane (x-z) equilibrium: Σ L0 β_i (no wrap at 180°,
    which the unloading 10 N case exceeds). Checked against the tip's z axis."""
    q = np.asarray(sol.q)
    np.testing.assert_allclose(q[:, 1:], 0.0, atol=1e-10)  # cable 1 and gravity: in-plane
    bend = 0.03 * float(np.sum(q[:, 0]))
    z_tip = np.asarray(sol.tip_rotation)[:, 2]
    np.testing.assert_allclose(z_tip, [math.sin(bend), 0.0, math.cos(bend)], atol=1e-12)
    return bend


@pytest.mark.parametrize("tension", [2.5, 5.0, 7.5, 10.0])
def test_deflection_grows_from_loading_to_none_to_unloading(tension):
    """Cable 1 (+x): loading delivers the least tension to the distal disks, unloading the most,
    so the tip bends toward +x the least when loading."""
    bends = []
    for mode in ("loading", "none", "unloading"):
        sol = helpers.paper_solution((tension, 0.0, 0.0), mode)
        check_equilibrium(cr_jax.paper_robot(), sol, (tension, 0.0, 0.0), mode)
        bends.append(planar_bend(sol))
    assert bends[0] < bends[1] < bends[2], bends


def test_more_tension_bends_more():
    for mode in MODES:
        bends = [planar_bend(helpers.paper_solution((t, 0.0, 0.0), mode))
                 for t in (0.0, 2.5, 5.0, 7.5, 10.0)]
        assert bends[0] < 0  # gravity alone: droops toward -x
        assert np.all(np.diff(bends) > 0), (mode, bends)


# -- symmetry ----------------------------------------------------------------------------------


@pytest.mark.parametrize("mode", MODES)
def test_cable_2_is_cable_1_rotated_by_120_degrees_without_gravity(mode):
    robot = cr_jax.paper_robot(gravity=(0.0, 0.0, 0.0))
    one = helpers.paper_solution((5.0, 0.0, 0.0), mode, gravity=False)
    two = helpers.paper_solution((0.0, 5.0, 0.0), mode, gravity=False)
    three = helpers.paper_solution((0.0, 0.0, 5.0), mode, gravity=False)
    for sol, t in ((one, (5.0, 0, 0)), (two, (0, 5.0, 0)), (three, (0, 0, 5.0))):
        check_equilibrium(robot, sol, t, mode)
    rz = helpers.rot_z(2 * math.pi / 3)
    p1, p2, p3 = (np.asarray(s.disk_positions) for s in (one, two, three))
    # Newton stops at ~1e-10 relative of the bend; positions ~0.2 m: 1e-10 m is ample.
    np.testing.assert_allclose(p2, p1 @ rz.T, rtol=0, atol=1e-10)
    np.testing.assert_allclose(p3, p1 @ rz.T @ rz.T, rtol=0, atol=1e-10)
    r1, r2 = np.asarray(one.disk_rotations), np.asarray(two.disk_rotations)
    np.testing.assert_allclose(r2, rz @ r1 @ rz.T, rtol=0, atol=1e-9)
    # Cable 1 alone bends in the x-z plane, toward +x.
    assert float(one.tip_position[0]) > 0.05
    np.testing.assert_allclose(p1[:, 1], 0.0, atol=1e-12)


@pytest.mark.parametrize("mode", MODES)
def test_cables_2_and_3_are_mirror_images_with_gravity(mode):
    two = helpers.paper_solution((0.0, 6.0, 0.0), mode)
    three = helpers.paper_solution((0.0, 0.0, 6.0), mode)
    mirror = np.diag([1.0, -1.0, 1.0])
    p2, p3 = np.asarray(two.disk_positions), np.asarray(three.disk_positions)
    np.testing.assert_allclose(p3, p2 @ mirror, rtol=0, atol=1e-10)
    assert float(two.tip_position[1]) > 0.02  # cable 2 (120°) pulls toward +y: out of the plane
    # Mixed loading too: (a, b, c) mirrors to (a, c, b).
    a = helpers.paper_solution((2.0, 5.0, 1.0), mode)
    b = helpers.paper_solution((2.0, 1.0, 5.0), mode)
    np.testing.assert_allclose(np.asarray(b.disk_positions),
                               np.asarray(a.disk_positions) @ mirror, rtol=0, atol=1e-10)


# -- robustness ---------------------------------------------------------------------------------

LOADS = [(t, 0.0, 0.0) for t in (0.5, 2.5, 5.0, 7.5, 10.0)] + [
    (0.0, 10.0, 0.0),
    (0.0, 0.0, 10.0),
    (0.0, 3.0, 0.0),
    (10.0, 10.0, 0.0),
    (3.0, 7.0, 10.0),
    (10.0, 10.0, 10.0),
    (0.0, 10.0, 10.0),
    (1.0, 0.0, 9.0),
]


@pytest.mark.parametrize("mode", MODES)
def test_converges_for_many_loads_from_two_starts(paper_robot, mode):
    gravity_shape = helpers.paper_solution((0.0, 0.0, 0.0), "none").q
    for tensions in LOADS:
        straight = solve(tensions, mode)
        check_equilibrium(paper_robot, straight, tensions, mode)
        drooped = solve(tensions, mode, q0=gravity_shape)
        check_equilibrium(paper_robot, drooped, tensions, mode)
        # Same equilibrium from both starts.
        assert q_distance(straight.q, drooped.q, paper_robot) < 1e-8, tensions


def test_equal_tensions_without_gravity_keep_the_robot_straight(paper_robot):
    # Without gravity, equal tensions in three symmetric cables give no net bending moment (and
    # the core is axially rigid in this model), so the straight pose is the equilibrium.
    robot = cr_jax.paper_robot(gravity=(0.0, 0.0, 0.0))
    for mode in MODES:
        sol = helpers.paper_solution((10.0, 10.0, 10.0), mode, gravity=False)
        check_equilibrium(robot, sol, (10.0, 10.0, 10.0), mode)
        np.testing.assert_allclose(np.asarray(sol.q), 0.0, atol=1e-9)


def test_warm_start_takes_fewer_newton_steps(paper_robot):
    near = solve((10.0, 0.0, 0.0))
    cold = solve((9.5, 0.5, 0.0))
    warm = solve((9.5, 0.5, 0.0), q0=near)
    warm_array = solve((9.5, 0.5, 0.0), q0=np.asarray(near.q))
    for sol in (cold, warm, warm_array):
        check_equilibrium(paper_robot, sol, (9.5, 0.5, 0.0), "loading")
    assert int(warm.num_steps) < int(cold.num_steps)
    assert int(warm_array.num_steps) == int(warm.num_steps)
    assert q_distance(warm.q, cold.q, paper_robot) < 1e-8
    # Starting at the solution: at most one (tiny) step.
    again = solve((9.5, 0.5, 0.0), q0=cold)
    assert int(again.num_steps) <= 1


QUASI_NEWTON_ONLY = dict(continuation=False)


def test_non_convergence_raises_or_reports_status(paper_robot):
    one_step = cr_jax.StaticsSolver(max_steps=1, **QUASI_NEWTON_ONLY)
    with pytest.raises(cr_jax.NonConvergenceError):
        solve((10.0, 0.0, 0.0), solver=one_step)
    sol = solve((10.0, 0.0, 0.0), solver=one_step, throw=False)
    assert int(sol.status) == 1
    assert not bool(sol.success)
    assert int(sol.num_steps) == 1
    assert float(sol.residual) > 1e-6
    assert (
        sol.message == cr_jax.RESULTS[cr_jax.RESULTS.max_steps_reached] == "step limit reached "
        "without meeting the tolerance"
    )
    # The limit bounds the whole solve: the continuation fallback (the default) gets the steps
    # the quasi-Newton solve left, none here.
    sol = solve((10.0, 0.0, 0.0), solver=cr_jax.StaticsSolver(max_steps=1), throw=False)
    assert (int(sol.status), int(sol.num_steps), float(sol.load_fraction)) == (1, 1, 1.0)
    # With 6 steps the quasi-Newton solve converges (status 0) within the limit.
    sol = solve((10.0, 0.0, 0.0), solver=cr_jax.StaticsSolver(max_steps=6), throw=False)
    assert int(sol.status) == 0 and int(sol.num_steps) <= 6
    assert q_distance(sol.q, solve((10.0, 0.0, 0.0)).q, paper_robot) < 1e-9


def test_restart_limit_has_its_own_status(paper_robot):
    # 500 N folds the robot: the line search fails again and again long before the 200-step
    # limit. That once read "step limit reached" (status 1).
    quasi_newton = cr_jax.StaticsSolver(**QUASI_NEWTON_ONLY)
    sol = solve((500.0, 0.0, 0.0), throw=False, solver=quasi_newton)
    assert int(sol.status) == 4 and int(sol.num_steps) < 200
    assert sol.message == "line search failed repeatedly (restart limit)"
    with pytest.raises(cr_jax.NonConvergenceError, match="restart limit"):
        solve((500.0, 0.0, 0.0), solver=quasi_newton)
    # The status codes are the positions of the RESULTS members, whatever the solve.
    names = ("successful", "max_steps_reached", "non_finite", "invalid_input",
             "line_search_failed", "continuation_failed", "implausible_shape")
    for code, name in enumerate(names):
        coded = eqx.tree_at(lambda s: s.status, sol, jnp.asarray(code, jnp.int32))
        assert bool(coded.result == getattr(cr_jax.RESULTS, name)), name
        assert coded.message == cr_jax.RESULTS[getattr(cr_jax.RESULTS, name)]


@jax.jit
def batch_solve(robot, tensions, s):
    return jax.vmap(lambda t: cr_jax.solve_statics(robot, t, friction_bound=s, throw=False))(
        tensions
    )


def test_vmap_over_tensions(paper_robot):
    batch = jnp.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [3.0, 7.0, 10.0], [0.0, 2.0, 9.0]])
    s = friction_sign(paper_robot, "loading")
    sols = batch_solve(paper_robot, batch, s)
    assert sols.q.shape == (4, 8, 3) and sols.status.shape == (4,)
    np.testing.assert_array_equal(np.asarray(sols.status), 0)
    for k in range(4):
        single = helpers.paper_solution(tuple(float(x) for x in batch[k]), "loading")
        assert q_distance(sols.q[k], single.q, paper_robot) < 1e-9
    # The friction mode is data, not structure: the same compiled batch solves "unloading".
    sols_u = batch_solve(paper_robot, batch, friction_sign(paper_robot, "unloading"))
    np.testing.assert_array_equal(np.asarray(sols_u.status), 0)
    single = helpers.paper_solution((10.0, 0.0, 0.0), "unloading")
    assert q_distance(sols_u.q[1], single.q, paper_robot) < 1e-9


def test_invalid_row_under_vmap_gets_a_status_not_an_error(paper_robot):
    """throw=False: a NaN or negative row of a vmapped batch is reported as status 3 (not
    solved, finite output) instead of killing the batch, and the other rows are unaffected."""
    batch = jnp.array([[10.0, 0.0, 0.0], [math.nan, 1.0, 0.0], [2.0, -1.0, 0.0], [0.0, 2.0, 9.0]])
    s = friction_sign(paper_robot, "loading")
    sols = batch_solve(paper_robot, batch, s)
    np.testing.assert_array_equal(np.asarray(sols.status), [0, 3, 3, 0])
    np.testing.assert_array_equal(np.asarray(sols.num_steps)[1:3], 0)
    assert np.all(np.isinf(np.asarray(sols.residual)[1:3]))
    for field in ("q", "disk_positions", "disk_rotations", "segment_tensions"):
        assert np.all(np.isfinite(np.asarray(getattr(sols, field)))), field
    assert sols.message == cr_jax.RESULTS[cr_jax.RESULTS.invalid_input]
    assert sols.message.startswith("invalid input (non-finite or negative inputs)")
    for k in (0, 3):
        single = helpers.paper_solution(tuple(float(x) for x in batch[k]), "loading")
        assert q_distance(sols.q[k], single.q, paper_robot) < 1e-9
    # The same bad tensions given eagerly remain a one-line ValueError, with or without throw.
    with pytest.raises(ValueError, match="finite"):
        solve((math.nan, 1.0, 0.0), throw=False)


# -- implicit derivatives -----------------------------------------------------------------------


#: Tensions of the derivative tests; the first row is the point of the tip-Jacobian test.
T_BATCH = jnp.array([[4.0, 2.5, 1.0], [8.0, 0.5, 0.5], [1.0, 6.0, 3.0]])
#: A direction that mixes the tip's three coordinates: the gradient of w·tip checks every row
#: of the tip Jacobian at once (and costs one reverse pass, not three).
W = jnp.array([1.0, -0.6, 0.3])


def tip_along_w(robot, tensions, s):
    """w·tip of the equilibrium (default throw=True: the check must work under jit, vmap and
    AD), by the quasi-Newton solve alone (these loads never need the continuation fallback)."""
    sol = cr_jax.solve_statics(robot, tensions, friction_bound=s,
                               solver=cr_jax.StaticsSolver(**QUASI_NEWTON_ONLY))
    return jnp.dot(W, sol.tip_position)


@jax.jit
def reverse_gradients(robot, batch, s):
    """Reverse-mode gradients d(w·tip)/dT (B, 3) of a batch of tensions: `vmap` of `grad`.
    (`grad` of `vmap` is tests/test_derivatives.py::test_grad_of_vmap_matches_forward_mode_and_
    central_differences, against forward mode too.)"""
    return jax.vmap(jax.grad(tip_along_w, argnums=1), in_axes=(None, 0, None))(robot, batch, s)


@pytest.mark.parametrize("mode", ["none", "loading"])
def test_tip_jacobian_forward_reverse_and_central_differences(paper_robot, mode):
    s = friction_sign(paper_robot, mode)
    t0 = T_BATCH[0]
    jf = np.asarray(helpers.statics_tip_jacfwd(paper_robot, t0, s)[1])
    assert jf.shape == (3, 3)
    # Forward and reverse mode are the same implicit-function derivative −J⁻¹ ∂Q/∂T:
    # round-off agreement (reverse mode along w, which weighs every row of the Jacobian).
    reverse = np.asarray(reverse_gradients(paper_robot, T_BATCH, s)[0])
    np.testing.assert_allclose(reverse, np.asarray(W) @ jf, rtol=0,
                               atol=1e-12 * np.max(np.abs(jf)))
    # Central differences, h = 1e-3 N: truncation ~h² |∂³p/∂T³| ~ 1e-6·1e-4 m/N; Newton noise
    # ~1e-13 m / 2h ~ 1e-10 m/N. Entries are ~1e-2 m/N.
    h = 1e-3
    cd = np.zeros((3, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        plus = solve(np.asarray(t0) + e, s)
        minus = solve(np.asarray(t0) - e, s)
        cd[:, j] = (np.asarray(plus.tip_position) - np.asarray(minus.tip_position)) / (2 * h)
    np.testing.assert_allclose(jf, cd, rtol=0, atol=1e-8)
    assert jf[0, 0] > 0  # more tension in cable 1 moves the tip toward +x


def test_vmap_of_grad_is_the_forward_mode_jacobian_of_every_member(paper_robot):
    s = friction_sign(paper_robot, "loading")
    a = np.asarray(reverse_gradients(paper_robot, T_BATCH, s))
    assert a.shape == (3, 3)
    for k in range(T_BATCH.shape[0]):
        jf = np.asarray(helpers.statics_tip_jacfwd(paper_robot, T_BATCH[k], s)[1])
        np.testing.assert_allclose(a[k], np.asarray(W) @ jf, rtol=0,
                                   atol=1e-12 * np.max(np.abs(jf)))


def test_tip_load_equilibrium_is_stationary_point_of_total_potential():
    """With a frictionless cable and a constant tip force F, the equilibrium is a stationary
    point of Π = V_elastic + V_gravity + T·ℓ − F·p_tip (Π built from energies alone, not from the
    wrench code path that the solver uses)."""
    robot = cr_jax.paper_robot()
    tensions = jnp.array([2.0, 0.0, 0.0])
    force = jnp.array([0.0, 0.3, -0.2])  # N, base frame
    load = cr_jax.ExternalLoad.tip(robot, force=force)
    sol = cr_jax.solve_statics(robot, tensions, friction_bound="none", load=load)

    def potential(q):
        kin = cr_jax.model.forward_kinematics(q, robot.segment_length)
        return (
            cr_jax.model.elastic_energy(robot, q)
            + cr_jax.model.gravity_energy(robot, kin)
            + jnp.dot(tensions, cr_jax.model.cable_lengths(robot, kin))
            - jnp.dot(force, kin.positions[-1])
        )

    length = robot.segment_length
    per_radian = jnp.stack([length, length, jnp.ones_like(length)], -1)  # q -> rad of bend/twist
    grad = jax.jit(jax.grad(potential))(sol.q) / per_radian  # N m per radian (jit: one compile)
    # The out-of-plane force must have moved the tip sideways, and Π must be flat there to the
    # solver tolerance (1e-10 N m per radian, ~1e-8 of the 1e-2 N m load moments).
    assert float(sol.tip_position[1]) > 1e-3
    assert float(jnp.max(jnp.abs(grad))) < 1e-9


# -- solver settings (StaticsSolver) ------------------------------------------------------------


@pytest.mark.parametrize(
    ("settings", "match"),
    [
        (dict(atol=-1e-12), "atol"),
        (dict(rtol=math.nan), "rtol"),
        (dict(atol=0.0, rtol=0.0), "both be 0"),
        (dict(max_steps=0), "max_steps"),
        (dict(max_steps=-5), "max_steps"),
        (dict(max_steps=2.5), "max_steps"),
        (dict(max_steps=True), "max_steps"),
        (dict(max_steps=2**31), "max_steps"),
        (dict(max_step=0.0), "max_step"),
        (dict(max_step=-0.1), "max_step"),
        (dict(max_step=math.nan), "max_step"),
        (dict(atol=math.nan), "atol"),
        (dict(max_step=math.inf), "max_step"),
        (dict(atol="tight"), "atol"),
    ],
)
def test_invalid_solver_settings_raise(settings, match):
    with pytest.raises(ValueError, match=match):
        cr_jax.StaticsSolver(**settings)


def test_solver_must_be_a_statics_solver(paper_robot):
    with pytest.raises(TypeError):  # the tolerances are fields of StaticsSolver, not keywords
        cr_jax.solve_statics(paper_robot, (1.0, 0.0, 0.0), atol=1e-10)
    with pytest.raises(ValueError, match="StaticsSolver"):
        cr_jax.solve_statics(paper_robot, (1.0, 0.0, 0.0), solver={"atol": 1e-10})
    with pytest.raises(ValueError, match="StaticsSolver"):
        cr_jax.sweep_statics(paper_robot, [[1.0, 0.0, 0.0]], solver=1e-10)


class count_traces:
    """Counts the functions JAX traces (to compile them) inside a `with` block."""

    EVENT = "/jax/core/compile/jaxpr_trace_duration"

    def __enter__(self):
        self.count = 0
        jax.monitoring.register_event_duration_secs_listener(self._listen)
        return self

    def __exit__(self, *exc):
        jax.monitoring.unregister_event_duration_listener(self._listen)

    def _listen(self, event, duration, **kwargs):
        self.count += event == self.EVENT


def test_other_solver_settings_do_not_recompile(paper_robot):
    """The settings are traced: a second solve with other tolerances and limits reuses the
    compiled programs of `solve_statics`, the sweeps and the tip Jacobian."""
    tensions = np.array([[4.0, 1.0, 0.0], [0.0, 2.0, 3.0]])
    calls = (
        lambda solver: cr_jax.solve_statics(paper_robot, tensions[0], solver=solver),
        lambda solver: cr_jax.sweep_statics(paper_robot, tensions, solver=solver),
        lambda solver: cr_jax.tip_jacobian(paper_robot, tensions[0], solver=solver),
    )
    for call in calls:
        call(cr_jax.StaticsSolver())  # compiles (or finds) the program
        with count_traces() as traces:
            out = call(cr_jax.StaticsSolver(atol=1e-13, rtol=1e-11, max_steps=80, max_step=0.4))
            jax.block_until_ready(out)
        assert traces.count == 0
