"""Identification from a recording (`fit_recording`): a synthetic recording made with the imported
OpenCR robot and known parameters is fitted back inside its intervals, a quick fit on real train
rows beats the unfitted model on rows it did not see, the Jacobian agrees with finite
differences, and the friction state is a play operator (sticks inside its band).

The robot is the FTDCR v4 config imported with 4 links per segment (N = 12) instead of 10, so the
compiled programs stay small; every test shares them (same robot, same parameter blocks)."""

from __future__ import annotations

import json
import warnings

import jax.numpy as jnp
import numpy as np
import pytest

import cr_jax as cr
from cr_jax.model import (
    friction_states,
    recording_blocks,
    recording_jacobian,
    recording_markers,
    recording_values,
)

DATA = cr.opencr_example_dir()
PARAMS = cr.DEFAULT_RECORDING_PARAMETERS
pytestmark = pytest.mark.optimised  # long fits and simulations (conftest.py)


@pytest.fixture(scope="module")
def setup():
    cfg = json.loads((DATA / "ftdcr_v4_sysid.json").read_text())
    cfg["links_per_segment"] = {"1": 4, "2": 4, "3": 4}
    imported = cr.read_opencr_config(cfg)
    session = cr.read_opencr_session(DATA)
    model = cr.RecordingModel(
        imported.robot,
        imported.cable_segment,
        imported.segment_disks,
        imported.pretension,
        0.008,
        "none",
    )
    train = np.flatnonzero(session.train)
    return model, session, train


def test_synthetic_recording_is_fitted_back_inside_its_intervals(setup):
    model, session, train = setup
    rows = train[::27]  # 60 rows over every pattern of the train file
    chosen = tuple(recording_blocks(model, list(PARAMS)))
    rng = np.random.default_rng(0)
    p = sum(len(b.labels) for b in chosen)
    truth = np.concatenate(
        [
            [0.3, -0.2],
            [0.2, -0.1, 0.3],
            [0.4, 0.3, -0.5],
            rng.normal(0, 0.3, 6),
            rng.normal(0, 0.03, 9),
            [0.02, -0.03, 1.5, -2.0, 0.7],
            [2.0],
            [3.0, -2.0, 1.0],
        ]
    )
    assert truth.size == p
    t0 = np.array([0.001, -0.002, 0.0])
    markers, _, ok = recording_markers(
        model, chosen, truth, t0, session.keypoints.displacements, rows
    )
    assert ok.all()
    noise = 1e-4
    synthetic = session.keypoints._replace(tip=session.keypoints.tip.copy())
    synthetic.tip[rows] = markers + rng.normal(0, noise, markers.shape)
    fit = cr.fit_recording(
        model, synthetic, rows, PARAMS, options=cr.FitOptions(tol=1e-6, max_steps=30)
    )
    assert fit.success, fit.message
    assert fit.sigma == pytest.approx(noise, rel=0.2)
    true_values = recording_values(model, list(chosen), truth, t0)
    error = np.abs(fit.values - true_values)
    assert np.all(error <= 3.5 * fit.std), dict(zip(fit.labels, error / fit.std))
    inside = (fit.ci_low <= true_values) & (true_values <= fit.ci_high)
    assert inside.mean() >= 0.8, dict(zip(fit.labels, inside))


def test_quick_fit_on_real_rows_beats_the_unfitted_model_on_unseen_rows(setup):
    model, session, train = setup
    fitted, unseen = train[::40], train[20::40]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        fit = cr.fit_recording(
            model, session.keypoints, fitted, PARAMS, options=cr.FitOptions(tol=1e-3, max_steps=8)
        )
    after = cr.prediction_summary(fit, session.keypoints, unseen)
    fit.unknowns = np.zeros_like(fit.unknowns)
    before = cr.prediction_summary(fit, session.keypoints, unseen)
    assert after["failed_rows"] == 0 and before["failed_rows"] == 0
    assert after["rmse_mm"] < 0.75 * before["rmse_mm"], (after["rmse_mm"], before["rmse_mm"])


def test_marker_jacobian_matches_central_differences(setup):
    model, session, train = setup
    chosen = tuple(recording_blocks(model, list(PARAMS)))
    p = sum(len(b.labels) for b in chosen)
    rows = train[[100, 700, 1300]]
    u = np.linspace(-0.2, 0.2, p)
    args = (model, chosen)
    hist = session.keypoints.displacements
    _, x, ok = recording_markers(*args, u, np.zeros(3), hist, rows)
    assert ok.all()
    jac = recording_jacobian(*args, u, np.zeros(3), hist, rows, x)
    h = 1e-5  # the solves resolve tensions to ~1e-8 relative: a smaller step sees that noise
    for k in (0, 3, 7, p - 3, p - 1):
        e = np.zeros(p)
        e[k] = h
        plus = recording_markers(*args, u + e, np.zeros(3), hist, rows)[0]
        minus = recording_markers(*args, u - e, np.zeros(3), hist, rows)[0]
        np.testing.assert_allclose(jac[..., k], (plus - minus) / (2 * h), rtol=1e-4, atol=1e-9)


def test_friction_state_is_a_play_operator():
    delta = 1e-3
    pull = np.concatenate(
        [
            np.linspace(0, 3e-3, 31),
            np.linspace(3e-3, 2.5e-3, 6),
            np.full(5, 2.5e-3),
            np.linspace(2.5e-3, 0, 26),
        ]
    )
    s = np.asarray(friction_states("history", jnp.asarray(pull[:, None]), delta))[:, 0]
    assert np.all(np.abs(s) <= 1.0)
    assert s[30] == -1.0  # pulled in by 3 delta: sliding at the loading bound
    # Paid out by half a delta: inside the band, s moved by exactly 0.5; held: it sticks.
    np.testing.assert_allclose(s[36], -0.5, atol=1e-12)
    np.testing.assert_array_equal(s[37:42], s[36])
    assert s[-1] == 1.0  # paid out by 2.5 delta more: the unloading bound
    memoryless = np.asarray(friction_states("memoryless", jnp.asarray(pull[:, None]), delta))[:, 0]
    assert np.all(memoryless[37:42] == 0.0)  # forgets the direction when the motor stops
