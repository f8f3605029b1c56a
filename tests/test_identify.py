"""Identification (`fit_parameters`): the measurement CSV format and its error messages, recovery
of known parameters from the shipped SYNTHETIC example within the reported confidence
intervals, the exact standard error of a linear parameter, behaviour under model mismatch
(tilted gravity, a different friction law), implausible residuals and the Adam variant.

Compile budget: the paper robot and the example files (20 samples, 8 disks), so every fit runs
on the one compiled derivative kernel (also used by the derivative tests and the CLI).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import pathlib
import warnings

import numpy as np
import pytest

import cr_jax

ROBOT = cr_jax.paper_robot()
EXAMPLES = pathlib.Path(__file__).parents[1] / "examples"
TRUTH = json.loads((EXAMPLES / "example_truth.json").read_text())
NOISE = TRUTH["noise_std_m"]
TRUE = {"E": TRUTH["true_parameters"]["youngs_modulus"],
        "G": TRUTH["true_parameters"]["shear_modulus"],
        "mu": TRUTH["true_parameters"]["friction_coefficient"]}


@functools.cache
def example():
    return cr_jax.read_measurements(EXAMPLES / "example_measurements.csv", ROBOT)


@functools.cache
def example_fit():
    return cr_jax.fit_parameters(ROBOT, example(), ("E", "G", "mu"),
                                 options=cr_jax.FitOptions(noise_std=NOISE))


def write(path, header, rows, comments=()):
    lines = [f"# {c}" for c in comments] + [",".join(header)]
    lines += [",".join(str(x) for x in row) for row in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_example_file_is_labelled_synthetic_and_parses():
    data = example()
    assert data.positions.shape == (20, 8, 3) and data.tensions.shape == (20, 3)
    assert data.disks == tuple(range(1, 9))
    assert any("SYNTHETIC" in c for c in data.comments)
    assert TRUTH["synthetic"] is True
    assert set(data.friction_labels) == {"loading", "unloading", "none"}


def test_fit_recovers_the_true_parameters_within_the_confidence_intervals():
    fit = example_fit()
    assert fit.success, fit.message
    assert fit.names == ("E", "G", "mu")
    for k, name in enumerate(fit.names):
        assert fit.ci_low[k] <= TRUE[name] <= fit.ci_high[k], (name, fit.table())
        # And the fit moved from the nominal start (E 2.1e11, G 8e10, mu 0.15) to the truth.
        assert abs(fit.values[k] - TRUE[name]) < 0.1 * abs(fit.initial[k] - TRUE[name])
    # The noise estimate sigma is a chi-square statistic with 480 - 3 degrees of freedom: its
    # relative standard deviation is 1/sqrt(2 x 477) = 3.2 %; 15 % is a ~5 sigma band.
    assert abs(fit.sigma / NOISE - 1.0) < 0.15
    # LM converges quadratically here (zero-residual-like problem): a handful of steps.
    assert fit.num_steps <= 15
    assert fit.residuals.shape == (20, 8, 3) and fit.sample_rms.shape == (20,)
    np.testing.assert_allclose(fit.predicted - fit.residuals, example().positions, atol=1e-15)
    # The fitted robot carries the fitted values.
    np.testing.assert_allclose(np.asarray(fit.robot.youngs_modulus), fit.values[0], rtol=1e-12)
    np.testing.assert_allclose(float(fit.robot.friction_coefficient), fit.values[2], rtol=1e-12)
    # The correlation matrix is a correlation matrix.
    c = np.asarray(fit.correlation)
    np.testing.assert_allclose(np.diag(c), 1.0)
    assert np.all(np.abs(c) <= 1.0 + 1e-12) and np.all(np.linalg.eigvalsh(c) > 0)
    # The JSON summary is strict JSON with every parameter.
    out = json.loads(json.dumps(fit.to_dict(), allow_nan=False))
    assert set(out["parameters"]) == {"E", "G", "mu"} and len(out["sample_rms_m"]) == 20


def test_per_subsegment_stiffness_and_other_parameters():
    data = example()
    # Eight Young's moduli (one per subsegment) and mu: every E_i is 1.9e11 in the data. Checked
    # at 3 standard errors (99.7 % each, so ~2 % for all 8 together; 95 % would fail one of
    # eight a third of the time by chance).
    fit = cr_jax.fit_parameters(ROBOT, data, ("E_segments", "mu"))
    assert fit.names == tuple(f"E{i}" for i in range(1, 9)) + ("mu",)
    assert np.all(np.abs(fit.values[:8] - TRUE["E"]) <= 3 * fit.std[:8]), fit.table()
    np.testing.assert_allclose(np.asarray(fit.robot.youngs_modulus), fit.values[:8], rtol=1e-12)
    # The tip sees the proximal segments through longer lever arms: they are better determined.
    assert fit.std[0] < fit.std[7]
    # E*Jxx in N m^2, the disk mass and the hole radius (nominal in the data). E and the hole
    # radius enter the bending almost only as T r_h / (E Jxx), so r_h is fitted with E known.
    fit = cr_jax.fit_parameters(ROBOT, data, ("EJ", "G", "mu", "mass"))
    jxx = float(ROBOT.area_moment[0])
    assert fit.units[0] == "N m^2"
    assert fit.ci_low[0] <= TRUE["E"] * jxx <= fit.ci_high[0]
    assert fit.ci_low[3] <= float(ROBOT.disk_mass[0]) <= fit.ci_high[3]
    known_e = cr_jax.paper_robot(youngs_modulus=TRUE["E"])
    fit = cr_jax.fit_parameters(known_e, data, ("hole_radius", "G", "mu"))
    assert fit.ci_low[0] <= float(ROBOT.hole_radius[0]) <= fit.ci_high[0]


def test_standard_error_of_a_linear_parameter_is_exact():
    # Fitting only the base offset is linear least squares with identity Jacobian columns: the
    # estimate is the mean residual and its standard error sigma / sqrt(S D) exactly.
    data = example()
    fit = cr_jax.fit_parameters(ROBOT, data, ("offset",))
    count = data.positions.shape[0] * data.positions.shape[1]
    np.testing.assert_allclose(fit.std, fit.sigma / math.sqrt(count), rtol=1e-9)
    # Zero mean of the residuals in each axis (normal equations of a pure offset), up to where LM
    # stops: a predicted decrease <= 1e-10 of the cost puts the estimate within
    # 1e-5 sqrt(M - P) = 2e-4 standard errors of the optimum; 1e-3 leaves a 5x margin.
    assert np.all(np.abs(np.mean(fit.residuals, axis=(0, 1))) <= 1e-3 * fit.std)
    assert np.asarray(fit.correlation).shape == (3, 3)


def test_base_frame_offset_is_recovered_and_a_wrong_frame_warns(tmp_path):
    data = example()
    shift = np.array([0.03, -0.01, 0.005])  # m: a tracker frame 30 mm off the robot base
    moved = cr_jax.Measurements(data.tensions, data.friction, data.positions + shift, data.disks)
    with pytest.warns(UserWarning, match="implausible RMS residual"):
        cr_jax.fit_parameters(ROBOT, moved, ("E", "mu"))
    fit = cr_jax.fit_parameters(ROBOT, moved, ("E", "G", "mu", "offset"))
    assert fit.names[-3:] == ("offset_x", "offset_y", "offset_z")
    for k in range(3):
        assert fit.ci_low[3 + k] <= shift[k] <= fit.ci_high[3 + k]
    assert fit.ci_low[0] <= TRUE["E"] <= fit.ci_high[0]
    np.testing.assert_allclose(fit.offset, fit.values[3:], rtol=0, atol=0)


def test_model_mismatch_tilted_gravity_is_flagged():
    data = cr_jax.read_measurements(EXAMPLES / "mismatch_gravity.csv", ROBOT)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = cr_jax.fit_parameters(ROBOT, data, ("E", "G", "mu"),
                                    options=cr_jax.FitOptions(noise_std=NOISE))
    # Gravity turned by 20 deg about the robot axis sags the robot toward -y0 by ~sin 20 of its
    # ~22 mm droop: millimetres the nominal model cannot explain, far above the 0.1 mm noise.
    assert fit.sigma > 10 * NOISE
    assert any("model mismatch" in str(w.message) for w in caught)
    # The fit absorbs part of it in the torsion stiffness G (observed: 1.8e11 Pa, 2.5 x the
    # truth, with an interval that excludes it): a biased value, not just a wide interval.
    g = fit.names.index("G")
    assert fit.values[g] > 1.5 * TRUE["G"] and not fit.ci_low[g] <= TRUE["G"] <= fit.ci_high[g]


def test_model_mismatch_friction_law_drives_mu_to_zero():
    # Data made with constant cable tension (the paper's first friction iterate) contain no
    # friction loss at all: the exact friction model can only match them with mu -> 0, and the
    # fit says that mu is not determined; the stiffnesses are still recovered.
    data = cr_jax.read_measurements(EXAMPLES / "mismatch_friction.csv", ROBOT)
    with pytest.warns(UserWarning, match=r"\['mu'\] not determined"):
        fit = cr_jax.fit_parameters(ROBOT, data, ("E", "G", "mu"))
    mu = fit.values[2]
    assert mu < 1e-3 * TRUE["mu"]
    assert fit.ci_low[2] <= 1e-6 and fit.ci_high[2] > 10 * mu
    assert abs(fit.sigma / NOISE - 1.0) < 0.15  # the frictionless model explains the data
    for k, name in enumerate(("E", "G")):
        assert fit.ci_low[k] <= TRUE[name] <= fit.ci_high[k]
    # Fitting with the same friction law as the data (friction_iterations=1) makes mu irrelevant
    # (constant tension does not depend on it); that choice belongs to the user.


def test_shapes_that_do_not_fit_the_tensions_end_as_a_failed_fit():
    # The example shapes with every tension set to 0: only a straight robot (E -> infinity) comes
    # near them. The LM steps once overflowed math.exp (an OverflowError traceback from
    # `cr-jax fit`); now E stops at its bound and the fit says it did not converge.
    data = example().subset(slice(0, 8))
    zero = cr_jax.Measurements(np.zeros_like(data.tensions), data.friction, data.positions,
                               data.disks)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = cr_jax.fit_parameters(ROBOT, zero, ("E", "G"))
    assert not fit.success and "bound" in fit.message and "'E'" in fit.message
    assert fit.result == cr_jax.RESULTS.bound_reached
    assert np.all(np.isfinite(fit.values)) and np.isfinite(fit.rms)
    assert fit.values[0] == pytest.approx(float(ROBOT.youngs_modulus[0]) * math.exp(50.0))
    assert any("implausible RMS" in str(w.message) for w in caught)
    json.dumps(fit.to_dict())  # a result can still be written


def test_adam_reduces_the_cost_but_lm_is_far_faster():
    data = example().subset(slice(0, 10))
    adam = cr_jax.fit_parameters(ROBOT, data, ("E", "mu"), options=cr_jax.FitOptions(
        method="adam", max_steps=15, learning_rate=0.05))
    lm = cr_jax.fit_parameters(ROBOT, data, ("E", "mu"), options=cr_jax.FitOptions(method="lm"))
    assert adam.method == "adam" and len(adam.cost_history) == adam.num_steps
    assert adam.cost_history[-1] < 0.2 * adam.cost_history[0]
    # LM reaches the noise floor in a few steps; after 15 steps Adam's best cost is still more
    # than 10x above it (observed: 26x; Adam oscillates at this learning rate).
    assert lm.num_steps <= 10
    assert lm.cost_history[-1] < 0.1 * min(adam.cost_history)


# -- the CSV format and bad data ------------------------------------------------------------------
GOOD_HEADER = ["T1_N", "T2_N", "T3_N", "friction", "tip_x_m", "tip_y_m", "tip_z_m"]
GOOD_ROW = [2.0, 0.0, 0.0, "loading", 0.01, 0.0, 0.23]


def test_solver_settings_reach_the_derivative_kernel():
    """`solver=` sets the statics solves of the fit (`FitOptions.max_steps` is the LM's)."""
    data = example()
    one = cr_jax.FitOptions(max_steps=1)
    one_step = cr_jax.fit_parameters(ROBOT, data, ("E", "mu"), options=one)
    explicit = cr_jax.fit_parameters(ROBOT, data, ("E", "mu"), options=one,
                                     solver=cr_jax.StaticsSolver())
    np.testing.assert_array_equal(explicit.values, one_step.values)
    with pytest.raises(ValueError, match="statics solve fails at the starting parameters"):
        cr_jax.fit_parameters(ROBOT, data, ("E", "mu"), solver=cr_jax.StaticsSolver(max_steps=1))


def test_units_in_column_names_are_converted(tmp_path):
    mm = write(tmp_path / "mm.csv", ["T1_N", "T2_N", "T3_N", "tip_x_mm", "tip_y_mm", "tip_z_mm",
                                     "sample"], [[2, 0, 0, 10.0, 0.0, 230.0, "a"]])
    data = cr_jax.read_measurements(mm, ROBOT)
    np.testing.assert_allclose(data.positions, [[[0.01, 0.0, 0.23]]])
    assert data.disks == (8,) and data.friction_labels == ["loading"]  # default friction
    cm = write(tmp_path / "cm.csv", ["T1_N", "T2_N", "T3_N", "disk3_x_cm", "disk3_y_cm",
                                     "disk3_z_cm"], [[2, 0, 0, 1.0, 0.0, 9.0]])
    data = cr_jax.read_measurements(cm, ROBOT, default_friction="unloading")
    np.testing.assert_allclose(data.positions, [[[0.01, 0.0, 0.09]]])
    assert data.disks == (3,) and data.friction_labels == ["unloading"]


@pytest.mark.parametrize(
    ("header", "row", "match"),
    [
        (["T1_N", "T2_N", "friction", "tip_x_m", "tip_y_m", "tip_z_m"],
         [2, 0, "loading", 0.01, 0, 0.23], "3 cables"),
        (["T1_N", "T3_N", "tip_x_m", "tip_y_m", "tip_z_m"], [2, 0, 0.01, 0, 0.23],
         r"missing tension columns \['T2_N'\]"),
        (GOOD_HEADER[:4], GOOD_ROW[:4], "no position columns"),
        (GOOD_HEADER[:-1], GOOD_ROW[:-1], "lacks the z column"),
        (GOOD_HEADER, [2, 0, 0, "loading", "nan", 0, 0.23], "bad.csv: line 2, column tip_x_m"),
        (GOOD_HEADER, [2, 0, 0, "loading", "", 0, 0.23], "bad.csv: line 2, column tip_x_m"),
        (GOOD_HEADER, [2, 0, 0, "loading", "abc", 0, 0.23], "not a number"),
        (GOOD_HEADER, [2, 0, 0, "sticking", 0.01, 0, 0.23], "friction"),
        (GOOD_HEADER, [2, -1, 0, "loading", 0.01, 0, 0.23], "negative tension"),
        (GOOD_HEADER, [2, 0, 0, "loading", 10.0, 0.0, 230.0], "mm or cm"),
        (["T1_N", "T2_N", "T3_N", "tip_x_in", "tip_y_in", "tip_z_in"], [2, 0, 0, 1, 0, 9],
         "unknown length unit"),
        (["T1_lbf", "T2_N", "T3_N", "tip_x_m", "tip_y_m", "tip_z_m"], [2, 0, 0, 0.01, 0, 0.23],
         "newtons"),
        (["T1_N", "T2_N", "T3_N", "disk9_x_m", "disk9_y_m", "disk9_z_m"],
         [2, 0, 0, 0.01, 0, 0.23], "disks 1..8"),
        (GOOD_HEADER + ["disk8_x_m", "disk8_y_m", "disk8_z_m"], GOOD_ROW + [0.02, 0, 0.23],
         "disagree"),
        (GOOD_HEADER + ["tip_x_mm"], GOOD_ROW + [10.0], "repeats a coordinate"),
        (GOOD_HEADER + ["T1_N"], GOOD_ROW + [2.0], "duplicate columns"),
        (GOOD_HEADER, GOOD_ROW[:-1], "has 6 fields"),
    ],
)
def test_bad_measurement_files_raise_clear_errors(tmp_path, header, row, match):
    path = write(tmp_path / "bad.csv", header, [row])
    with pytest.raises(ValueError, match=match):
        cr_jax.read_measurements(path, ROBOT)


def test_missing_or_empty_files(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        cr_jax.read_measurements(tmp_path / "none.csv", ROBOT)
    (tmp_path / "e.csv").write_text("# only a comment\n\n")
    with pytest.raises(ValueError, match="no header"):
        cr_jax.read_measurements(tmp_path / "e.csv", ROBOT)
    with pytest.raises(ValueError, match="no data rows"):
        cr_jax.read_measurements(write(tmp_path / "h.csv", GOOD_HEADER, []), ROBOT)


def test_fit_rejects_bad_requests():
    data = example()
    with pytest.raises(ValueError, match="unknown parameters"):
        cr_jax.fit_parameters(ROBOT, data, ("E", "stiffness"))
    with pytest.raises(ValueError, match="only one of"):
        cr_jax.fit_parameters(ROBOT, data, ("E", "EJ"))
    with pytest.raises(ValueError, match="repeated"):
        cr_jax.fit_parameters(ROBOT, data, "mu,mu")
    with pytest.raises(ValueError, match="FitOptions: method must be 'lm' or 'adam'"):
        cr_jax.FitOptions(method="bfgs")
    with pytest.raises(ValueError, match="must be > 0"):
        cr_jax.fit_parameters(cr_jax.paper_robot(friction_coefficient=0.0), data, ("mu",))
    tip_only = cr_jax.Measurements(data.tensions[:1], data.friction[:1], data.positions[:1, -1:],
                                (8,))
    with pytest.raises(ValueError, match="3 measured coordinates cannot determine 8"):
        cr_jax.fit_parameters(ROBOT, tip_only, ("E_segments",))
    with pytest.raises(ValueError, match="FitOptions: noise_std"):
        cr_jax.FitOptions(noise_std=-1.0)
    with pytest.raises(ValueError, match="cables"):
        cr_jax.fit_parameters(cr_jax.paper_robot(hole_angle=[0.0, 2.0]), data, ("mu",))


def test_fit_options_defaults_and_one_line_errors():
    default = cr_jax.FitOptions()
    assert (default.method, default.max_steps, default.tol, default.loss) == ("lm", None, 1e-8,
                                                                              "l2")
    assert default.tension_noise == 0.05 and default.noise_std is None and not default.history
    # numpy scalars become Python numbers; a dataclasses.replace re-checks the fields.
    options = cr_jax.FitOptions(method="adam", max_steps=np.int64(7), loss="huber",
                                loss_scale=np.float32(0.5e-3), allow_missing=np.bool_(True))
    assert type(options.max_steps) is int and type(options.loss_scale) is float
    assert options.allow_missing is True
    with pytest.raises(ValueError, match="FitOptions: the huber loss needs loss_scale"):
        dataclasses.replace(options, loss_scale=None)
    for kwargs, match in [
        (dict(max_steps=0), "max_steps must be an integer >= 1 or None"),
        (dict(max_steps=2.5), "max_steps must be an integer >= 1 or None"),
        (dict(max_steps=True), "max_steps must be an integer >= 1 or None"),
        (dict(tol=-1.0), "tol must be a finite number >= 0"),
        (dict(learning_rate=0.0), "learning_rate must be a finite number > 0"),
        (dict(learning_rate=math.inf), "learning_rate must be a finite number > 0"),
        (dict(noise_std="0.1"), "noise_std"),
        (dict(tension_noise=-0.05), "tension_noise"),
        (dict(loss="l1"), "loss must be one of"),
        (dict(history=1), "history must be True or False"),
        (dict(verbose="yes"), "verbose must be True or False"),
    ]:
        with pytest.raises(ValueError, match=match) as err:
            cr_jax.FitOptions(**kwargs)
        assert str(err.value).startswith("FitOptions: ") and "\n" not in str(err.value)


def test_fit_result_reports_success_and_num_steps():
    fit = example_fit()
    summary = fit.to_dict()
    assert summary["success"] is fit.success is True
    assert summary["num_steps"] == fit.num_steps >= 1
    assert "converged" not in summary and "iterations" not in summary
    assert f"{fit.num_steps} steps" in fit.table()


def test_write_measurements_roundtrip(tmp_path):
    data = example()
    path = cr_jax.write_measurements(tmp_path / "copy.csv", data)
    again = cr_jax.read_measurements(path, ROBOT)
    np.testing.assert_allclose(again.positions, data.positions, rtol=1e-9)
    assert again.comments == data.comments and again.friction_labels == data.friction_labels
