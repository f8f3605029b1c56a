"""Identification from motion-capture-like data (`fit_parameters` with displacement inputs,
registration, missing markers and robust losses) on the SYNTHETIC example
examples/mocap_measurements.csv (scripts/make_mocap_example.py): recovery of the true
parameters and camera transform within the reported 95 % intervals, the outliers flagged and
downweighted by the robust loss (not by l2), missing markers left out exactly, registration
against the plain offset, the CSV columns and the one-line errors.

Compile budget: every fit runs on the nominal 8-disk robot with 16-row chunks, so all of them
share one compiled displacement derivative kernel.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import pathlib

import numpy as np
import pytest

import cr_jax as cr
from cr_jax.cli import main as cli_main

EXAMPLES = pathlib.Path(__file__).parents[1] / "examples"
TRUTH = json.loads((EXAMPLES / "mocap_truth.json").read_text())
ROBOT = cr.paper_robot(**TRUTH["nominal_parameters"])
CSV = EXAMPLES / "mocap_measurements.csv"
PRETENSION = TRUTH["pretension_N"]
OPTIONS = cr.FitOptions(noise_std=TRUTH["noise_std_m"], tension_noise=TRUTH["tension_noise_N"],
                        allow_missing=True)
PARAMS = ("E", "mu", "tendon_stiffness", "registration")
OUTLIERS = {(o["sample"], o["disk"]) for o in TRUTH["outliers"]}


@functools.cache
def data():
    return cr.read_measurements(CSV, ROBOT, allow_missing=True, measurement_frame=True)


def mocap_fit(d, params, *, robot=ROBOT, pretension=PRETENSION, **changes) -> cr.FitResult:
    """`fit_parameters` with the example's noise model and pre-tension; `changes` replace
    fields of `OPTIONS`."""
    options = dataclasses.replace(OPTIONS, **changes)
    return cr.fit_parameters(robot, d, params, options=options, pretension=pretension)


@functools.cache
def robust_fit():
    return mocap_fit(data(), PARAMS, loss="huber", loss_scale=5e-4)


@functools.cache
def l2_fit():
    # Under l2 the two outliers (4-6 mm) inflate the noise estimate: the fit says so.
    with pytest.warns(UserWarning, match="model does not explain the data"):
        return mocap_fit(data(), PARAMS)


def base_frame_data(shift=(0.0, 0.0, 0.0)) -> cr.Measurements:
    """The example in the base frame (the true transform undone), outliers masked out, plus a
    pure translation `shift` (m)."""
    d = data()
    r, t = np.asarray(TRUTH["rotation_matrix"]), np.asarray(TRUTH["translation_m"])
    present = d.present_mask.copy()
    for k, disk in OUTLIERS:
        present[k, d.disks.index(disk)] = False
    base = (d.positions - t) @ r + np.asarray(shift)
    return cr.Measurements(d.tensions, d.friction, np.where(present[..., None], base, np.nan),
                           d.disks, d.comments, d.displacements, present)


def test_example_is_synthetic_with_both_inputs_and_blanks():
    d = data()
    assert TRUTH["synthetic"] is True and any("SYNTHETIC" in c for c in d.comments)
    assert d.tensions.shape == d.displacements.shape == (16, 3) and d.disks == (2, 4, 6, 8)
    np.testing.assert_allclose(d.displacements[3], [4.5e-3, 0.0, 0.0])  # D columns in mm
    missing = {(m["sample"], m["disk"]) for m in TRUTH["missing"]}
    assert {(int(k), d.disks[j]) for k, j in np.argwhere(~d.present_mask)} == missing
    assert np.all(np.isnan(d.positions[~d.present_mask]))


def test_robust_fit_recovers_parameters_and_transform_within_95_percent():
    fit = robust_fit()
    assert fit.success, fit.message
    assert fit.model == "displacement" and fit.loss == "huber"
    true = {"E": TRUTH["true_parameters"]["youngs_modulus"],
            "mu": TRUTH["true_parameters"]["friction_coefficient"],
            "tendon_stiffness": TRUTH["true_parameters"]["tendon_stiffness"]}
    true |= {f"rotation_{a}": v for a, v in zip("xyz", TRUTH["rotation_vector_rad"])}
    true |= {f"translation_{a}": v for a, v in zip("xyz", TRUTH["translation_m"])}
    for k, name in enumerate(fit.names):
        assert fit.ci_low[k] <= true[name] <= fit.ci_high[k], (name, fit.table())
    # The fit moved from the nominal start toward the truth.
    for k, name in enumerate(("E", "mu", "tendon_stiffness")):
        assert abs(fit.values[k] - true[name]) < 0.5 * abs(fit.initial[k] - true[name])
    # The transform fields agree with the table and with each other.
    np.testing.assert_allclose(fit.rotation_vector, fit.values[3:6], rtol=1e-12)
    np.testing.assert_allclose(fit.translation, fit.values[6:], rtol=1e-12)
    np.testing.assert_allclose(fit.rotation @ fit.rotation.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(fit.rotation_vector_std, fit.std[3:6])
    # The covariance of the reported values: every value grows with its unknown (a stiffness
    # fitted through its compliance too), so its signs are the correlations'.
    np.testing.assert_allclose(fit.covariance, fit.correlation * np.outer(fit.std, fit.std),
                               rtol=1e-9, atol=0)
    angle = math.degrees(np.linalg.norm(fit.rotation_vector))
    assert abs(angle - 4.0) < 0.3
    # Residuals are in the camera frame: predicted - residual = measured where present.
    present = fit.present
    np.testing.assert_allclose((fit.predicted - fit.residuals)[present],
                               data().positions[present], atol=1e-12)
    assert np.all(fit.residuals[~present] == 0.0)
    # The measured tensions are data: their residuals are at the stated 0.05 N noise.
    assert fit.tension_residuals.shape == (16, 3)
    assert 0.7 < np.std(fit.tension_residuals) / TRUTH["tension_noise_N"] < 1.3
    out = json.loads(json.dumps(fit.to_dict(), allow_nan=False))
    assert out["registration"]["translation_m"] == pytest.approx(list(fit.translation))
    assert {(f["sample"], f["disk"]) for f in out["robust"]["flagged"]} == OUTLIERS


def test_robust_loss_downweights_and_flags_the_outliers_l2_does_not():
    robust, l2 = robust_fit(), l2_fit()
    assert set(robust.flagged) == OUTLIERS
    disks = robust.present.shape[1]
    weights = {(k, data().disks[j]): robust.weights[k, j] for k in range(16)
               for j in range(disks) if robust.present[k, j]}
    assert all(weights[o] < 0.2 for o in OUTLIERS)
    assert min(w for key, w in weights.items() if key not in OUTLIERS) > 0.9
    assert l2.flagged == () and np.all(l2.weights[l2.present] == 1.0)
    # The outliers inflate the l2 noise estimate (about 5 x the 0.1 mm noise); the robust fit's
    # interval for E is narrower and its rotation closer to the truth.
    assert l2.sigma > 2.5 * robust.sigma
    assert robust.std[0] < 0.5 * l2.std[0]


def test_missing_markers_are_left_out_exactly():
    d = base_frame_data()
    params = ("E", "tendon_stiffness")
    first = mocap_fit(d, params)
    # The same with garbage where markers are missing: it must not matter.
    junk = cr.Measurements(d.tensions, d.friction, np.where(d.present_mask[..., None],
                                                            d.positions, 7.0),
                           d.disks, d.comments, d.displacements, d.present)
    again = mocap_fit(junk, params)
    np.testing.assert_array_equal(again.values, first.values)
    np.testing.assert_array_equal(again.std, first.std)
    # A disk missing in every row is the same as not measuring that disk at all.
    present = d.present_mask.copy()
    present[:, 1] = False
    blank = cr.Measurements(d.tensions, d.friction, d.positions, d.disks, d.comments,
                            d.displacements, present)
    keep = [0, 2, 3]
    dropped = cr.Measurements(d.tensions, d.friction, d.positions[:, keep], (2, 6, 8),
                              d.comments, d.displacements, d.present_mask[:, keep])
    a = mocap_fit(blank, params)
    b = mocap_fit(dropped, params)
    np.testing.assert_allclose(a.values, b.values, rtol=1e-12)
    np.testing.assert_allclose(a.std, b.std, rtol=1e-9)
    assert a.sigma == pytest.approx(b.sigma, rel=1e-9)
    # Without the flag, missing markers are refused.
    with pytest.raises(ValueError, match="allow_missing=True"):
        cr.fit_parameters(ROBOT, d, params, pretension=0.5)


def test_registration_of_a_pure_translation_reproduces_the_offset_fit():
    shift = (0.03, -0.01, 0.02)
    d = base_frame_data(shift)
    params = ("E", "mu", "tendon_stiffness")
    offset = mocap_fit(d, (*params, "offset"))
    reg = mocap_fit(d, (*params, "registration"))
    assert offset.success and reg.success
    np.testing.assert_allclose(offset.offset, shift, atol=3 * max(offset.std[3:]))
    np.testing.assert_array_equal(offset.rotation, np.eye(3))
    np.testing.assert_array_equal(offset.translation, offset.offset)
    # On noisy data the rotation is zero within its errors, and the rest agrees with the offset
    # fit within the registration's (wider: 3 more unknowns) errors. Observed: E 1.4 offset-fit
    # standard errors apart, 0.8 of the registration's (rotation_x, 2 sigma from 0, trades
    # with the sag along x0).
    assert np.all(np.abs(reg.rotation_vector) < 3 * reg.rotation_vector_std)
    assert np.all(np.abs(reg.values[:3] - offset.values[:3]) < 2 * reg.std[:3])
    assert np.all(np.abs(reg.translation - offset.offset) < 3 * reg.translation_std)
    # Exactly: on the offset fit's own predictions (noise-free positions and tensions, a pure
    # translation of the model), the registration finds the identity rotation, the offset and
    # the same parameters.
    present = d.present_mask[..., None]
    clean = cr.Measurements(d.tensions + offset.tension_residuals, d.friction,
                            np.where(present, offset.predicted, np.nan),
                            d.disks, (), d.displacements, d.present)
    exact = mocap_fit(clean, (*params, "registration"))
    np.testing.assert_allclose(exact.values[:3], offset.values[:3], rtol=1e-7)
    np.testing.assert_allclose(exact.rotation_vector, 0.0, atol=1e-9)
    np.testing.assert_allclose(exact.translation, offset.offset, atol=1e-10)
    assert exact.rms < 1e-9


def write_csv(path, header, rows):
    path.write_text("\n".join([",".join(header)] + [",".join(map(str, r)) for r in rows]) + "\n")
    return path


HEADER = ["D1_mm", "D2_mm", "D3_mm", "T1_N", "T2_N", "T3_N", "tip_x_mm", "tip_y_mm",
          "tip_z_mm"]


def test_displacement_and_tension_columns(tmp_path):
    both = cr.read_measurements(write_csv(tmp_path / "b.csv", HEADER,
                                          [[1, 0, -0.5, 3, 0, 0, 10, 0, 230]]), ROBOT)
    np.testing.assert_allclose(both.displacements, [[1e-3, 0.0, -5e-4]])  # negative: paid out
    np.testing.assert_allclose(both.tensions, [[3.0, 0.0, 0.0]])
    cm = cr.read_measurements(write_csv(tmp_path / "cm.csv", ["D1_cm", "D2_cm", "D3_cm"]
                                        + HEADER[6:], [[0.1, 0, 0, 10, 0, 230]]), ROBOT)
    assert cm.tensions is None and cm.displacements[0, 0] == pytest.approx(1e-3)
    # Displacements only: the fit runs on the displacement model, no tension rows.
    d = data()
    only_d = cr.Measurements(None, d.friction, d.positions, d.disks, d.comments,
                             d.displacements, d.present)
    only = mocap_fit(only_d, ("E", "registration"), loss="huber", loss_scale=5e-4)
    assert only.tension_residuals is None and only.model == "displacement"
    assert set(only.flagged) == OUTLIERS
    # Round trip through write_measurements (blank cells for the missing markers).
    again = cr.read_measurements(cr.write_measurements(tmp_path / "w.csv", d), ROBOT,
                                 allow_missing=True, measurement_frame=True)
    np.testing.assert_array_equal(again.present_mask, d.present_mask)
    np.testing.assert_allclose(again.displacements, d.displacements, rtol=1e-9)


@pytest.mark.parametrize(("row", "flag", "match"), [
    ([1, 0, 0, 3, 0, 0, "", 0, 230], False, "line 2, column tip_x_mm: missing value"),
    ([1, 0, 0, 3, 0, 0, "", "", ""], True, "every marker is missing"),
    (["nan", 0, 0, 3, 0, 0, 10, 0, 230], True, "column D1_mm: missing or non-finite"),
    (["", 0, 0, 3, 0, 0, 10, 0, 230], True, "column D1_mm: missing value"),
    ([1, 0, 0, -3, 0, 0, 10, 0, 230], True, "negative tension"),
])
def test_bad_rows_raise_one_line_errors(tmp_path, row, flag, match):
    path = write_csv(tmp_path / "bad.csv", HEADER, [row])
    with pytest.raises(ValueError, match=match) as err:
        cr.read_measurements(path, ROBOT, allow_missing=flag)
    assert "\n" not in str(err.value)


def test_bad_fit_requests():
    d = data()
    for changes, match in [
        (dict(loss="tukey"), "loss must be one of"),
        (dict(loss="huber"), "needs loss_scale"),
        (dict(loss="cauchy", loss_scale=-1e-3), "loss_scale must be a length > 0"),
        (dict(loss="huber", loss_scale=math.nan), "loss_scale must be a length > 0"),
        (dict(loss="huber", loss_scale="0.5"), "loss_scale must be a length > 0"),
        (dict(loss_scale=1e-3), "not l2"),
        (dict(tension_noise=0.0), "tension_noise"),
        (dict(tension_noise=None), "tension_noise"),
        (dict(history=True), "history=True\\) fits a tension sequence"),
    ]:
        with pytest.raises(ValueError, match=match) as err:
            mocap_fit(d, ("E", "registration"), **changes)
        assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="only one of"):
        mocap_fit(d, ("E", "offset", "registration"))
    tension_only = cr.Measurements(d.tensions, d.friction, d.positions, d.disks,
                                   present=d.present)
    with pytest.raises(ValueError, match="need displacement inputs"):
        cr.fit_parameters(ROBOT, tension_only, ("tendon_stiffness",),
                          options=cr.FitOptions(allow_missing=True))
    with pytest.raises(ValueError, match="must be finite"):
        mocap_fit(d, ("tendon_stiffness",), robot=cr.paper_robot())
    with pytest.raises(ValueError, match="pretension must be > 0"):
        mocap_fit(d, ("pretension",), pretension=0.0)
    with pytest.raises(ValueError, match="options must be a FitOptions, got dict"):
        cr.fit_parameters(ROBOT, d, ("E",), options=dict(allow_missing=True))


def test_cli_fit_options_and_errors(tmp_path, capsys):
    robot_file = tmp_path / "robot.json"
    cr.save_robot(ROBOT, robot_file)
    base = ["fit", str(CSV), "--robot", str(robot_file), "--params", "E,registration",
            "--out", str(tmp_path / "f.json")]
    assert cli_main(base) == 2  # blank cells without --allow-missing
    assert "missing value" in capsys.readouterr().err
    assert cli_main(base + ["--allow-missing", "--loss", "huber"]) == 2
    assert "--loss-scale-mm" in capsys.readouterr().err
    assert cli_main(base + ["--allow-missing", "--loss-scale-mm", "0.5"]) == 2
    assert cli_main(base + ["--allow-missing", "--loss", "tukey"]) == 2  # argparse's choices
    assert "invalid choice" in capsys.readouterr().err
    code = cli_main(base + ["--allow-missing", "--loss", "huber", "--loss-scale-mm", "0.5",
                               "--pretension-n", "0.5", "--noise-mm", "0.1"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "row 5 disk 6" in out and "row 11 disk 8" in out and "5 missing markers" in out
    record = json.loads((tmp_path / "f.json").read_text())
    assert {(f["sample"], f["disk"]) for f in record["robust"]["flagged"]} == OUTLIERS
    assert len(record["registration"]["rotation_vector_rad"]) == 3
