"""Trajectory optimisation through the dynamics (`cr.optimise_trajectory`,
`cr.trajectory_objective`) on a 3-disk paper robot with its own light damping: a small
point-to-point move, few knots, one optimisation shared by the module."""

import jax.numpy as jnp
import numpy as np
import pytest

import cr_jax as cr

MOVE = 0.04  # s
KNOTS = 5
TIMES = np.round(np.arange(1, 31) * 5e-3, 12)  # 5 ms .. 0.15 s
WEIGHTS = np.where(TIMES >= MOVE - 1e-12, 1.0, 0.0)
GOAL_TENSIONS = np.array([1.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def case():
    robot = cr.paper_robot(n_disks=3)
    goal = np.asarray(cr.solve_statics(robot, GOAL_TENSIONS, friction_bound="none")
                      .tip_position)
    target = np.repeat(goal[None], TIMES.size, axis=0)
    guess = np.repeat(GOAL_TENSIONS[None], KNOTS - 1, axis=0)  # ~ the plain step
    options = cr.TrajectoryOptions(knots=KNOTS, max_tension=2.0, max_steps=8)
    kwargs = dict(horizon=MOVE, weights=WEIGHTS, guess=guess, options=options)
    plan = cr.optimise_trajectory(robot, TIMES, target, **kwargs)
    return robot, target, kwargs, plan


def _pp(tip):
    seg = tip[TIMES >= MOVE - 1e-12]
    return float(np.max(seg.max(axis=0) - seg.min(axis=0)))


def test_plan_reduces_residual_vibration(case):
    _, _, _, plan = case
    assert plan.result in (cr.RESULTS.successful, cr.RESULTS.max_steps_reached), plan.message
    assert plan.num_steps >= 1 and np.all(np.diff(plan.cost_history) < 0)
    ratio = _pp(plan.guess_tip) / _pp(plan.tip_position)
    # measured 2026-12-25: the step-like guess rings at 6.7 mm peak-to-peak after the move,
    # the plan at 0.0029 mm (ratio 2,300)
    assert ratio > 100.0, (ratio, plan.message)
    assert plan.cost < 0.05 * plan.cost_history[0]


def test_plan_tip_is_the_simulated_tip(case):
    """The plan's tip is the robot's tip (disk N) of `cr.simulate` of its profile."""
    robot, _, _, plan = case
    res = cr.simulate(robot, plan.profile, np.concatenate([[0.0], TIMES]),
                      model=cr.ModelOptions(friction="smooth"), integrator=cr.TRAJECTORY_INTEGRATOR)
    np.testing.assert_allclose(np.asarray(res.tip_position)[1:], plan.tip_position, atol=1e-9)


def test_bounds_respected(case):
    _, _, kwargs, plan = case
    values = np.asarray(plan.profile.values)
    assert values.shape == (KNOTS, 3)
    assert np.all(values >= 0.0) and np.all(values <= kwargs["options"].max_tension)
    np.testing.assert_allclose(values[0], 0.0)  # knot 0 is the start
    np.testing.assert_allclose(np.asarray(plan.profile.times), np.linspace(0, MOVE, KNOTS))


def test_jacobian_matches_central_differences(case):
    robot, target, kwargs, plan = case
    obj = plan.objective  # the programs the plan compiled and ran
    assert obj.guess.shape == cr.trajectory_objective(robot, TIMES, target, **kwargs).guess.shape
    assert obj.guess.shape == (KNOTS - 1, 3) and obj.value_and_grad is None
    z = np.asarray(plan.profile.values)[1:] + 0.05  # an interior point (no bound active)
    r, jac = (np.asarray(a) for a in obj.jacobian(z))
    jac = jac.reshape(r.size, -1)
    h = 1e-4
    for k in (0, 4, z.size - 1):
        dz = np.zeros(z.size)
        dz[k] = h
        fd = (np.asarray(obj.residual(z + dz.reshape(z.shape))[0])
              - np.asarray(obj.residual(z - dz.reshape(z.shape))[0])) / (2 * h)
        assert np.max(np.abs(jac[:, k] - fd)) < 1e-4 * np.max(np.abs(fd)), k


def test_reverse_mode_gradient_matches_central_differences(case):
    robot, target, kwargs, _ = case
    opts = kwargs["options"]
    rev = dict(kwargs, options=cr.TrajectoryOptions(
        knots=opts.knots, max_tension=opts.max_tension, method="adam"))
    obj = cr.trajectory_objective(robot, TIMES, target, **rev)
    assert obj.jacobian is None
    z = jnp.asarray(obj.guess) * 0.7 + 0.05
    (_, _), g = obj.value_and_grad(z)
    g = np.asarray(g)
    h = 1e-4
    for k in ((0, 0), (2, 1), (3, 2)):
        dz = jnp.zeros_like(z).at[k].set(h)
        fd = (float(obj.value_and_grad(z + dz)[0][0])
              - float(obj.value_and_grad(z - dz)[0][0])) / (2 * h)
        assert abs(g[k] - fd) < 1e-4 * np.max(np.abs(g)), (k, g[k], fd)


def test_adam_lowers_the_cost_within_the_bounds(case):
    """The reverse-mode optimiser (optax's Adam moments, projected) on the same move: a few
    steps lower the cost, and every knot stays in the box."""
    robot, target, kwargs, _ = case
    opts = kwargs["options"]
    plan = cr.optimise_trajectory(robot, TIMES, target, **dict(kwargs, options=cr.TrajectoryOptions(
        knots=opts.knots, max_tension=opts.max_tension, method="adam", max_steps=4,
        learning_rate=0.05)))
    assert plan.num_steps == 4 and plan.result == cr.RESULTS.max_steps_reached
    assert plan.cost_history[-1] < plan.cost_history[0]
    values = np.asarray(plan.profile.values)
    assert np.all(values >= 0.0) and np.all(values <= opts.max_tension)


@pytest.mark.parametrize("change, match", [
    (dict(target_tip=np.full((TIMES.size, 3), np.nan)), "not finite"),
    (dict(target_tip=np.zeros((TIMES.size - 1, 3))), "expected shape"),
    (dict(target_times=TIMES[::-1]), "increasing"),
    (dict(horizon=0.0), "horizon"),
    (dict(horizon=-1.0), "horizon"),
    (dict(weights=np.zeros(TIMES.size)), "weights"),
    (dict(start=[1.0, np.nan, 0.0]), "finite"),
    (dict(guess=np.zeros((2, 3))), "guess"),
])
def test_bad_input_one_line_error(case, change, match):
    robot, target, kwargs, _ = case
    args = {**kwargs, "target_times": TIMES, "target_tip": target, **change}
    with pytest.raises(ValueError, match=match) as err:
        cr.optimise_trajectory(robot, args.pop("target_times"), args.pop("target_tip"), **args)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("field, value", [("max_tension", 0.0), ("max_tension", -1.0),
                                          ("knots", 1), ("rate_penalty", float("nan")),
                                          ("method", "newton"), ("max_steps", 0)])
def test_bad_options_one_line_error(field, value):
    with pytest.raises(ValueError, match=field) as err:
        cr.TrajectoryOptions(**{field: value})
    assert "\n" not in str(err.value)
