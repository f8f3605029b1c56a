"""Sweeps (`sweep_statics`, `sweep_grid`, `continuation`, `hysteresis_loop`): batched equilibria
against single solves, warm-started continuation against cold starts, the friction hysteresis
loop, mirror symmetry over a grid, non-convergence reporting (also under a tighter
`StaticsSolver`) and input validation.

Compile budget: every test uses the paper robot with the default chunk (256) and block (64)
sizes, so the whole module compiles the batched solver and the continuation block once each
(the single-solve comparisons use `solve_statics`, compiled by the statics tests too).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

import cr_jax
from cr_jax import read_measurements

ROBOT = cr_jax.paper_robot()
# Both solvers stop at max|Q| <= 1e-12 + 1e-10 max|K q| N m per rad, i.e. a relative error of the
# coordinates of ~1e-10; over a 0.24 m robot that is ~3e-11 m. 1e-9 m leaves a 30x margin.
SAME_EQUILIBRIUM_M = 1e-9


@functools.cache
def random_sweep():
    """300 random tensions (> one chunk of 256: exercises padding and concatenation)."""
    rng = np.random.default_rng(7)
    tensions = rng.uniform(0.0, 8.0, (300, 3))
    return tensions, cr_jax.sweep_statics(ROBOT, tensions, friction_bound="loading")


STEPS = 30  # per branch: 2 x 30 equilibria fit one continuation block of 64


@functools.cache
def cycle():
    """Cable 1 from 0 up to 10 N (loading) and back down (unloading)."""
    return cr_jax.hysteresis_loop(ROBOT, 1, 10.0, STEPS)


@functools.cache
def frictionless_up():
    return cr_jax.continuation(
        ROBOT, cr_jax.tension_path(ROBOT, 1, 0.0, 10.0, STEPS), friction_bound="none"
    )


def test_batched_sweep_matches_single_solves():
    tensions, result = random_sweep()
    assert len(result) == 300
    assert bool(np.all(np.asarray(result.success))), result.summary()
    for k in (0, 137, 255, 256, 299):  # first/last of each chunk and the padded tail
        sol = cr_jax.solve_statics(ROBOT, tensions[k], friction_bound="loading")
        np.testing.assert_allclose(
            np.asarray(result.disk_positions[k]),
            np.asarray(sol.disk_positions),
            atol=SAME_EQUILIBRIUM_M,
        )
        np.testing.assert_allclose(np.asarray(result.tensions[k]), tensions[k])
    assert np.all(np.asarray(result.friction) == -1.0)
    assert result.friction_labels[0] == "loading"
    # The per-equilibrium accessor returns a proper StaticsSolution.
    one = result.solution(137)
    np.testing.assert_allclose(np.asarray(one.tip_position), np.asarray(result.tip_position[137]))
    # Its two chunks one after the other give the same sweep, bit for bit, as at once.
    for workers in (1, 2):
        again = cr_jax.sweep_statics(
            ROBOT, tensions, friction_bound="loading", batching=cr_jax.Batching(workers=workers)
        )
        np.testing.assert_array_equal(again.q, result.q)
        np.testing.assert_array_equal(again.num_steps, result.num_steps)


def test_progress_bar_is_written_to_stderr(capsys):
    tensions, _ = random_sweep()
    cr_jax.sweep_statics(ROBOT, tensions[:20], batching=cr_jax.Batching(progress=True))
    err = capsys.readouterr().err
    assert "sweep:" in err and "20/20" in err and "100%" in err
    cr_jax.sweep_statics(ROBOT, tensions[:20])  # short sweeps are quiet by default
    assert capsys.readouterr().err == ""


def test_tension_grid_order_and_mirror_symmetry_of_cables_2_and_3():
    grid = cr_jax.tension_grid([0.0, 1.0], [2.0, 3.0, 4.0], 5.0)
    assert grid.shape == (6, 3)
    np.testing.assert_array_equal(grid.reshape(2, 3, 3)[1, 2], [1.0, 4.0, 5.0])  # "ij" order
    # Cables 2 and 3 sit at +-120 deg: swapping their tensions mirrors the robot in the x0-z0
    # plane (which contains gravity), so y0 flips sign and x0, z0 stay.
    values = np.array([0.0, 1.5, 3.0, 4.5])
    result, shape = cr_jax.sweep_grid(ROBOT, [2.0], values, values, friction_bound="loading")
    assert shape == (1, 4, 4)
    tip = np.asarray(result.tip_position).reshape(4, 4, 3)
    mirrored = np.swapaxes(tip, 0, 1) * np.array([1.0, -1.0, 1.0])
    np.testing.assert_allclose(tip, mirrored, atol=SAME_EQUILIBRIUM_M)


def test_continuation_matches_cold_starts():
    _, result = random_sweep()
    path = cr_jax.tension_path(ROBOT, 2, 0.0, 8.0, 20, base=[1.0, 0.0, 0.5])
    warm = cr_jax.continuation(ROBOT, path, friction_bound="loading")
    cold = cr_jax.sweep_statics(ROBOT, path, friction_bound="loading")
    assert bool(np.all(np.asarray(warm.success)))
    # The equilibrium is unique in this range: warm and cold starts must find the same one.
    np.testing.assert_allclose(np.asarray(warm.disk_positions), np.asarray(cold.disk_positions),
                               atol=SAME_EQUILIBRIUM_M)
    # Warm starts need fewer solver steps than cold ones.
    assert np.mean(np.asarray(warm.num_steps)) < np.mean(np.asarray(cold.num_steps))


def test_hysteresis_loop_lies_between_the_friction_bounds():
    steps = STEPS
    loop = cycle()
    none = frictionless_up()
    assert len(loop) == 2 * steps and bool(np.all(np.asarray(loop.success)))
    assert loop.friction_labels[:steps] == ["loading"] * steps
    assert loop.friction_labels[steps:] == ["unloading"] * steps
    t = np.asarray(loop.tensions)[:steps, 0]
    bend = cr_jax.tip_bend_angles(loop)
    up, down = bend[:steps], bend[steps:][::-1]
    free = cr_jax.tip_bend_angles(none)
    # Friction lowers the distal tension while loading and raises it while unloading, so the
    # robot bends less than frictionless going up and more coming down, at every tension > 0.
    inner = t > 0.5
    assert np.all(up[inner] < free[inner]) and np.all(free[inner] < down[inner])
    # With no tension there is no friction: both branches start/end at the gravity equilibrium.
    gravity = cr_jax.solve_statics(ROBOT, [0.0, 0.0, 0.0])
    for k in (0, 2 * steps - 1):
        np.testing.assert_allclose(np.asarray(loop.disk_positions[k]),
                                   np.asarray(gravity.disk_positions), atol=SAME_EQUILIBRIUM_M)
    # The loop encloses a positive area; the frictionless "loop" (same path up and down) none.
    assert cr_jax.loop_area(np.concatenate([t, t[::-1]]), bend, steps) > 10.0  # N deg; ~180 here
    assert (
        abs(
            cr_jax.loop_area(
                np.concatenate([t, t[::-1]]), np.concatenate([free, free[::-1]]), steps
            )
        )
        == 0.0
    )
    # The turning point: same tension, two shapes (the jump between the bounds).
    assert down[-1] - up[-1] > 20.0  # deg, ~59 deg at 10 N for mu = 0.15


def test_non_converged_solves_are_reported_and_continuation_recovers():
    # 500 N folds the robot onto itself: the solver stops on a failure status. Its residual is
    # reported, the positions stay finite, and the next step restarts from the last equilibrium.
    path = np.array([[5.0, 0.0, 0.0], [500.0, 0.0, 0.0], [6.0, 0.0, 0.0]])
    result = cr_jax.continuation(ROBOT, path, friction_bound="loading")
    status = np.asarray(result.status)
    assert status[0] == 0 and status[1] != 0 and status[2] == 0
    assert np.asarray(result.residual)[1] > 1e-6
    assert np.all(np.isfinite(np.asarray(result.disk_positions)))
    assert "not" in result.summary()
    cold = cr_jax.solve_statics(ROBOT, path[2])
    np.testing.assert_allclose(np.asarray(result.disk_positions[2]),
                               np.asarray(cold.disk_positions), atol=SAME_EQUILIBRIUM_M)


def test_only_the_members_that_need_it_run_the_continuation():
    """A sweep runs the quasi-Newton solve for the whole batch and the load continuation only
    for the members whose solve failed (30 N unloading: the restart limit after 19 steps),
    as an eager `solve_statics` does: each row equals its single solve, status, load fraction
    and step count included (the continuation's steps added to the first phase's)."""
    tensions = np.array([[2.0, 1.0, 0.0], [30.0, 0.0, 0.0]])
    sweep = cr_jax.sweep_statics(ROBOT, tensions, friction_bound="unloading", throw=False)
    quasi_newton = cr_jax.solve_statics(ROBOT, tensions[1], friction_bound="unloading",
                                        solver=cr_jax.StaticsSolver(continuation=False),
                                        throw=False)
    assert int(quasi_newton.status) == 4  # the fallback's case
    for i, t in enumerate(tensions):
        row = sweep.solution(i)
        single = cr_jax.solve_statics(ROBOT, t, friction_bound="unloading", throw=False)
        assert int(row.status) == int(single.status)
        assert int(row.num_steps) == int(single.num_steps)
        assert float(row.load_fraction) == float(single.load_fraction)
        np.testing.assert_allclose(np.asarray(row.q), np.asarray(single.q), rtol=0, atol=1e-9)
    assert float(sweep.solutions.load_fraction[1]) < 1.0  # the path stops at a fold
    assert int(sweep.num_steps[1]) > int(quasi_newton.num_steps)


def test_tighter_step_limit_is_reported_truthfully_through_a_sweep():
    """A sweep with `StaticsSolver(max_steps=2)` stops every solve after at most 2 steps and
    reports status 1 exactly for the equilibria that need more (the first steps do not depend on
    the limit); `sweep_grid` and continuation take the same solver."""
    tensions, full = random_sweep()
    tight_solver = cr_jax.StaticsSolver(max_steps=2)
    with pytest.raises(cr_jax.NonConvergenceError, match="sweep_statics: .* after 2 steps"):
        cr_jax.sweep_statics(ROBOT, tensions[:40], solver=tight_solver)  # throw=True
    tight = cr_jax.sweep_statics(ROBOT, tensions[:40], friction_bound="loading",
                                 solver=tight_solver, throw=False)
    steps, status = np.asarray(tight.num_steps), np.asarray(tight.status)
    assert np.all(steps <= 2) and np.any(status == 1)
    np.testing.assert_array_equal(status == 1, np.asarray(full.num_steps)[:40] > 2)
    np.testing.assert_array_equal(np.asarray(tight.num_steps), steps)
    assert "not" in tight.summary()
    grid, _ = cr_jax.sweep_grid(ROBOT, [0.0, 6.0], [0.0], [0.0], solver=tight_solver,
                                throw=False)
    assert np.all(np.asarray(grid.num_steps) <= 2) and np.asarray(grid.status)[1] == 1
    # Continuation: warm starts, but the first solve (from straight) needs more than one step.
    path = cr_jax.tension_path(ROBOT, 1, 0.0, 10.0, STEPS)
    warm = cr_jax.continuation(
        ROBOT, path, friction_bound="none", solver=cr_jax.StaticsSolver(max_steps=1)
    )
    assert np.all(np.asarray(warm.num_steps) <= 1) and np.asarray(warm.status)[0] == 1
    # The default solver given explicitly is the default.
    same = cr_jax.hysteresis_loop(ROBOT, 1, 10.0, STEPS, solver=cr_jax.StaticsSolver())
    np.testing.assert_array_equal(np.asarray(same.q), np.asarray(cycle().q))


def test_sweep_csv_is_a_valid_measurement_file(tmp_path):
    loop = cycle()
    path = cr_jax.write_sweep_csv(loop, tmp_path / "loop.csv", comment="test sweep")
    text = path.read_text().splitlines()
    assert text[0] == "# test sweep"
    assert text[1].split(",") == cr_jax.sweep_columns(3, 8)
    assert len(text) == 2 + len(loop)
    data = read_measurements(path, ROBOT)
    assert data.disks == tuple(range(1, 9))  # the tip columns merge with disk 8
    np.testing.assert_allclose(data.positions, np.asarray(loop.disk_positions), rtol=1e-11)
    assert data.friction_labels == loop.friction_labels
    fig = cr_jax.sweep_figure(loop, 1, title="cycle")
    assert len(fig.axes) == 3
    fig.savefig(tmp_path / "loop.png")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(inputs=[[1.0, 2.0]]), "shape"),
        (dict(inputs=[[1.0, -2.0, 0.0]]), "negative"),
        (dict(inputs=[[1.0, np.nan, 0.0]]), "not finite"),
        (dict(inputs=np.zeros((0, 3))), "shape"),
        (dict(inputs=[[1.0, 0.0, 0.0]], friction_bound="sliding"), "friction"),
        (dict(inputs=[[1.0, 0.0, 0.0]], friction_bound=2.0), r"\[-1, 1\]"),
        (dict(inputs=[[1.0, 0.0, 0.0]], friction_iterations=0), "friction_iterations"),
    ],
)
def test_sweep_rejects_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        cr_jax.sweep_statics(ROBOT, **kwargs)


@pytest.mark.parametrize("field", ["chunk_size", "workers"])
def test_batching_rejects_bad_settings(field):
    with pytest.raises(ValueError, match=f"Batching: {field}"):
        cr_jax.Batching(**{field: 0})


@pytest.mark.parametrize(
    ("bad", "match"), [(np.nan, "row 2 is not finite"), (-1.0, "row 2 has a negative tension")]
)
def test_sweep_names_the_bad_row_before_solving(bad, match):
    tensions = np.ones((4, 3))
    tensions[2, 1] = bad
    with pytest.raises(ValueError, match=match):
        cr_jax.sweep_statics(ROBOT, tensions)


def test_paths_reject_bad_input():
    with pytest.raises(ValueError, match="cable"):
        cr_jax.tension_path(ROBOT, 4, 0.0, 1.0, 5)
    with pytest.raises(ValueError, match="steps"):
        cr_jax.tension_path(ROBOT, 1, 0.0, 1.0, 0)
    with pytest.raises(ValueError, match="stop > start"):
        cr_jax.cycle_path(ROBOT, 1, 2.0, 1.0, 5)
    # A cycle needs two tensions per branch, as `cr-jax sweep --friction cycle` asks.
    for steps in (1, 0, 2.5):
        with pytest.raises(ValueError, match="steps"):
            cr_jax.cycle_path(ROBOT, 1, 0.0, 1.0, steps)
        with pytest.raises(ValueError, match="steps"):
            cr_jax.hysteresis_loop(ROBOT, 1, 1.0, steps)
    with pytest.raises(ValueError, match=">= 0"):
        cr_jax.tension_path(ROBOT, 1, -1.0, 1.0, 5)
    with pytest.raises(ValueError, match="3 modes for a path of 2"):
        cr_jax.continuation(ROBOT, np.ones((2, 3)), friction_bound=["loading"] * 3)
    with pytest.raises(ValueError, match="q0"):
        cr_jax.continuation(ROBOT, np.ones((2, 3)), q0=np.zeros((3, 3)))
