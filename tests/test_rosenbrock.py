"""The linearly implicit solver `KaneRosenbrock` (`Integrator(solver="ros34pw2")`): against a
tight-tolerance reference, its order with the approximate Newton matrix (a W-method keeps its
order for any matrix), energy conservation without friction and damping, dissipation with
them. (A batch equal to single runs, ROS34PW2 at a fixed step and split across two devices,
is tested in tests/test_sharding.py.)

A 3-disk robot and 0.1 s runs keep the compilations few: one adaptive program and one
fixed-step program (the step is traced, so all step sizes share it).
"""

from __future__ import annotations

import diffrax
import numpy as np
import pytest

import cr_jax

# 401 output samples everywhere: the sample times are traced, so runs of the same options
# share one compiled program (and the reference shares the `dissipative` run's program of
# tests/test_dynamics.py).
TS = np.linspace(0.0, 1.0, 401)  # s
TS_SHORT = np.linspace(0.0, 0.1, 401)  # s
STEP = [5.0, 0.0, 0.0]  # N in cable 1, from the zero-tension equilibrium
# The order test (and the batch) run frictionless: the friction laws are C⁰ (`sat`) or C¹
# (`smooth`) where a contact starts to slide, which costs every third-order method its order
# there (measured ~2 with either law). With damping, the fastest modes decay instead of
# ringing unresolved at the larger steps.
FRICTIONLESS = cr_jax.ModelOptions(friction="none")
CONSERVATIVE = cr_jax.ModelOptions(friction="none", damping=False)


@pytest.fixture(scope="module")
def robot():
    return cr_jax.paper_robot(n_disks=3)


def _fixed(h):
    return cr_jax.Integrator(solver="ros34pw2", stepsize_controller=diffrax.ConstantStepSize(),
                             dt0=h)


def _fixed_run(robot, tensions, h, model=FRICTIONLESS, initial="equilibrium"):
    res = cr_jax.simulate(robot, tensions, TS_SHORT, initial=initial, model=model,
                          integrator=_fixed(h))
    assert int(res.status) == 0
    return res


@pytest.fixture(scope="module")
def reference(robot):
    """The 5 N step with friction and damping, 1 s, Tsit5 at rtol 1e-10."""
    res = cr_jax.simulate(robot, STEP, TS, integrator=cr_jax.Integrator(rtol=1e-10))
    assert int(res.status) == 0
    return np.asarray(res.tip_position)


_ADAPTIVE = {}


def _adaptive(robot):
    """The 5 N step with friction and damping, 1 s, ROS34PW2 at rtol 1e-6 (run once)."""
    if not _ADAPTIVE:
        _ADAPTIVE["run"] = cr_jax.simulate(
            robot, STEP, TS, integrator=cr_jax.Integrator(solver="ros34pw2", rtol=1e-6))
    return _ADAPTIVE["run"]


def test_adaptive_matches_tight_reference(robot, reference):
    res = _adaptive(robot)
    assert int(res.status) == 0
    error = 1e3 * np.max(np.linalg.norm(np.asarray(res.tip_position) - reference, axis=-1))
    # The tip moves ~30 mm; 1e-3 mm is ~3e-5 of that.
    assert error < 1e-3


def test_fixed_step_is_third_order_with_the_approximate_matrix(robot):
    """The reference is the same method at h = 1e-5 s. The Newton matrix (elastic stiffness
    and damping only here) is far from the true Jacobian: order 3 is the W-method property."""
    def tip(h):
        return np.asarray(_fixed_run(robot, STEP, h).tip_position)

    fine = tip(1e-5)
    steps = (4e-4, 2e-4, 1e-4)
    errors = [np.max(np.linalg.norm(tip(h) - fine, axis=-1)) for h in steps]
    orders = np.log2(np.asarray(errors[:-1]) / np.asarray(errors[1:]))
    assert np.all(orders > 2.6), (errors, orders)  # measured 2.71, 2.95


def test_energy_conserved_without_friction_and_damping(robot):
    """Paper's zero-actuation release. The L-stable method damps what a step does not resolve
    (the fastest modes), so the balance drifts, never upward, and the drift is integration
    error: it falls at about the method's order with the step."""
    def balance(h):
        res = _fixed_run(robot, [0.0, 0.0, 0.0], h, model=CONSERVATIVE, initial="straight")
        kinetic = np.asarray(res.energies.kinetic)
        return np.asarray(res.energies.balance_error), kinetic.max() - kinetic.min()

    coarse, scale = balance(1e-4)
    fine, _ = balance(5e-5)
    assert scale > 0
    assert np.max(coarse) < 1e-9 * scale and np.max(fine) < 1e-9 * scale  # never gains
    assert -np.min(coarse) < 1e-4 * scale  # measured 6.3e-5 of the exchanged energy in 0.1 s
    assert np.min(coarse) / np.min(fine) > 2**2.5


def test_friction_and_damping_never_create_energy(robot):
    e = _adaptive(robot).energies
    assert np.all(np.diff(np.asarray(e.friction_loss)) >= -1e-12)
    assert np.all(np.diff(np.asarray(e.damping_loss)) >= -1e-12)
    assert float(e.friction_loss[-1]) > 0 and float(e.damping_loss[-1]) > 0
