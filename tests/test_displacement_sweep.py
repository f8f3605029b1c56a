"""Batched displacement statics: `sweep_statics` of `Displacements` against single solves, the
compiled solver `compile_statics` of `Displacements` against `solve_statics` (also
under `vmap`), and `cr-jax sweep --displacement` (CSV, JSON, bad input).

One small robot (2 disks, extensible tendons) throughout: the sweep and the command line share
one compiled batch program (the robot is an argument of it, the chunk the default size), the
single solves one eager program, the compiled solver its own and one under vmap.
"""

from __future__ import annotations

import csv
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cr_jax as cr
from cr_jax.cli import main

ROBOT = cr.paper_robot(n_disks=2, segment_length=0.08, tendon_stiffness=2e4)
#: Rows: cable 1 pulled in, cable 2 paid out (slack); all pulled in; all paid out (every
#: cable slack, the robot sags); zero input.
ROWS = np.array([[1.0e-3, -1.5e-3, 0.2e-3], [0.6e-3, 0.3e-3, 0.4e-3],
                 [-1e-3, -1e-3, -1e-3], [0.0, 0.0, 0.0]])
QUASI_NEWTON_ONLY = cr.StaticsSolver(continuation=False)


@pytest.fixture(scope="module")
def sweep():
    return cr.sweep_statics(ROBOT, cr.Displacements(ROWS))


def test_sweep_rows_equal_single_solves(sweep):
    assert len(sweep) == 4 and np.all(sweep.status == 0)
    np.testing.assert_array_equal(sweep.displacements, ROWS)
    assert sweep.friction_labels == ["loading"] * 4
    for i, d in enumerate(ROWS):
        one = cr.solve_statics(ROBOT, cr.Displacements(d))
        np.testing.assert_allclose(sweep.q[i], np.asarray(one.q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(sweep.tensions[i], np.asarray(one.tensions), rtol=1e-10,
                                   atol=1e-12)
        np.testing.assert_array_equal(sweep.slack[i], np.asarray(one.slack))
        assert int(sweep.num_steps[i]) == int(one.num_steps)
    assert not sweep.slack[0, 0] and sweep.slack[0, 1] and np.all(sweep.slack[2])
    assert np.all(sweep.tensions[2] < 1e-9) and np.all(sweep.gap[2] > 0)


@pytest.mark.parametrize("rows, match", [
    (np.array([[1e-3, np.nan, 0.0]]), "row 0 is not finite"),
    (np.zeros((2, 2)), r"expected shape \(B, 3\)"),
])
def test_sweep_bad_input_is_a_one_line_error(rows, match):
    with pytest.raises(ValueError, match=match):
        cr.sweep_statics(ROBOT, cr.Displacements(rows))
    with pytest.raises(ValueError, match="pretension must be >= 0"):
        cr.sweep_statics(ROBOT, cr.Displacements(ROWS, pretension=-1.0))


def test_compiled_solver_equals_solve_statics_of_displacements():
    # Without the fallback (it is not needed here): the traced program stays small.
    compiled = cr.compile_statics(ROBOT, solver=QUASI_NEWTON_ONLY, throw=False)

    def solve(d):
        return compiled(cr.Displacements(d))

    calls = [solve(d) for d in ROWS]
    for d, sol in zip(ROWS, calls):
        ref = cr.solve_statics(ROBOT, cr.Displacements(d))
        np.testing.assert_allclose(np.asarray(sol.q), np.asarray(ref.q), rtol=0, atol=1e-10)
        np.testing.assert_allclose(np.asarray(sol.tensions), np.asarray(ref.tensions),
                                   rtol=1e-8, atol=1e-10)
        assert int(sol.status) == 0 and int(sol.num_steps) == int(ref.num_steps)
    # Under vmap (a traced batch): the same rows.
    batch = jax.vmap(solve)(jnp.asarray(ROWS))
    for i, sol in enumerate(calls):
        np.testing.assert_allclose(np.asarray(batch.q[i]), np.asarray(sol.q), rtol=0,
                                   atol=1e-12)
        assert int(batch.num_steps[i]) == int(sol.num_steps)
    with pytest.raises(ValueError, match="displacements must be finite"):
        solve([1e-3, np.nan, 0.0])


def test_cli_sweep_writes_csv_and_json(sweep, tmp_path, capsys):
    robot_file, out = tmp_path / "robot.toml", tmp_path / "sweep.csv"
    cr.save_robot(ROBOT, robot_file)
    # The first row is ROWS[0]: cable 1 at 1 mm, cable 2 at -1.5 mm, cable 3 at 0.2 mm.
    code = main(["sweep", "--displacement", "--cable", "1", "--from", "1", "--to", "0.6",
                 "--steps", "3", "--units", "mm", "--displacements", "0", "-1.5", "0.2",
                 "--friction", "loading", "--robot", str(robot_file), "--out", str(out),
                 "--json"])
    captured = capsys.readouterr()
    record = json.loads(captured.out)
    assert code == 0 and record["mode"] == "displacement" and record["success"] == 3
    assert "warning" in captured.err  # loading on a decreasing sweep is computed as asked
    with out.open() as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    assert list(rows[0]) == cr.sweep_columns(3, 2, "mm")
    np.testing.assert_allclose([float(r["D1_mm"]) for r in rows], [1.0, 0.8, 0.6])
    first = cr.solve_statics(ROBOT, cr.Displacements(ROWS[0]))
    np.testing.assert_allclose([float(rows[0][f"T{j}_N"]) for j in (1, 2, 3)],
                               np.asarray(first.tensions), rtol=1e-9, atol=1e-12)
    assert [rows[0][f"slack{j}"] == "true" for j in (1, 2, 3)] == np.asarray(
        first.slack).tolist()
    assert all(r["success"] == "true" for r in rows)
    # Still a measurement file: the solved tensions and the shapes.
    measured = cr.read_measurements(out)
    np.testing.assert_allclose(measured.tensions[0], np.asarray(first.tensions), rtol=1e-9,
                               atol=1e-12)


@pytest.mark.parametrize("argv, match", [
    (["--displacement", "--tensions", "1", "0", "0"], "--tensions is for a tension sweep"),
    (["--displacement", "--dynamics", "0.1"], "static"),
    (["--displacement", "--friction", "cycle"], "cycle"),
    (["--displacement", "--displacements", "1", "0"], "expected 3 values"),
    (["--displacement", "--pretension", "-1"], ">= 0"),
    (["--displacement", "--from", "nan"], "finite displacement"),
    (["--displacement", "--units", "km"], "invalid choice"),
    (["--units", "mm"], "--units needs --displacement"),
    (["--displacements", "1", "0", "0"], "needs --displacement"),
])
def test_cli_sweep_bad_displacement_input_exits_2(argv, match, tmp_path, capsys):
    code = main(["sweep", "--cable", "1", "--to", "1", "--steps", "3",
                 "--out", str(tmp_path / "s.csv"), *argv])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0 and err.startswith("cr-jax: error:"), err
    assert __import__("re").search(match, err), err
