"""The hysteresis fit (`fit_parameters(..., options=FitOptions(history=True))`): the rows are
one quasi-static loading/unloading sequence, solved with the friction state carried from row to
row (`solve_statics_history`) and differentiated implicitly through it.

A SYNTHETIC loop (3-disk paper robot, cable 1 up to 9 N and back, in steps of 0.5 N after the
reversal, where the contacts stick and then slide again; true mu = 0.20, presliding length
0.2 mm and stick fraction 0.8, 0.02 mm of noise) is fitted from mu = 0.15, 0.1 mm and the
default stick fraction 0.97: the truth must lie inside the reported 95 % intervals and the start
outside them, and a fit that ignores the history (independent solves at the loading/unloading
bounds, labelled by the direction of the tension) must fit worse. The implicit derivatives of
the history are checked against central differences of the solve.

Compile budget: one history kernel (solve + forward-mode derivatives) and one plain history
solve; the 3-disk robot keeps both small.
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

import cr_jax

TRUE = {"friction_coefficient": 0.20, "presliding_length": 2e-4, "stick_fraction": 0.8}
START = {"friction_coefficient": 0.15, "presliding_length": 1e-4, "stick_fraction": 0.97}
NOISE = 2e-5  # m
#: N in cable 1. The stick fraction shows where the reversal curve leaves its straight line:
#: 0.5 N steps after the reversal (in steps of 1.5 N its standard error is 0.29, over 100 % of
#: the margin 1 - r_ba).
PULL = np.array([0, 1.5, 3, 4.5, 6, 7.5, 9, 8.5, 8, 7.5, 7, 6.5, 6, 4.5, 3, 1.5, 0],
                dtype=float)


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
    assert np.linalg.norm(tip[3] - tip[13]) > 20 * NOISE  # 4.5 N up vs 4.5 N down
    data = cr_jax.Measurements(tensions, np.zeros(PULL.size), noisy, (1, 2, 3),
                               ("SYNTHETIC: solve_statics_history of a loading/unloading loop",))
    start = cr_jax.paper_robot(n_disks=3, **START)
    fit = cr_jax.fit_parameters(start, data, ("mu", "presliding_length", "stick_fraction"),
                                options=cr_jax.FitOptions(history=True, noise_std=NOISE))
    assert fit.success, fit.message
    # Measured: mu 0.2008 ± 0.0022, delta 0.196 ± 0.0075 mm, r_ba 0.79 ± 0.08 (95 %: 0.56-0.90).
    for k, leaf in enumerate(TRUE):
        assert fit.ci_low[k] <= TRUE[leaf] <= fit.ci_high[k], (fit.names[k], fit.values[k])
        # determined by the loop, not by the start
        assert not fit.ci_low[k] <= START[leaf] <= fit.ci_high[k], (fit.names[k], fit.values[k])
    assert fit.std[1] < 0.2 * TRUE["presliding_length"]
    assert fit.std[2] < 0.5 * (1.0 - TRUE["stick_fraction"])  # the margin 1 - r_ba
    assert 0.5 * NOISE < fit.sigma < 2.0 * NOISE
    # Without the history (each row at the bound of its tension's direction) the model cannot
    # explain the same data to their noise (measured 6.4x): after the reversal the contacts
    # stick, which is not a bound state.
    direction = np.sign(np.diff(PULL, prepend=PULL[0]))
    bounds = cr_jax.Measurements(tensions, np.where(direction < 0, 1.0, -1.0), noisy,
                                 (1, 2, 3))
    with pytest.warns(UserWarning, match="does not explain the data"):  # and says so
        memoryless = cr_jax.fit_parameters(start, bounds, ("mu",),
                                           options=cr_jax.FitOptions(noise_std=NOISE))
    assert memoryless.sigma > 2.0 * NOISE


def test_history_derivatives_are_implicit_and_exact(loop):
    """d tip / d (mu, delta, r_ba) through the history (implicit, row by row) against central
    differences of the solve, for the three leaves the fit takes."""
    _, tensions, _, _ = loop

    def tip(values):
        r = cr_jax.paper_robot(n_disks=3, **dict(zip(TRUE, values)))
        return cr_jax.solve_statics_history(r, tensions, initial_friction="none").tip_position

    values = np.array(list(TRUE.values()))
    d_tip = np.asarray(jax.jit(jax.jacfwd(tip))(values))
    for k, leaf in enumerate(TRUE):
        h = 1e-6 * values[k]
        step = h * np.eye(values.size)[k]
        fd = (np.asarray(tip(values + step)) - np.asarray(tip(values - step))) / (2 * h)
        # per unit mu, m and 1: friction, presliding and stick move the unloading rows
        assert np.max(np.abs(fd)) > {"friction_coefficient": 1e-3, "presliding_length": 1.0,
                                     "stick_fraction": 1e-5}[leaf], leaf
        np.testing.assert_allclose(d_tip[..., k], fd, rtol=0, atol=1e-5 * np.max(np.abs(fd)),
                                   err_msg=leaf)
