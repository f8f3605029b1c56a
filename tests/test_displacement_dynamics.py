"""Displacement-driven (motor) dynamics: `simulate` of `Displacements`, the tendons springs in
series with the robot.

Every run uses the same options, profile type, duration and samples on 3-disk robots that
differ only in their leaves (tendon stiffness, friction coefficient, damping), so all of them
share one compiled program; the equilibria share the compiled displacement and tension
statics.
"""

from __future__ import annotations

import numpy as np
import pytest

import cr_jax as cr
from cr_jax.cli import main

MODEL = cr.ModelOptions(friction="sat")
pytestmark = pytest.mark.optimised  # long fits and simulations (conftest.py)
INTEGRATOR = cr.Integrator(solver="ros34pw2", rtol=1e-6)
DURATION, RATE, RAMP = 0.4, 100.0, 0.02  # s, Hz, s (41 samples)
PRETENSION = 0.5  # N
#: Cable 1 pulled in, cable 3 paid out past its slack point.
PULL = np.array([1e-3, 0.0, -1e-3])


def robot(stiffness=2e3, mu=0.0, damping=3e-3):
    return cr.paper_robot(n_disks=3, tendon_stiffness=stiffness, friction_coefficient=mu,
                          bending_damping=damping, torsion_damping=damping / 30)


def run(rob, displacements=PULL, rtol=None, duration=DURATION):
    # Another rtol or output times of the same count reuse the compiled program.
    integrator = INTEGRATOR if rtol is None else cr.Integrator(solver="ros34pw2", rtol=rtol)
    ts = np.linspace(0.0, duration, round(DURATION * RATE) + 1)
    res = cr.simulate(
        rob,
        cr.Displacements(cr.RampDisplacement(displacements, RAMP), pretension=PRETENSION),
        ts,
        model=MODEL,
        integrator=integrator,
        throw=True,
    )
    assert res.success
    return res


@pytest.fixture(scope="module")
def damped():
    rob = robot()
    return rob, run(rob)


def test_settles_at_the_displacement_statics(damped):
    rob, res = damped
    eq = cr.solve_statics(rob, cr.Displacements(PULL, pretension=PRETENSION),
                          friction_bound="none")
    q = np.asarray(eq.q)
    assert np.abs(np.asarray(res.qd[-1])).max() < 1e-2 * np.abs(q).max()  # nearly at rest
    np.testing.assert_allclose(np.asarray(res.q[-1]), q, atol=1e-3 * np.abs(q).max())
    np.testing.assert_allclose(
        np.asarray(res.applied_tensions[-1]), np.asarray(eq.tensions), rtol=1e-3, atol=1e-6
    )
    assert (
        np.asarray(res.slack[-1]).tolist() == np.asarray(eq.slack).tolist() == [False, False, True]
    )
    np.testing.assert_allclose(np.asarray(res.displacements[-1]), PULL, rtol=0, atol=1e-15)
    # The reported segment tensions stretch each cable by what its path needs.
    np.testing.assert_allclose(np.asarray(res.elongation[-1]), np.asarray(eq.elongation),
                               rtol=1e-3, atol=1e-12)


def test_paid_out_cable_goes_slack_and_never_pushes(damped):
    _, res = damped
    tensions = np.asarray(res.applied_tensions)
    assert np.all(tensions >= 0)
    after_ramp = np.asarray(res.ts) > 0.05
    assert np.all(tensions[after_ramp, 2] < 1e-9)  # cable 3: paid out by 1 mm
    assert np.all(np.asarray(res.slack)[after_ramp, 2])
    assert np.all(tensions[after_ramp, 0] > 0.5)  # cable 1: pulled in, taut


def test_friction_rest_state_is_the_tension_statics_at_the_reported_tensions():
    rob = robot(mu=0.15)
    res = run(rob)
    tensions, s_final = res.applied_tensions[-1], res.friction_factor[-1]
    eq = cr.solve_statics(rob, tensions, friction_bound=s_final)
    q = np.asarray(eq.q)
    assert np.abs(np.asarray(res.qd[-1])).max() < 1e-2 * np.abs(q).max()
    np.testing.assert_allclose(np.asarray(res.q[-1]), q, atol=1e-3 * np.abs(q).max())
    # Friction and damping only take energy out, and the books close.
    e = res.energies
    friction, damping = np.asarray(e.friction_loss), np.asarray(e.damping_loss)
    work = np.abs(np.asarray(e.cable_work)).max()
    assert friction[-1] > 1e-4 * work and damping[-1] > 0.1 * work
    # The friction factors follow the sliding rate of the stretched cable, not of its
    # material (which adds the tendon's stretch rate): the heat dips by 0.25 % of itself
    # while the robot decelerates after the ramp.
    assert np.diff(friction).min() > -1e-2 * friction[-1]
    assert np.diff(damping).min() >= 0
    assert np.abs(np.asarray(e.balance_error)).max() < 1e-4 * work


def test_energy_conserved_without_friction_and_damping():
    # Soft, taut tendons (pre-tension), so that the tendon energy and the ½ c T² share of the
    # motor work (cT/2 ~ 3e-3 of it) are far above the tolerance: K + V + U_tendon − W_motor
    # is constant, and the tendons' books (what the motor put in, minus what the robot
    # received, minus what they store: the friction loss) close to 0. The ramp (20 ms) and
    # 30 ms of free motion.
    res = run(robot(stiffness=300.0, damping=0.0), np.array([1e-3, 0.0, 0.0]), rtol=1e-7,
              duration=0.05)
    e = res.energies
    work, tendon = np.asarray(e.cable_work), np.asarray(e.tendon)
    exchanged = np.abs(work).max()
    assert tendon.max() > 0.5 * exchanged
    drift = (np.asarray(e.mechanical) + tendon - work) - (e.mechanical[0] + tendon[0])
    assert np.abs(drift).max() < 1e-5 * exchanged
    assert np.abs(np.asarray(e.friction_loss)).max() < 1e-5 * exchanged
    assert np.abs(np.asarray(e.balance_error)).max() < 1e-5 * exchanged
    np.testing.assert_array_equal(np.asarray(e.damping_loss), 0.0)


def test_stiffer_tendons_approach_the_inextensible_statics(damped):
    limit = cr.solve_statics(
        cr.paper_robot(n_disks=3),
        cr.Displacements(PULL, pretension=PRETENSION),
        friction_bound="none",
    )
    q_limit = np.asarray(limit.q)
    soft = np.abs(np.asarray(damped[1].q[-1]) - q_limit).max()
    stiff = np.abs(np.asarray(run(robot(stiffness=2e4)).q[-1]) - q_limit).max()
    assert soft > 1e-2 * np.abs(q_limit).max()  # 2e3 N tendons stretch visibly
    assert stiff < 0.2 * soft  # first order in 1/(E_t A_t)


@pytest.mark.parametrize("rob, displacements, fragment", [
    (cr.paper_robot(n_disks=3), PULL, "inextensible"),
    (robot(), [np.nan, 0.0, 0.0], "finite"),
    (robot(), [1e-3, 0.0], "3 cables"),
    (robot(), [1.0, 0.0, 0.0], "whole rest length"),
    (robot(), cr.StepTension([1.0, 0.0, 0.0]), "DisplacementProfile"),
    (robot(), cr.FunctionDisplacement(lambda t: np.nan * t * np.ones(3), 3), "finite"),
])
def test_bad_input_is_a_one_line_error(rob, displacements, fragment):
    with pytest.raises(ValueError, match=fragment) as err:
        cr.simulate(rob, cr.Displacements(displacements), 0.01, model=MODEL)
    assert "\n" not in str(err.value)


def test_batch_equals_single_runs(damped):
    """`simulate` of a batch of `Displacements`: each member is the single run of its
    profile (the same adaptive steps, to rounding), as a list of ramps in one chunk; cable 3
    of the first member goes slack, as in the single run; the (B, C) array form is a batch of
    constant displacements."""
    rob, first = damped
    other = np.array([0.0, 5e-4, 0.0])
    ts = np.linspace(0.0, DURATION, round(DURATION * RATE) + 1)
    options = dict(model=MODEL, integrator=INTEGRATOR)
    ramps = [cr.RampDisplacement(PULL, RAMP), cr.RampDisplacement(other, RAMP)]
    batch = cr.simulate(rob, cr.Displacements(ramps, pretension=PRETENSION), ts, **options,
                        batching=cr.Batching(chunk_size=2, workers=1))
    assert batch.all_success and np.asarray(batch.q).shape == (2, len(ts), 3, 3)
    second = cr.simulate(rob, cr.Displacements(cr.RampDisplacement(other, RAMP),
                                               pretension=PRETENSION), ts, **options)
    for k, single in enumerate((first, second)):
        member = batch.member(k)
        scale = np.abs(np.asarray(single.q)).max()
        np.testing.assert_allclose(np.asarray(member.q), np.asarray(single.q), rtol=0,
                                   atol=1e-8 * scale)
        np.testing.assert_allclose(np.asarray(member.applied_tensions),
                                   np.asarray(single.applied_tensions), rtol=0, atol=1e-8)
        np.testing.assert_array_equal(np.asarray(member.slack), np.asarray(single.slack))
        assert abs(int(batch.num_steps[k]) - int(single.num_steps)) <= 0.01 * int(
            single.num_steps)
    assert np.asarray(batch.slack[0, -1]).tolist() == [False, False, True]
    # Constant displacements as a (B, C) array, held from t = 0: cable 1 pulled in by member 0
    # only (by 1 mm: ~20 N through the 2e3 N tendon at t = 0, before the robot bends), while
    # member 1 starts at its pre-tension there.
    constant = np.stack([PULL, other])
    by_array = cr.simulate(rob, cr.Displacements(constant, pretension=PRETENSION), ts[:5],
                           **options, batching=cr.Batching(chunk_size=2, workers=1))
    assert by_array.all_success
    np.testing.assert_array_equal(np.asarray(by_array.displacements[:, -1]), constant)
    cable_1 = np.asarray(by_array.applied_tensions[:, :, 0])
    assert cable_1[0, 0] > 10.0 and abs(cable_1[1, 0] - PRETENSION) < 0.1


@pytest.mark.parametrize(
    "rob, profiles, fragment",
    [
        (cr.paper_robot(n_disks=3), [PULL], "simulate: cable"),
        (robot(), [cr.StepTension([1.0, 0.0, 0.0])], "DisplacementProfile"),
        (robot(), np.array([PULL, [np.nan, 0.0, 0.0]]), "row 1 is not finite"),
        (
            robot(),
            np.array([PULL, [0.0, 0.0, 1.0]]),
            r"profiles\[1\]: cable 3 .* whole rest length",
        ),
        (robot(), [cr.RampDisplacement(PULL, RAMP), cr.StepDisplacement(PULL)], "differs"),
    ],
)
def test_batch_bad_input_is_a_one_line_error(rob, profiles, fragment):
    with pytest.raises(ValueError, match=fragment) as err:
        cr.simulate(rob, cr.Displacements(profiles), 0.01, model=MODEL)
    assert "\n" not in str(err.value)
    # and tensions are no displacement profiles (a bare list of them carries their kind)
    with pytest.raises(ValueError, match="TensionProfile"):
        cr.simulate(robot(), cr.Tensions([cr.RampDisplacement(PULL, RAMP)]), 0.01)


def test_displacement_profiles_take_both_signs_and_tension_profiles_do_not():
    step = cr.StepDisplacement([-1e-3, 0.0, 2e-3], time=0.1)
    np.testing.assert_array_equal(np.asarray(step(0.2)), [-1e-3, 0.0, 2e-3])
    assert isinstance(step, cr.DisplacementProfile) and not isinstance(step, cr.TensionProfile)
    with pytest.raises(ValueError, match="cables cannot push"):
        cr.StepTension([-1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="pretension"):
        cr.simulate(robot(), cr.Displacements(PULL, pretension=-1.0), 0.01)


@pytest.mark.parametrize("argv, fragment", [
    (["--displacements", "nan", "0", "0"], "finite"),
    (["--displacements", "1", "0"], "expected 3 displacements"),
    (["--displacements", "1", "0", "0", "--tensions", "1", "0", "0"], "not allowed"),
    (["--tensions", "1", "0", "0", "--pretension", "1"], "needs --displacements"),
    (["--displacements", "1", "0", "0", "--units", "mm"], "inextensible"),
])
def test_cli_bad_input_exits_2_with_one_line(capsys, argv, fragment):
    code = main(["simulate", *argv, "--duration", "0.01", "--quiet"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], err
