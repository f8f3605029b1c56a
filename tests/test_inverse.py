"""Inverse statics (`inverse_statics`): reachable targets are reached with admissible tensions
(checked by an independent forward solve), targets out of reach are reported with their
distance, tension bounds are respected, and bad input raises.

Compile budget: the paper robot; every iteration uses the compiled `tip_jacobian` (shared with
the derivative tests), and the forward checks use `solve_statics`.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import cr_jax
from cr_jax import inverse_statics, rotation_vector

ROBOT = cr_jax.paper_robot()
TOL = 1e-5  # m: 10 µm, ~1e-4 of the robot length
OPTIONS = cr_jax.InverseOptions(tol=TOL)


def forward(tensions):
    return cr_jax.solve_statics(ROBOT, np.asarray(tensions), friction_bound="loading")


def test_reachable_position_is_reached():
    target = forward([4.0, 1.0, 0.5])
    result = inverse_statics(ROBOT, target.tip_position, options=OPTIONS)
    assert result.reached and result.success, result.message
    assert result.position_error <= TOL
    assert np.all(result.tensions >= 0) and np.all(result.tensions <= 20.0)
    # Independent check: the forward statics at the returned tensions puts the tip there.
    # (The tensions need not equal the generating ones: adding the same tension to every cable
    # bends nothing to first order, and the regularisation picks the lowest ones.)
    check = forward(result.tensions)
    assert np.linalg.norm(np.asarray(check.tip_position) - np.asarray(target.tip_position)) <= TOL
    assert min(result.tensions) < 1e-6  # the lowest-tension solution leaves one cable slack


def test_reachable_pose_with_orientation_is_reached():
    target = forward([0.5, 3.0, 0.0])
    result = inverse_statics(ROBOT, target.tip_position, target.tip_rotation,
                             options=cr_jax.InverseOptions(tol=TOL, rotation_tol=1e-4))
    assert result.reached, result.message
    assert result.position_error <= TOL and result.orientation_error <= 1e-4
    rv = rotation_vector(np.asarray(result.solution.tip_rotation)
                         @ np.asarray(target.tip_rotation).T)
    np.testing.assert_allclose(np.linalg.norm(rv), result.orientation_error, atol=1e-12)


def test_target_out_of_reach_reports_the_distance():
    target = np.array([0.05, 0.0, 0.30])  # 0.30 m along the axis: beyond the 0.24 m robot
    result = inverse_statics(ROBOT, target, options=OPTIONS)
    assert not result.reached and not result.success
    assert result.result == cr_jax.RESULTS.target_out_of_reach
    assert "out of reach" in result.message
    tip = np.asarray(forward(result.tensions).tip_position)
    np.testing.assert_allclose(result.position_error, np.linalg.norm(tip - target), atol=1e-9)
    # No point of a 0.24 m robot is closer to the target than 0.30 - 0.24 m along z0.
    assert result.position_error > 0.06 - 1e-9


def test_tension_bounds_are_respected():
    target = forward([4.0, 1.0, 0.5])
    result = inverse_statics(ROBOT, target.tip_position, max_tension=2.0, options=OPTIONS)
    assert not result.reached and np.all(result.tensions <= 2.0 + 1e-12)
    assert np.any(np.isclose(result.tensions, 2.0))  # held at the bound


def test_solver_settings_reach_the_statics_solves():
    target = forward([4.0, 1.0, 0.5])
    default = inverse_statics(ROBOT, target.tip_position, options=OPTIONS)
    explicit = inverse_statics(ROBOT, target.tip_position, options=OPTIONS,
                               solver=cr_jax.StaticsSolver())
    np.testing.assert_array_equal(explicit.tensions, default.tensions)
    with pytest.raises(ValueError, match="fails at the initial tensions"):
        inverse_statics(ROBOT, target.tip_position, solver=cr_jax.StaticsSolver(max_steps=1))


def test_rotation_vector():
    rng = np.random.default_rng(3)
    for angle in (0.0, 1e-8, 0.3, 2.0, math.pi - 1e-9):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        r = np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k  # Rodrigues
        rv = rotation_vector(r)
        if angle > math.pi - 1e-6:  # the axis sign is ambiguous at pi
            rv = rv * np.sign(rv @ axis)
        np.testing.assert_allclose(rv, angle * axis, atol=1e-7)


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        (([0.0, 0.1],), {}, "3 finite numbers"),
        (([0.0, np.nan, 0.2],), {}, "3 finite numbers"),
        (([10.0, 0.0, 230.0],), {}, "units"),
        (([0.0, 0.0, 0.2], np.eye(3) * 2), {}, "rotation"),
        (([0.0, 0.0, 0.2],), {"max_tension": -1.0}, "max_tension"),
        (([0.0, 0.0, 0.2],), {"initial_tensions": [1.0, -1.0, 0.0]}, "initial_tensions"),
        (([0.0, 0.0, 0.2],), {"friction_bound": "sticky"}, "friction"),
    ],
)
def test_bad_input(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        inverse_statics(ROBOT, *args, **kwargs)


@pytest.mark.parametrize(("settings", "match"), [
    ({"tol": 0.0}, "tol"), ({"rotation_tol": -1.0}, "rotation_tol"),
    ({"regularization": -1.0}, "regularization"), ({"max_steps": 0}, "max_steps"),
    ({"rotation_weight": 0.0}, "rotation_weight")])
def test_bad_options(settings, match):
    with pytest.raises(ValueError, match=f"InverseOptions: {match}"):
        cr_jax.InverseOptions(**settings)
