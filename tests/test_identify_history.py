"""The hysteresis fit (`fit_parameters(..., options=FitOptions(history=True))`): the rows are
one quasi-static loading/unloading sequence, solved with the friction state carried from row to
row (`solve_statics_history`) and differentiated implicitly through it.

A SYNTHETIC loop (3-disk paper robot, cable 1 up to 9 N and back, true mu = 0.20 and
presliding length 0.2 mm, 0.02 mm of noise) is fitted from mu = 0.15, 0.1 mm: the truth must lie
inside the reported 95 % intervals, and a fit that ignores the history (independent solves at
the loading/unloading bounds, labelled by the direction of the tension) must fit worse. The
implicit derivatives of the history are checked against central differences of the solve.

Compile budget: one history kernel (solve + forward-mode derivatives) and one plain history
solve; the 3-disk robot keeps both small.
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

import cr_jax

TRUE = {"friction_coefficient": 0.20, "presliding_length": 2e-4}
NOISE = 2e-5  # m
PULL = np.array([0, 1.5, 3, 4.5, 6, 7.5, 9, 7.5, 6, 4.5, 3, 1.5, 0], dtype=float)


@pytest.fixture(scope="module")
def loop():
    robot = cr_jax.paper_robot(n_disks=3, **TRUE)
    tensions = np.zeros((PULL.size, 3))
    tensions[:, 0] = PULL
    sol = cr_jax.solve_statics_history(robot, tensions, initial_friction="none")
    assert sol.all_success
    noisy = np.asarray(sol.disk_positions) + NOISE * np.random.default_rng(1).standard_normal(
        np.shape(sol.disk_positions))
    return robot, tensions, sol, noisy


def test_history_fit_recovers_friction_within_its_intervals(loop):
    _, tensions, sol, noisy = loop
    # The loop is a loop: unloading rows lie away from the loading rows at the same tension.
    tip = np.asarray(sol.tip_position)
    assert np.linalg.norm(tip[3] - tip[9]) > 20 * NOISE  # 4.5 N up vs 4.5 N down
    data = cr_jax.Measurements(tensions, np.zeros(PULL.size), noisy, (1, 2, 3),
                               ("SYNTHETIC: solve_statics_history of a loading/unloading loop",))
    start = cr_jax.paper_robot(n_disks=3, friction_coefficient=0.15, presliding_length=1e-4)
    fit = cr_jax.fit_parameters(start, data, ("mu", "presliding_length"),
                                options=cr_jax.FitOptions(history=True, noise_std=NOISE))
    assert fit.success, fit.message
    for k, leaf in enumerate(TRUE):
        assert fit.ci_low[k] <= TRUE[leaf] <= fit.ci_high[k], (fit.names[k], fit.values[k])
        assert fit.std[k] < 0.2 * TRUE[leaf]  # determined by the loop, not by the start
    assert 0.5 * NOISE < fit.sigma < 2.0 * NOISE
    # Without the history (each row at the bound of its tension's direction) the model cannot
    # explain the same data to their noise (measured 2.5x): after the reversal the contacts
    # stick, which is not a bound state.
    direction = np.sign(np.diff(PULL, prepend=PULL[0]))
    bounds = cr_jax.Measurements(tensions, np.where(direction < 0, 1.0, -1.0), noisy,
                                 (1, 2, 3))
    memoryless = cr_jax.fit_parameters(start, bounds, ("mu",),
                                       options=cr_jax.FitOptions(noise_std=NOISE))
    assert memoryless.sigma > 2.0 * NOISE


def test_history_derivatives_are_implicit_and_exact(loop):
    robot, tensions, _, _ = loop

    def tip(mu):
        r = cr_jax.paper_robot(n_disks=3, friction_coefficient=mu,
                               presliding_length=TRUE["presliding_length"])
        return cr_jax.solve_statics_history(r, tensions, initial_friction="none").tip_position

    mu = TRUE["friction_coefficient"]
    d_tip = np.asarray(jax.jit(jax.jacfwd(tip))(mu))
    h = 1e-6
    fd = (np.asarray(tip(mu + h)) - np.asarray(tip(mu - h))) / (2 * h)
    assert np.max(np.abs(fd)) > 1e-3  # m per unit mu: friction moves the unloading rows
    np.testing.assert_allclose(d_tip, fd, rtol=0, atol=1e-6 * np.max(np.abs(fd)))
