"""Modal analysis (`modal_analysis`): eigenproblem properties, mode classification, and the first
frequency against the FFT of a simulated free response (the paper's Fig. 13 procedure)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import cr_jax


@pytest.fixture(scope="module")
def robot():
    return cr_jax.paper_robot(n_disks=3)


@pytest.fixture(scope="module")
def modes(robot):
    return cr_jax.modal_analysis(robot)


def test_modes_solve_the_eigenproblem(modes):
    m = np.asarray(modes.mass_matrix)
    k = np.asarray(modes.stiffness_matrix)
    n3 = m.shape[0]
    phi = np.asarray(modes.mode_shapes).reshape(n3, n3).T
    omega2 = (2 * np.pi * np.asarray(modes.frequencies)) ** 2
    np.testing.assert_allclose(phi.T @ m @ phi, np.eye(n3), atol=1e-9)
    resid = k @ phi - m @ phi * omega2[None, :]
    assert np.max(np.abs(resid)) < 1e-8 * np.max(np.abs(k @ phi))
    assert np.all(np.diff(np.asarray(modes.frequencies)) >= 0)
    np.testing.assert_allclose(np.asarray(modes.energy_fractions).sum(axis=1), 1.0)
    zeta = np.asarray(modes.damping_ratios)
    assert np.all((zeta > 0) & (zeta < 1))


def test_mode_classification(robot, modes):
    """About the gravity-sagged equilibrium the x0-z0 plane is a symmetry plane: in-plane modes
    are pure β (exactly N of them); the other 2N mix out-of-plane bending with twist and split
    by where their strain energy lives."""
    n = robot.n_disks
    kinds = modes.kinds
    assert kinds.count("in-plane bending") == n
    assert kinds.count("out-of-plane bending") == n
    assert kinds.count("torsion") == n
    frac = np.asarray(modes.energy_fractions)
    for i, kind in enumerate(kinds):
        if kind == "in-plane bending":
            assert frac[i, 0] > 1 - 1e-9  # decoupled by symmetry
    # The two lowest modes are the first bending pair (vertical and horizontal swing).
    assert set(kinds[:2]) == {"in-plane bending", "out-of-plane bending"}
    assert len(modes.of_kind("torsion")) == n


def test_first_frequency_matches_fft_of_free_response(robot, modes):
    """Release from the paper's nearly straight start without friction or damping: the FFT peak
    of disk 1's vertical (x0) displacement sits at the first in-plane frequency."""
    # Same options, sample count and solver as test_dynamics' conservative runs (one compile).
    ts = np.linspace(0.0, 2.0, 401)
    res = cr_jax.simulate(
        robot,
        [0.0, 0.0, 0.0],
        ts,
        initial="straight",
        model=cr_jax.ModelOptions(friction="none", damping=False),
        integrator=cr_jax.Integrator(rtol=1e-9, solver="dopri8"),
    )
    assert res.success
    x = np.asarray(res.disk_positions[:, 0, 0])
    x = (x - x.mean()) * np.hanning(x.size)
    nfft = 1 << 16  # zero padding: interpolates the spectrum between the 0.5 Hz bins
    spec = np.abs(np.fft.rfft(x, nfft))
    freqs = np.fft.rfftfreq(nfft, d=ts[1] - ts[0])
    peak = freqs[np.argmax(spec)]
    f1 = float(modes.of_kind("in-plane bending")[0])
    # The release is a finite (gravity-sag sized, ~0.05 rad) motion, so the linear frequency
    # holds to well under 1 %; the windowed, padded peak is located to ~0.05 Hz.
    assert abs(peak - f1) < 0.01 * f1


def test_paper_robot_first_mode_between_paper_fft_bins():
    """Paper Fig. 13: FFT peaks at 3.6621 and 4.5776 Hz are adjacent bins (0.9155 Hz) of a
    2^15-point FFT at 30 kHz; the linear first mode must fall between them."""
    modes = cr_jax.modal_analysis(cr_jax.paper_robot())
    f1 = float(modes.of_kind("in-plane bending")[0])
    assert 3.6621 < f1 < 4.5776


def test_solver_settings_reach_the_equilibrium_solve(robot, modes):
    same = cr_jax.modal_analysis(robot, solver=cr_jax.StaticsSolver())
    np.testing.assert_array_equal(np.asarray(same.frequencies), np.asarray(modes.frequencies))
    with pytest.raises(cr_jax.NonConvergenceError, match="1 steps"):
        cr_jax.modal_analysis(robot, solver=cr_jax.StaticsSolver(max_steps=1))


def test_bad_input(robot):
    with pytest.raises(ValueError, match="shape"):
        cr_jax.modal_analysis(robot, q=jnp.zeros((2, 3)))
    with pytest.raises(ValueError):
        cr_jax.modal_analysis(robot, [1.0, -1.0, 0.0])
    with pytest.raises(ValueError, match="kind"):
        cr_jax.modal_analysis(robot).of_kind("wobble")
