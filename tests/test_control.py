"""Path following with hysteresis compensation (`plan_path`): the compensated plan puts the
tip on its target through an independent replay of the history statics, the memoryless plan
misses by the hysteresis on a reversing path, the planner's Jacobians match central
differences of the replay, bounds hold, and bad input gives a status or a one-line error.

Compile budget: every plan has K = 8 rows (one compiled chunk of the planner's kernel, one
compiled replay of 9 rows, shared by the compensated and the memoryless plan and the checks).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import cr_jax as cr
from cr_jax.cli import main

ROBOT = cr.paper_robot()
TOL = 1e-5  # m
OPTIONS = cr.PathOptions(tolerance=TOL)
K = 8


def _path() -> np.ndarray:
    """Out from the tip at rest (zero tensions) 20 mm along +x and 6 mm along +y, and back
    along the same line to the start: a reversing path, 8 rows (m)."""
    centre = np.asarray(cr.solve_statics(ROBOT, np.zeros(3), friction_bound="none")
                        .tip_position)[:2]
    s = np.array([0.25, 0.5, 0.75, 1.0, 0.75, 0.5, 0.25, 0.0])
    return centre + np.outer(s, [0.020, 0.006])


TARGET = _path()


def _replay(plan, tensions=None):
    t = plan.tensions if tensions is None else tensions
    return cr.solve_statics_history(ROBOT, np.vstack([plan.start, t]))


@pytest.fixture(scope="module")
def plans():
    """(compensated, memoryless) plans of `TARGET`."""
    return (cr.plan_path(ROBOT, TARGET, options=OPTIONS),
            cr.plan_path(ROBOT, TARGET, compensate=False, options=OPTIONS))


def test_compensated_plan_reproduces_its_target_through_an_independent_replay(plans):
    plan = plans[0]
    assert plan.success, plan.message
    assert plan.tensions.shape == (K, 3) and plan.tip_error.shape == (K,)
    replay = _replay(plan)
    assert replay.all_success
    error = np.linalg.norm(np.asarray(replay.tip_position)[1:, :2] - TARGET, axis=1)
    assert np.max(error) <= TOL
    np.testing.assert_allclose(error, plan.tip_error, atol=1e-9)
    np.testing.assert_allclose(plan.planned_error, plan.tip_error, atol=1e-9)


def test_memoryless_plan_misses_by_the_hysteresis(plans):
    compensated, memoryless = plans
    # On target in the model it was made with (frictionless statics) ...
    assert np.max(memoryless.planned_error) <= TOL
    # ... but friction's memory moves the replayed tip, most after the reversal.
    assert not memoryless.success
    assert memoryless.result == cr.RESULTS.target_out_of_reach
    assert np.max(memoryless.tip_error) > 10 * np.max(compensated.tip_error)
    assert np.max(memoryless.tip_error) > 5e-5
    # The same target going out and coming back (rows 2 and 4): the memoryless tensions are
    # the same, the compensated ones are not.
    np.testing.assert_allclose(memoryless.tensions[2], memoryless.tensions[4], atol=1e-5)
    assert np.max(np.abs(compensated.tensions[2] - compensated.tensions[4])) > 1e-3


@pytest.mark.parametrize("row", [2, 5])
def test_planner_jacobian_matches_central_differences_of_the_replay(plans, row):
    """d(tip x, y of row k)/d(tensions of row k), the earlier rows held (row 2 on the way
    out, row 5 after the reversal): the derivative the planner steps with (the history step's
    implicit derivative). A cable at 0 N (the lowest-tension plan leaves one slack) gets the
    one-sided difference of second order."""
    plan = plans[0]
    h = 1e-4  # N

    def tip(j, dt):
        if dt == 0.0:
            return plan.tip_position[row, :2]
        t = plan.tensions.copy()
        t[row, j] += dt
        return np.asarray(_replay(plan, t).tip_position)[row + 1, :2]

    columns = []
    for j in range(3):
        if plan.tensions[row, j] > 2 * h:
            columns.append((tip(j, h) - tip(j, -h)) / (2 * h))
        else:
            columns.append((4 * tip(j, h) - tip(j, 2 * h) - 3 * tip(j, 0.0)) / (2 * h))
    fd = np.stack(columns, axis=-1)
    np.testing.assert_allclose(plan.jacobian[row], fd, rtol=1e-4,
                               atol=1e-4 * np.max(np.abs(fd)))


def test_bounds_hold_and_targets_out_of_reach_give_a_status_and_finite_values():
    """Rows 2-4 need more than the 0.5 N allowed, rows 5-7 lie 0.3 m sideways (beyond the
    0.24 m robot): each is the closest point found, with its status and distance."""
    target = TARGET.copy()
    target[5:] = TARGET[0] + [0.30, 0.0]
    plan = cr.plan_path(ROBOT, target, options=cr.PathOptions(tolerance=TOL, max_tension=0.5))
    assert np.all(plan.tensions >= 0.0) and np.all(plan.tensions <= 0.5)
    assert np.any(np.isclose(plan.tensions[2:5], 0.5))
    assert np.all(plan.row_status[:2] == 0) and np.all(plan.tip_error[:2] <= TOL)
    off = cr.RESULTS.target_out_of_reach
    assert not plan.success and plan.result == off
    assert np.all(plan.row_status[2:] == plan.status)
    assert "row 2" in plan.message and "mm" in plan.message
    assert np.all(plan.tip_error[2:5] > 1e-4) and np.all(plan.tip_error[5:] > 0.05)
    for leaf in (plan.tensions, plan.tip_position, plan.tip_error, plan.jacobian):
        assert np.all(np.isfinite(leaf))


@pytest.mark.parametrize("target, options, start, match", [
    (np.full((K, 2), np.nan), None, None, "row 0 is not finite"),
    (np.zeros((K, 3)), None, None, "expected shape"),
    (np.zeros((0, 2)), None, None, "K >= 1"),
    (np.zeros((K, 2)) + 5.0, None, None, "wrong units"),
    (TARGET, None, [25.0, 0.0, 0.0], "infeasible bounds"),
    (TARGET, None, [-1.0, 0.0, 0.0], "cables cannot push"),
    (TARGET, "options", None, "PathOptions"),
])
def test_bad_input_raises_one_line(target, options, start, match):
    with pytest.raises(ValueError, match=match) as err:
        cr.plan_path(ROBOT, target, start=start, options=options)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("kwargs, match", [
    (dict(max_tension=0.0), "max_tension"), (dict(max_tension=float("nan")), "max_tension"),
    (dict(tolerance=-1e-5), "tolerance"), (dict(regularization=0.0), "regularization"),
    (dict(axes=(0, 0)), "axes"), (dict(axes=(3,)), "axes"), (dict(axes=()), "axes"),
    (dict(max_steps=2), "max_steps"), (dict(max_steps=1.5), "max_steps"),
])
def test_bad_options_raise_one_line(kwargs, match):
    with pytest.raises(ValueError, match=match) as err:
        cr.PathOptions(**kwargs)
    assert "\n" not in str(err.value)


# ---------------------------------------------------------------------------------------------
# `cr-jax plan` (the same target, so the same compiled programs)


def test_cli_plan_writes_the_plan_of_plan_path(plans, tmp_path, capsys):
    target = tmp_path / "path.csv"
    target.write_text("x, y\n" + "\n".join(f"{x:.17g}, {y:.17g}" for x, y in TARGET) + "\n")
    out = tmp_path / "plan.csv"
    code = main(["plan", "--target", str(target), "--units", "m", "--compare", "--out", str(out),
                 "--json"])
    record = json.loads(capsys.readouterr().out)
    assert code == 0 and record["success"] and record["rows"] == K
    np.testing.assert_allclose(record["max_error_m"], plans[0].max_error, rtol=1e-12)
    np.testing.assert_allclose(record["other_plan_max_error_m"], plans[1].max_error, rtol=1e-12)
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    assert table.shape == (K, 2 + 3 + 3 + 2)
    np.testing.assert_allclose(table[:, :2], TARGET, rtol=1e-9)
    np.testing.assert_allclose(table[:, 2:5], plans[0].tensions, rtol=1e-9, atol=1e-12)
    assert np.all(table[:, -1] == 0)


@pytest.mark.parametrize("argv, fragment", [
    (["--target", "missing.csv"], "cannot read"),
    (["--target", "BAD"], "line 2: expected two numbers"),
    (["--circle", "-1"], "radius > 0"),
    (["--circle", "30", "--rows", "2"], "--rows"),
    (["--circle", "30", "--tolerance", "0"], "--tolerance"),
    (["--circle", "30", "--max-tension", "-1"], "max_tension"),
])
def test_cli_plan_bad_input_exits_2_with_one_line(argv, fragment, tmp_path, capsys,
                                                  monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "BAD").write_text("x,y\n1,2,3\n")
    code = main(["plan", *argv])
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code == 2 and out == "" and len(lines) == 1 and fragment in lines[0], err
