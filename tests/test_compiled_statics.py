"""`compile_statics`: a fixed robot's statics as a compiled callable of the tensions. It must
give what `solve_statics` gives (the same solve with the robot compiled in as constants),
warm-start, fall back on the load continuation, report and raise failures, reject bad input,
and compose with `jacfwd` and `vmap`."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cr_jax

ROBOT = cr_jax.paper_robot()
SOLVE = cr_jax.compile_statics(ROBOT)


def close(a, b, atol=1e-12):
    np.testing.assert_allclose(np.asarray(a.q), np.asarray(b.q), rtol=0, atol=atol)


def test_same_equilibria_as_solve_statics():
    for tensions in [(0.0, 0.0, 0.0), (5.0, 0.0, 0.0), (3.0, 7.0, 10.0)]:
        sol = SOLVE(tensions)
        ref = cr_jax.solve_statics(ROBOT, tensions)
        close(sol, ref)
        assert int(sol.num_steps) == int(ref.num_steps) and int(sol.status) == 0
    # Friction bound and load are fixed at compile time, as solve_statics takes them: from the
    # equilibrium of another bound and no load, a warm start finds the unloading equilibrium
    # under the load.
    load = cr_jax.ExternalLoad.tip(ROBOT, force=(0.0, 0.05, 0.0))
    unloading = cr_jax.compile_statics(ROBOT, friction_bound="unloading", load=load)
    ref = cr_jax.solve_statics(ROBOT, (4.0, 0.0, 1.0), friction_bound="unloading", load=load)
    sol = unloading((4.0, 0.0, 1.0), q0=SOLVE((4.0, 0.0, 1.0)))
    assert int(sol.num_steps) > 1
    close(sol, ref, atol=1e-9)
    # A warm start from its own solution: at most one (tiny) step, the same point.
    again = unloading((4.0, 0.0, 1.0), q0=sol)
    assert int(again.num_steps) <= 1
    close(again, sol, atol=1e-9)


def test_falls_back_and_reports_like_solve_statics():
    # A step limit of six, which the quasi-Newton solve of 10 N just meets (as solve_statics).
    short = cr_jax.compile_statics(ROBOT, solver=cr_jax.StaticsSolver(max_steps=6),
                                   throw=False)
    sol = short((10.0, 0.0, 0.0))
    ref = cr_jax.solve_statics(ROBOT, (10.0, 0.0, 0.0), solver=cr_jax.StaticsSolver(max_steps=6))
    assert int(sol.status) == int(ref.status) == 0 and int(sol.num_steps) == int(ref.num_steps)
    close(sol, ref, atol=1e-9)
    # A load that folds the robot: raised, or reported with throw=False.
    with pytest.raises(cr_jax.NonConvergenceError, match="compile_statics"):
        SOLVE((500.0, 0.0, 0.0))
    assert int(short((500.0, 0.0, 0.0)).status) == 1


def test_bad_input_is_a_one_line_error():
    with pytest.raises(ValueError, match=">= 0"):
        SOLVE((1.0, -1.0, 0.0))
    with pytest.raises(ValueError, match="one per cable"):
        SOLVE((1.0, 2.0))
    with pytest.raises(ValueError, match="friction"):
        cr_jax.compile_statics(ROBOT, friction_bound="sideways")


def test_composes_with_jacfwd_and_vmap():
    tensions = jnp.array([5.0, 1.0, 0.5])
    jac = jax.jacfwd(lambda t: SOLVE(t).tip_position)(tensions)
    # Central differences of the compiled solve itself (no further compilation).
    step = 1e-3
    columns = [(SOLVE(tensions.at[j].add(step)).tip_position
                - SOLVE(tensions.at[j].add(-step)).tip_position) / (2 * step) for j in range(3)]
    np.testing.assert_allclose(np.asarray(jac), np.stack(columns, -1), rtol=1e-6, atol=1e-9)
    batch = jnp.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [2.0, 3.0, 4.0]])
    sols = jax.vmap(SOLVE)(batch)
    np.testing.assert_array_equal(np.asarray(sols.status), 0)
    for k in range(3):
        close(jax.tree_util.tree_map(lambda x: x[k], sols), SOLVE(batch[k]), atol=1e-9)
