"""`cr_jax.to_mjcf`: the MuJoCo model of a robot loads, has the robot's bodies, hinges, cables
and masses, its hinges map onto cr_jax's coordinates, and its gravity sag, natural frequencies
and damping ratios agree with cr_jax's statics and modal analysis. Needs mujoco (the `test`
extra); skipped without it.

The MuJoCo equilibria are solved by Newton's method on the static generalized force
qfrc_passive + qfrc_actuator - qfrc_bias (at rest), with its Jacobian by central differences:
exact to the solver's tolerance, unlike running a damped simulation to rest.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

import cr_jax as cr

mujoco = pytest.importorskip("mujoco")

#: Difference step of the static stiffness, rad (the force is smooth: error ~ h², round-off
#: ~ 1e-16/h, both far below the checks).
FD_STEP = 1e-7


def _angle_scale(robot) -> np.ndarray:
    """dφ/dq (N, 3): hinge angles φ = (L0 β, L0 γ, ε) per subsegment."""
    length = np.asarray(robot.segment_length)
    return np.stack([length, length, np.ones_like(length)], axis=-1)


class MujocoRobot:
    """A loaded export with the static force, its stiffness and the equilibrium."""

    def __init__(self, robot):
        self.robot = robot
        self.model = mujoco.MjModel.from_xml_string(cr.to_mjcf(robot))
        self.data = mujoco.MjData(self.model)
        self.tip = self.model.body(f"disk_{robot.n_disks}").id

    def static_force(self, qpos, ctrl):
        """Generalized force at rest (nv,): springs, tendons, gravity."""
        d = self.data
        d.qpos[:], d.qvel[:], d.ctrl[:] = qpos, 0.0, ctrl
        mujoco.mj_forward(self.model, d)
        return d.qfrc_passive + d.qfrc_actuator - d.qfrc_bias

    def stiffness(self, qpos, ctrl):
        """K = -∂(static force)/∂qpos (nv, nv), central differences."""
        columns = []
        for k in range(self.model.nv):
            step = np.zeros(self.model.nq)
            step[k] = FD_STEP
            columns.append(self.static_force(qpos + step, ctrl)
                           - self.static_force(qpos - step, ctrl))
        return -np.stack(columns, axis=1) / (2 * FD_STEP)

    def equilibrium(self, ctrl):
        """qpos at rest under controls `ctrl` (Newton from straight) and the tip there (3,) m."""
        qpos = np.zeros(self.model.nq)
        for _ in range(30):
            force = self.static_force(qpos, ctrl)
            if np.max(np.abs(force)) < 1e-13:
                break
            qpos = qpos + np.linalg.solve(self.stiffness(qpos, ctrl), force)
        else:
            pytest.fail(f"MuJoCo equilibrium not found (residual {np.max(np.abs(force)):.2e})")
        self.static_force(qpos, ctrl)
        return qpos, self.data.xpos[self.tip].copy()

    def mass_matrix(self, qpos):
        self.static_force(qpos, np.zeros(self.model.nu))
        full = np.zeros((self.model.nv, self.model.nv))
        try:
            mujoco.mj_fullM(self.model, self.data, full)  # mujoco >= 3.5: (m, d, dst)
        except TypeError:
            mujoco.mj_fullM(self.model, full, self.data.qM)  # older: (m, dst, qM)
        return full


@pytest.fixture(scope="module")
def paper():
    return MujocoRobot(cr.paper_robot())


@pytest.fixture(scope="module")
def paper_rest(paper):
    """The zero-tension equilibria: MuJoCo's (qpos, tip) and cr_jax's frictionless solution."""
    robot = paper.robot
    return paper.equilibrium(np.zeros(3)), cr.solve_statics(
        robot, np.zeros(3), friction_bound="none"
    )


@pytest.fixture(scope="module")
def paper_linear(paper, paper_rest):
    """MuJoCo's mass matrix and static stiffness (nv, nv) at its zero-tension rest."""
    (qpos, _), _ = paper_rest
    return paper.mass_matrix(qpos), paper.stiffness(qpos, np.zeros(3))


def test_model_has_the_robots_bodies_hinges_cables_and_inertia(two_segment_robot):
    robot = two_segment_robot  # non-uniform disks, cables tied to disks 2 and 4
    m = MujocoRobot(robot).model
    n, c = robot.n_disks, robot.n_cables
    assert (m.nbody, m.njnt, m.nq, m.nv, m.ntendon, m.nu) == (n + 1, 3 * n, 3 * n, 3 * n, c, c)
    assert m.nsite == sum(t + 1 for t in robot.tie_disk)
    assert list(m.tendon_num) == [t + 1 for t in robot.tie_disk]
    np.testing.assert_allclose(m.body_mass[1:], robot.disk_mass, rtol=1e-15)
    assert math.isclose(float(np.sum(m.body_mass)), float(np.sum(robot.disk_mass)),
                        rel_tol=1e-14)
    inertia = np.stack([robot.disk_inertia_radial, robot.disk_inertia_radial,
                        robot.disk_inertia_axial], -1)
    np.testing.assert_allclose(m.body_inertia[1:], inertia, rtol=1e-15)
    np.testing.assert_allclose(m.body_ipos[1:], 0.0, atol=0)
    np.testing.assert_allclose(m.opt.gravity, robot.gravity, rtol=1e-15)
    # Hinge gains: E J / L0 and C_b / L0 (bending), G Jzz / L0 and C_t (twist), per radian.
    scale = _angle_scale(robot).ravel() ** 2
    np.testing.assert_allclose(m.jnt_stiffness, np.ravel(robot.stiffness) / scale, rtol=1e-14)
    damping = np.stack([robot.bending_damping / robot.segment_length] * 2
                       + [np.broadcast_to(robot.torsion_damping, (n,))], -1)
    np.testing.assert_allclose(m.dof_damping, np.ravel(damping), rtol=1e-14)
    np.testing.assert_array_equal(m.actuator_gear[:, 0], -1.0)


def test_hinges_follow_cr_jax_coordinates_to_first_order(two_segment_robot):
    """At small q (bend angles ~1e-3 rad) the MuJoCo disk poses, holes and cable lengths match
    cr_jax's at qpos = (L0 β, L0 γ, ε): errors are second order (~L0 θ², 1e-8 m), the
    displacements first order (~L0 θ, 3e-5 m); a wrong axis, sign or pivot breaks it."""
    robot = two_segment_robot
    mj = MujocoRobot(robot)
    q = np.random.default_rng(0).uniform(-1.0, 1.0, (robot.n_disks, 3)) * [0.05, 0.05, 1e-3]
    mj.static_force((q * _angle_scale(robot)).ravel(), np.zeros(robot.n_cables))
    kin = cr.model.forward_kinematics(q, robot.segment_length)
    straight = cr.model.forward_kinematics(np.zeros_like(q), robot.segment_length)
    moved = np.max(np.abs(np.asarray(kin.positions - straight.positions)))
    assert moved > 1e-5
    np.testing.assert_allclose(mj.data.xpos[1:], kin.positions[1:], rtol=0, atol=1e-3 * moved)
    np.testing.assert_allclose(
        mj.data.xmat[1:].reshape(-1, 3, 3), kin.rotations[1:], rtol=0, atol=1e-5
    )
    holes = np.asarray(cr.model.hole_positions(robot, kin))
    for j, tie in enumerate(robot.tie_disk):
        for i in range(tie + 1):
            site = mj.model.site(f"hole_{i}_{j + 1}").id
            np.testing.assert_allclose(mj.data.site_xpos[site], holes[i, j], atol=1e-3 * moved)
    lengths = np.asarray(cr.model.cable_lengths(robot, kin))
    np.testing.assert_allclose(mj.data.ten_length, lengths, rtol=0, atol=1e-3 * moved)


def test_gravity_sag_matches_cr_jax_statics(paper, paper_rest):
    """The paper robot lies horizontal (g along -x0): a sag of ~22 mm, to agree to 0.1 mm."""
    (_, tip), solution = paper_rest
    tip_cr = np.asarray(solution.disk_positions[-1])
    assert tip_cr[0] < -0.015  # a real sag, so the check can fail
    np.testing.assert_allclose(tip, tip_cr, rtol=0, atol=1e-4)


def test_a_tension_pulls_its_cable_in(paper):
    """0.2 N in cable 1 bends the robot toward it (+x0): the tip moves as cr_jax's frictionless
    statics say, to 2 % of the move (the hinge's larger moment arm shows at finite bends)."""
    robot = paper.robot
    ctrl = np.array([0.2, 0.0, 0.0])
    (_, rest), (_, pulled) = paper.equilibrium(np.zeros(3)), paper.equilibrium(ctrl)
    move_cr = np.asarray(
        cr.solve_statics(robot, ctrl, friction_bound="none").disk_positions[-1]
        - cr.solve_statics(robot, np.zeros(3), friction_bound="none").disk_positions[-1]
    )
    move = pulled - rest
    assert move[0] > 5e-3
    np.testing.assert_allclose(move, move_cr, rtol=0, atol=0.02 * np.linalg.norm(move_cr))


def test_natural_frequencies_and_damping_match_modal_analysis(paper, paper_rest, paper_linear):
    """The first two modes (bending in and out of the plane of gravity) about the sagged
    equilibrium: undamped frequencies to 1 %, Kelvin–Voigt damping ratios to 1 %."""
    modes = cr.modal_analysis(paper.robot, q=paper_rest[1])
    mass, stiffness = paper_linear
    chol_inv = np.linalg.inv(np.linalg.cholesky(mass))
    reduced = chol_inv @ stiffness @ chol_inv.T
    lam, vec = np.linalg.eigh(0.5 * (reduced + reduced.T))
    shapes = chol_inv.T @ vec  # mass-normalised
    omega = np.sqrt(lam[:2])
    np.testing.assert_allclose(omega / (2 * np.pi), modes.frequencies[:2], rtol=0.01)
    zeta = np.einsum("in,i,in->n", shapes[:, :2], paper.model.dof_damping, shapes[:, :2]) / (
        2 * omega
    )
    np.testing.assert_allclose(zeta, modes.damping_ratios[:2], rtol=0.01)


def test_default_timestep_keeps_rk4_stable(paper, paper_linear):
    """RK4's amplification |1 + z + z²/2 + z³/6 + z⁴/24| (z = λ h) stays <= 1 for every
    eigenvalue λ of the damped linearisation at rest (the stiffest mode, ~604 Hz, bounds h)."""
    mass, stiffness = paper_linear
    n = mass.shape[0]
    damping = np.diag(paper.model.dof_damping)
    state = np.block([[np.zeros((n, n)), np.eye(n)],
                      [-np.linalg.solve(mass, stiffness), -np.linalg.solve(mass, damping)]])
    z = np.linalg.eigvals(state) * paper.model.opt.timestep
    assert paper.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert np.max(np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)) <= 1.0


def test_bad_arguments_are_one_line_errors(paper):
    robot = paper.robot
    for call, match in [
        (lambda: cr.to_mjcf("robot"), "expected a Robot"),
        (lambda: cr.to_mjcf(robot, timestep=0.0), "timestep"),
        (lambda: cr.to_mjcf(robot, timestep=float("nan")), "timestep"),
        (lambda: cr.to_mjcf(robot, integrator="rk4"), "integrator"),
        (lambda: cr.to_mjcf(robot, name=""), "name"),
    ]:
        with pytest.raises(ValueError, match=match) as err:
            call()
        assert "\n" not in str(err.value)
    xml = cr.to_mjcf(robot, timestep=1e-3, integrator="implicitfast", name="a<b")
    model = mujoco.MjModel.from_xml_string(xml)
    assert model.opt.timestep == 1e-3
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def test_export_does_not_import_mujoco():
    code = ("import sys, cr_jax; cr_jax.to_mjcf(cr_jax.paper_robot(n_disks=2)); "
            "assert 'mujoco' not in sys.modules, 'mujoco imported'")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert run.returncode == 0, run.stderr
