"""Displacement-controlled statics: cables pulled in by position-controlled motors, extensible
tendons, slack cables, implicit derivatives, robot files and the command line.

Every solve here is eager with robots of the paper's shape, so they share one compiled damped
Newton program (the robot is an argument of it, not a constant); the Jacobians share one
compiled derivative program and the reverse-mode check (on two disks) compiles one gradient
(no continuation fallback: `QUASI_NEWTON_ONLY`).
"""

from __future__ import annotations

import json
import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cr_jax as cr
from cr_jax.cli import main

STIFFNESS = 2e4  # N: E_t A_t of a 0.5 mm steel-ish tendon
ROBOT = cr.paper_robot(tendon_stiffness=STIFFNESS)
#: Cable 1 pulled in, cable 2 paid out (slack), cable 3 a little.
MIXED = np.array([1.0e-3, -1.5e-3, 0.2e-3])
QUASI_NEWTON_ONLY = cr.StaticsSolver(continuation=False)


def lengths(robot, sol):
    return np.asarray(cr.model.cable_lengths(robot, sol.q))


@pytest.mark.parametrize("friction, iterations",
                         [("loading", None), ("unloading", None), ("none", None), ("loading", 3)])
def test_same_shape_as_the_tension_solve_at_the_tensions_it_reports(friction, iterations):
    sol = cr.solve_statics(
        ROBOT, cr.Displacements(MIXED), friction_bound=friction, friction_iterations=iterations
    )
    assert sol.success and np.all(np.asarray(sol.tensions) >= 0)
    assert np.asarray(sol.slack).tolist() == [False, True, False]
    ref = cr.solve_statics(
        ROBOT, sol.tensions, friction_bound=friction, friction_iterations=iterations
    )
    gap_mm = 1e3 * np.max(np.abs(np.asarray(ref.disk_positions - sol.disk_positions)))
    assert gap_mm <= 1e-6, gap_mm
    np.testing.assert_allclose(np.asarray(ref.segment_tensions),
                               np.asarray(sol.segment_tensions), rtol=1e-8, atol=1e-9)
    # The stretch equation holds: the unstretched cable needed is what is left inside.
    rest = np.asarray(cr.model.cable_lengths(ROBOT, np.zeros((8, 3))))
    taut = ~np.asarray(sol.slack)
    needed = lengths(ROBOT, sol) - np.asarray(sol.elongation)
    np.testing.assert_allclose(needed[taut], (rest - MIXED)[taut], rtol=0, atol=1e-12)


def test_stiff_tendons_converge_to_the_inextensible_limit():
    d = np.array([2e-3, -3e-3, -3e-3])
    limit = cr.solve_statics(cr.paper_robot(), cr.Displacements(d))
    # Inextensible: the taut cable's path is exactly its rest length minus the pull.
    rest = np.asarray(cr.model.cable_lengths(ROBOT, np.zeros((8, 3))))
    assert abs(lengths(ROBOT, limit)[0] - (rest[0] - d[0])) < 1e-12
    errors = []
    for k in (1e4, 1e5, 1e6, 1e7):
        sol = cr.solve_statics(cr.paper_robot(tendon_stiffness=k), cr.Displacements(d))
        errors.append(float(np.max(np.abs(np.asarray(sol.tip_position - limit.tip_position)))))
    # First order in the compliance: ten times stiffer, ten times closer.
    ratios = np.array(errors[1:]) / np.array(errors[:-1])
    assert np.all((ratios > 0.08) & (ratios < 0.12)), (errors, ratios)
    assert errors[-1] < 1e-6  # m, at E_t A_t = 1e7 N


def test_a_pushed_cable_goes_slack_instead_of_pushing():
    pushed = cr.solve_statics(ROBOT, cr.Displacements([1e-3, -5e-3, 0.0]))
    pushed_more = cr.solve_statics(ROBOT, cr.Displacements([1e-3, -10e-3, 0.0]))
    for sol, d in ((pushed, -5e-3), (pushed_more, -10e-3)):
        assert bool(sol.slack[1]) and not bool(sol.slack[0])
        assert 0 <= float(sol.tensions[1]) < 1e-9
        assert float(sol.gap[1]) > 0  # spare cable, not compression
    # Paying out more of a slack cable changes nothing.
    diff = np.max(np.abs(np.asarray(pushed.disk_positions - pushed_more.disk_positions)))
    assert diff < 1e-10
    np.testing.assert_allclose(float(pushed_more.gap[1]) - float(pushed.gap[1]), 5e-3,
                               rtol=1e-6)


@pytest.mark.parametrize("stiffness", [STIFFNESS, math.inf])
def test_every_cable_slack_with_gravity_only_converges_to_the_sag(stiffness):
    robot = cr.paper_robot(tendon_stiffness=stiffness)
    sol = cr.solve_statics(robot, cr.Displacements([-5e-3] * 3))
    assert sol.success and np.all(np.asarray(sol.slack))
    assert np.all(np.asarray(sol.tensions) < 1e-9)
    sag = cr.solve_statics(robot, np.zeros(3))
    assert np.max(np.abs(np.asarray(sol.disk_positions - sag.disk_positions))) < 1e-9
    assert float(sol.tip_position[0]) < -0.02  # it does sag (20 mm and more)


def test_frictionless_closed_form_for_one_cable():
    # One subsegment, one cable, no gravity: the cable is the chord between two holes.
    k, r, length, d = 5e3, 0.0125, 0.03, 0.4e-3
    robot = cr.paper_robot(n_disks=1, segment_length=length, hole_radius=r, hole_angle=[0.0],
                           gravity=(0.0, 0.0, 0.0), tendon_stiffness=k)
    for pretension in (0.0, 2.0):
        sol = cr.solve_statics(
            robot, cr.Displacements([d], pretension=pretension), friction_bound="none"
        )
        rest = length / (1 + pretension / k)  # the unstretched cable at zero input
        ell = float(lengths(robot, sol)[0])
        tension = float(sol.tensions[0])
        # Hooke: T = E_t A_t (ℓ(q) − (Λ − Δ)) / (Λ − Δ) (to the solver's tolerance).
        np.testing.assert_allclose(tension, k * (ell - (rest - d)) / (rest - d), rtol=1e-7)
        # The chord of a bend of curvature κ toward the cable: 2 (1/κ − r) sin(κ L / 2).
        kappa = float(np.hypot(*np.asarray(sol.q)[0, :2]))
        np.testing.assert_allclose(ell, 2 * (1 / kappa - r) * math.sin(kappa * length / 2),
                                   rtol=1e-12)
        np.testing.assert_allclose(float(sol.elongation[0]), ell - (rest - d), rtol=0,
                                   atol=1e-12)


def test_tip_jacobian_against_finite_differences():
    jac = cr.tip_jacobian(ROBOT, cr.Displacements(MIXED), solver=QUASI_NEWTON_ONLY)
    h = 1e-7  # m

    def tip(d, robot=ROBOT):
        return np.asarray(cr.solve_statics(robot, cr.Displacements(d)).tip_position)

    fd = np.stack([(tip(MIXED + h * e) - tip(MIXED - h * e)) / (2 * h) for e in np.eye(3)], -1)
    np.testing.assert_allclose(np.asarray(jac.position), fd, rtol=1e-5, atol=1e-6)
    # With respect to the tendon stiffness of the taut cable 1 (m/N).
    hk = 1e-4 * STIFFNESS
    up = tip(MIXED, cr.paper_robot(tendon_stiffness=[STIFFNESS + hk, STIFFNESS, STIFFNESS]))
    down = tip(MIXED, cr.paper_robot(tendon_stiffness=[STIFFNESS - hk, STIFFNESS, STIFFNESS]))
    fd_k = (up - down) / (2 * hk)
    assert np.max(np.abs(fd_k)) > 1e-9
    np.testing.assert_allclose(np.asarray(jac.stiffness_position)[:, 0], fd_k, rtol=1e-5,
                               atol=1e-12)
    assert abs(float(jac.stiffness_position[0, 1])) < 1e-12  # slack cable 2: no effect


def test_everything_finite_at_the_straight_robot_with_zero_input():
    robot = cr.paper_robot(gravity=(0.0, 0.0, 0.0))  # inextensible
    jac = cr.tip_jacobian(robot, cr.Displacements(np.zeros(3)), solver=QUASI_NEWTON_ONLY)
    sol = jac.solution
    assert bool(sol.success)
    for leaf in (
        sol.q,
        sol.tensions,
        sol.gap,
        sol.elongation,
        jac.position,
        jac.orientation,
        jac.stiffness_position,
    ):
        assert np.all(np.isfinite(np.asarray(leaf)))
    assert np.max(np.abs(np.asarray(sol.q))) < 1e-9
    # Equal tensions in inextensible cables do nothing: their level is set by the smoothing
    # and the tolerance, and stays small.
    assert np.all(np.asarray(sol.tensions) < 0.05)
    # Pulling cable 1 in bends the robot toward it (+x).
    assert float(jac.position[0, 0]) > 0


def test_robot_file_carries_the_tendon_stiffness(tmp_path):
    robot = cr.paper_robot(tendon_stiffness=[2e4, math.inf, 3e4])
    for suffix in (".json", ".toml"):
        path = tmp_path / f"robot{suffix}"
        cr.save_robot(robot, path)
        back = cr.load_robot(path)
        np.testing.assert_allclose(np.asarray(back.tendon_compliance),
                                   np.asarray(robot.tendon_compliance), rtol=1e-15, atol=0)
        assert np.isinf(float(back.tendon_stiffness[1]))
    json.loads((tmp_path / "robot.json").read_text())  # strict JSON ("inf" as a string)
    assert "tendon_stiffness" not in cr.paper_robot().to_dict()  # absent = inextensible
    np.testing.assert_array_equal(np.asarray(cr.paper_robot().tendon_compliance), 0.0)


@pytest.mark.parametrize("value", [0.0, -1e4, math.nan, [1e4, -1.0, 1e4]])
def test_bad_tendon_stiffness_is_a_one_line_error(value):
    with pytest.raises(ValueError, match=r"^Robot\.tendon_stiffness must be > 0 N[^\n]*$"):
        cr.paper_robot(tendon_stiffness=value)


@pytest.mark.parametrize("displacements, pretension, match", [
    ([1e-3, math.nan, 0.0], None, "displacements must be finite"),
    ([1e-3, 0.0], None, r"displacements: expected shape \(3,\)"),
    ([1e-3, 0.0, 0.0, 0.0], None, r"displacements: expected shape \(3,\)"),
    ([1e-3, 0.0, 0.0], -1.0, "pretension must be >= 0"),
    ([1e-3, 0.0, 0.0], [1.0, math.inf, 0.0], "pretension must be finite"),
])
def test_bad_input_is_a_one_line_value_error(displacements, pretension, match):
    with pytest.raises(ValueError, match=match) as err:
        cr.solve_statics(ROBOT, cr.Displacements(displacements, pretension=pretension))
    assert "\n" not in str(err.value)


def test_overconstrained_displacements_warn_in_the_api_and_the_cli(capsys):
    """Inextensible tendons, every cable taut (the default robot, 3 / 1.5 / 0 mm): the cable
    lengths over-constrain the shape, and the tension solve at the tensions found reaches
    another equilibrium; both the API and `cr-jax statics` say so in one line."""
    d = np.array([3e-3, 1.5e-3, 0.0])
    with pytest.warns(cr.OverconstrainedWarning, match="tendon_stiffness") as record:
        sol = cr.solve_statics(cr.paper_robot(), cr.Displacements(d))
    assert sol.success and not np.any(np.asarray(sol.slack))
    assert all("\n" not in str(w.message) for w in record)
    other = cr.solve_statics(cr.paper_robot(), sol.tensions)
    assert np.linalg.norm(np.asarray(other.tip_position - sol.tip_position)) > 1e-2  # m
    with warnings.catch_warnings():  # finite stiffness, or a slack cable: no warning
        warnings.simplefilter("error", cr.OverconstrainedWarning)
        cr.solve_statics(ROBOT, cr.Displacements(d))
        cr.solve_statics(cr.paper_robot(), cr.Displacements([2e-3, -3e-3, -3e-3]))
    assert main(["statics", "--displacements", "3", "1.5", "0", "--units", "mm"]) == 0
    lines = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(lines) == 1 and "tendon_stiffness" in lines[0], lines


def test_cli_displacements(capsys, tmp_path):
    path = tmp_path / "robot.toml"
    cr.save_robot(ROBOT, path)
    code = main(["statics", "--displacements", "1", "-1.5", "0.2", "--units", "mm",
                 "--robot", str(path), "--json"])
    record = json.loads(capsys.readouterr().out)
    assert code == 0 and record["success"]
    lib = cr.solve_statics(ROBOT, cr.Displacements(MIXED))
    np.testing.assert_allclose(record["tensions"], np.asarray(lib.tensions), rtol=1e-9)
    np.testing.assert_allclose(record["displacements"], MIXED, rtol=1e-15)
    assert record["slack"] == [bool(s) for s in np.asarray(lib.slack)]
    assert record["units"]["displacements"] == "m"


@pytest.mark.parametrize("argv, match", [
    (["--displacements", "1", "0"], r"expected shape \(3,\)"),
    (["--displacements", "1", "nan", "0"], "finite"),
    (["--displacements", "1", "0", "0", "--tensions", "1", "0", "0"], "not allowed with"),
    (["--displacements", "1", "0", "0", "--units", "km"], "invalid choice"),
    (["--displacements", "1", "0", "0", "--pretension", "-2"], ">= 0"),
    (["--tensions", "1", "0", "0", "--pretension", "2"], "needs --displacements"),
])
def test_cli_bad_displacements_exit_2(capsys, argv, match):
    assert main(["statics", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("cr-jax: error:")
    assert __import__("re").search(match, err), err


@jax.jit
def tip_x_gradients(robot, d):
    """∂ tip x / ∂(robot, displacements) by reverse mode, one compiled program."""
    def tip_x(robot, d):
        return cr.solve_statics(
            robot, cr.Displacements(d), solver=QUASI_NEWTON_ONLY, throw=False
        ).tip_position[0]

    return jax.grad(tip_x, argnums=(0, 1))(robot, d)


def test_reverse_mode_through_an_inextensible_robot_is_finite():
    # The compliance leaf is 0 for an inextensible cable (no inf in the pytree), so jax.grad
    # with respect to the whole robot stays finite (two disks: the claim is not about size).
    robot_bar, d_bar = tip_x_gradients(cr.paper_robot(n_disks=2),
                                       jnp.array([1e-3, -1e-3, -1e-3]))
    for leaf in jax.tree_util.tree_leaves(robot_bar):
        assert np.all(np.isfinite(np.asarray(leaf)))
    assert float(d_bar[0]) > 0  # pulling the taut cable 1 in moves the tip toward +x
    assert float(robot_bar.tendon_compliance[0]) < 0  # a softer cable 1 pulls less far
