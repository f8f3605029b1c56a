"""Identification: fit stiffness, friction and geometry parameters to measured static shapes.

The measurement format is that of `cr_jax._io` (`read_measurements`). A fit whose RMS residual
exceeds 5 % of the robot length warns that the residual is implausible (wrong frame, units or
model).

Fitting
-------
`fit_parameters(robot, data, params=("E", "mu"), options=FitOptions(...))` minimises
Σ ρ(|R p_model + t - p_measured|) over the chosen parameters (`FIT_PARAMETERS`): positive ones
as log(value), so they stay positive; the base-frame offset (R = I) or the registration (R, t)
as in `_fit_registration`.
Every model evaluation (`FitModel` in `_fit_model.py`) goes through a derivative kernel
(implicit derivatives of all disk positions: tension or displacement control, or the tension
history), so residuals and the exact Jacobian come together. Methods (`_fit_optimisers.py`):
"lm" (Levenberg-Marquardt with Marquardt scaling, host loop around the compiled kernel; default)
and "adam" (optax, gradient Jᵀr from the same kernel); robust losses reweight around either
(`_fit_robust.py`). The optimiser, loss, noise model and data settings are one `FitOptions`
(`_fit_options.py`).

The result reports the fitted values, their standard errors from the Gauss-Newton covariance
σ² (JᵀWJ)⁻¹ on the final robust weights W (σ² = rᵀWr/(M - P), M data rows, P parameters;
transformed from the log scale), 95 % confidence intervals, and residuals per sample
(`_fit_result.py`).
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np

from .._io import Measurements, check_measurements
from .._model import Robot, check_robot
from .._statics import StaticsSolver, resolve_solver
from .._status import CODES, optimiser_status
from .._validation import check_tensions
from ._fit_model import FitModel
from ._fit_optimisers import adam, levenberg_marquardt
from ._fit_options import DEFAULT_FIT_OPTIONS, FitOptions
from ._fit_registration import initial_registration, rotation_report
from ._fit_result import FitResult, covariance, parameter_estimates
from ._fit_robust import flagged_markers, reweighted
from ._fit_specs import (
    DISPLACEMENT_ONLY,
    MAX_LOG_FACTOR,
    OFFSET_SCALE,
    at_bound,
    expand_parameters,
)
from ._inverse import rotation_vector

#: A fit whose RMS residual exceeds this fraction of the robot length gets a warning.
IMPLAUSIBLE_RMS = 0.05


def _check_model_choice(data, specs, history, pretension):
    """The parameters and options that need a certain model (one-line `ValueError`s)."""
    leaves = {spec.leaf for _, spec in specs}
    names = [n for n, spec in specs if spec.leaf in DISPLACEMENT_ONLY
             or spec.leaf == "tendon_compliance"]
    if data.displacements is None and (names or pretension is not None):
        raise ValueError(f"fit: {names or ['pretension']} need displacement inputs (D1_mm, ...)")
    if history and (data.displacements is not None or data.tensions is None):
        raise ValueError("fit: FitOptions(history=True) fits a tension sequence (T columns, "
                         "no D columns)")
    for leaf in ("presliding_length", "stick_fraction"):
        if leaf in leaves and not history:
            raise ValueError(f"fit: {leaf} is identifiable only from a history "
                             "(FitOptions(history=True))")


def _check_inputs(robot, data, params, options, pretension):
    """The checked options, measurements, unknowns (name, spec), pre-tension and data rows."""
    check_robot(robot)
    if options is None:
        options = DEFAULT_FIT_OPTIONS
    elif not isinstance(options, FitOptions):
        raise ValueError(f"fit: options must be a FitOptions, got {type(options).__name__}")
    chosen = [p.strip() for p in params.split(",")] if isinstance(params, str) else params
    registered = "registration" in chosen
    data = check_measurements(data, robot, measurement_frame=registered)
    if data.has_missing and not options.allow_missing:
        raise ValueError("fit: the data have missing markers; pass FitOptions(allow_missing=True) "
                         "to leave them out of the fit")
    if pretension is not None:
        pretension = check_tensions(robot, np.broadcast_to(
            np.asarray(pretension, dtype=np.float64), (robot.n_cables,)), "pretension")
    specs = expand_parameters(params, robot, pretension)
    _check_model_choice(data, specs, options.history, pretension)
    m, p = 3 * int(data.present_mask.sum()), len(specs)
    if data.displacements is not None and data.tensions is not None:
        m += data.tensions.size
    if m <= p:
        raise ValueError(f"fit: {m} measured coordinates cannot determine {p} parameters")
    return options, data, specs, pretension, m


def _warn_if_implausible(robot, sigma2: float, rms: float, noise_std) -> None:
    """Warnings for a noise estimate far above the stated noise and for an implausible RMS."""
    length = float(np.sum(np.asarray(robot.segment_length)))
    if noise_std is not None and math.sqrt(sigma2) > 3.0 * noise_std:
        warnings.warn(
            f"fit: the residual noise estimate {1e3 * math.sqrt(sigma2):.3g} mm is "
            f"{math.sqrt(sigma2) / noise_std:.1f} x the stated measurement noise "
            f"{1e3 * noise_std:.3g} mm: the model does not explain the data (model mismatch: "
            "gravity direction, friction model, unmodelled parameters) or the noise is "
            "underestimated", stacklevel=3)
    if rms > IMPLAUSIBLE_RMS * length:
        warnings.warn(
            f"fit: implausible RMS residual {1e3 * rms:.3g} mm (> {100 * IMPLAUSIBLE_RMS:g} % of "
            f"the {1e3 * length:.0f} mm robot): check the units, the base frame (fit 'offset' "
            "or 'registration'), the friction labels and the robot model", stacklevel=3)


def _frame_estimates(specs, pred, start, cov_u):
    """The frame unknowns' (value, initial, d value/d u) for `parameter_estimates`, and the
    covariance with the rotation block turned into that of the rotation vector of R."""
    linear, frame = {}, pred.frame
    rot = [k for k, (_, spec) in enumerate(specs) if spec.kind == "rotation"]
    if rot:
        phi, a = rotation_report(frame)
        t = np.eye(len(specs))
        t[np.ix_(rot, rot)] = a
        finite = np.isfinite(np.diag(cov_u))
        with np.errstate(invalid="ignore"):
            cov_u = np.where(np.outer(finite, finite), t @ np.where(np.isfinite(cov_u), cov_u,
                                                                    0.0) @ t.T, cov_u)
        phi0 = rotation_vector(start[0])
    for k, (_, spec) in enumerate(specs):
        if spec.kind == "rotation":
            linear[k] = (float(phi[spec.index]), float(phi0[spec.index]), 1.0)
        elif spec.kind in ("offset", "translation"):
            linear[k] = (float(frame.translation[spec.index]), float(start[1][spec.index]),
                         OFFSET_SCALE)
    return linear, cov_u


def _frame_fields(specs, pred, estimates) -> dict:
    """The `FitResult` fields of the transform (rotation, translation, their errors)."""
    frame = pred.frame
    rv_std, t_std = np.zeros(3), np.zeros(3)
    for k, (_, spec) in enumerate(specs):
        if spec.kind == "rotation":
            rv_std[spec.index] = estimates["std"][k]
        elif spec.kind in ("offset", "translation"):
            t_std[spec.index] = estimates["std"][k]
    return dict(rotation=frame.rotation, rotation_vector=rotation_vector(frame.rotation),
                rotation_vector_std=rv_std, translation=frame.translation,
                translation_std=t_std)


def _optimise(model, p, options: FitOptions):
    steps, tol, verbose = options.steps, options.tol, options.verbose
    if options.method == "lm":
        def solve(u):
            return levenberg_marquardt(model, u, steps, tol, verbose)
    else:
        def solve(u):
            return adam(model, u, steps, tol, verbose, options.learning_rate)
    return reweighted(solve, model, np.zeros(p), options.loss, options.loss_scale)


def _model_name(data, history: bool) -> str:
    return "displacement" if data.displacements is not None else (
        "history" if history else "tension")


def fit_parameters(
    robot: Robot,
    data: Measurements,
    params=("E", "mu"),
    *,
    options: FitOptions | None = None,
    friction_iterations: int | None = None,
    solver: StaticsSolver | None = None,
    pretension=None,
) -> FitResult:
    """Fit robot parameters to measured static shapes (least squares, or a robust loss, on
    marker positions; measured tensions too under displacement control).

    **Arguments:**
    - `robot`: the model; its values are the starting point (positive parameters must be > 0).
    - `data`: `Measurements` (e.g. from `read_measurements`); checked against `robot`. With
      displacements the model is `solve_statics` of `Displacements` (tensions, if also
      measured, are data: one row per tension, weighted by `FitOptions.tension_noise`); else
      the tension solve, or `solve_statics_history` with `FitOptions(history=True)`.
    - `params`: names from `FIT_PARAMETERS` (a list or "E,mu"); "registration" fits the
      transform of an unknown measurement frame (started from a Kabsch fit).
    - `options`: a `FitOptions` (default `FitOptions()`): the optimiser ("lm" or "adam") and
      its step limit and tolerances, the loss ("l2", "huber", "cauchy") and its scale, the
      noise model (`noise_std` m, `tension_noise` N), `allow_missing`, `history`, `verbose`.

    What is modelled, and how each statics solve runs, are not options of the fit but the
    same keywords as in `solve_statics` and the other entry points:
    - `friction_iterations`: the friction model (None = exact limit); each sample's friction
      bound comes from `data.friction`.
    - `solver`: the `StaticsSolver` settings of every statics solve of the fit (its
      `max_steps` is the statics solve's, `FitOptions.max_steps` the optimiser's).
    - `pretension`: the displacement model's pre-tension (N, scalar or (C,), default 0), a value
      of the model checked against the robot's cables; the start of "pretension" when fitted
      (as the robot's values are the start of the other parameters).

    **Returns:** a `FitResult` (positions in the measurement frame). Warns (`UserWarning`) if
    the RMS residual exceeds 5 % of the robot length, if the noise estimate exceeds 3 x
    `FitOptions.noise_std`, or if a parameter is not identifiable from the data (singular
    JᵀJ). Positive parameters stay within a factor e^±50 of their start; a fit that ends at
    that bound (or where the statics solve fails) has `success` False, its `status` says why
    (`RESULTS.bound_reached`, `statics_failed`) and `message` which.
    """
    options, data, specs, pretension, m = _check_inputs(robot, data, params, options,
                                                        pretension)
    names = tuple(n for n, _ in specs)
    p = len(specs)
    model = FitModel(robot, data, specs, friction_iterations, resolve_solver(solver),
                     pretension=pretension, tension_weight=options.tension_weight,
                     history=options.history)
    start = time.perf_counter()
    if "rotation" in {spec.kind for _, spec in specs}:
        first = model.predict(np.zeros(p))
        if not first.ok.all():
            raise ValueError(f"fit: the statics solve fails at the starting parameters for "
                             f"samples {np.flatnonzero(~first.ok).tolist()}")
        model.start = initial_registration(first.base, data.positions, model.present)
    u, history_, steps, success, message = _optimise(model, p, options)
    status = optimiser_status(success)
    r, j, ok, fitted, offset = model(u)
    pred = model.predict(u)
    seconds = time.perf_counter() - start
    if not ok.all():
        status, message = CODES["statics_failed"], ("the statics solve failed at the fitted "
                                                    "parameters")
    elif bound := at_bound(specs, u):
        status, message = CODES["bound_reached"], (
            f"{bound} stopped at the bound of the fit (a factor e^±{MAX_LOG_FACTOR:g} from the "
            "start): the data do not bound them (does the model fit the data?)")
    sigma2 = float(r @ r) / (m - p)
    cov_u, poorly = covariance(j, sigma2)
    linear, cov_rep = _frame_estimates(specs, pred, model.start, cov_u)
    std_u = np.sqrt(np.diag(cov_rep))
    if poorly.any():
        warnings.warn(
            f"fit: {[n for n, bad in zip(names, poorly) if bad]} not determined by these data "
            "(relative standard error > 100 % or a singular JᵀJ): a value drifting toward 0 "
            "means the data show no effect of it", stacklevel=2)
    estimates = parameter_estimates(specs, robot, fitted, linear, cov_rep, std_u,
                                    (pretension, pred.unknowns.pretension))
    res, res_t = model.residuals(pred)
    present = model.present
    count = np.maximum(present.sum(axis=1), 1)
    sample_rms = np.sqrt(np.sum(res**2, axis=(-1, -2)) / count)
    rms = float(np.sqrt(np.sum(res**2) / present.sum()))
    _warn_if_implausible(robot, sigma2, rms, options.noise_std)
    return FitResult(
        names=names, **estimates, robot=fitted, offset=offset, predicted=pred.positions,
        residuals=res, sample_rms=sample_rms, rms=rms, sigma=math.sqrt(sigma2),
        cost_history=np.asarray(history_), num_steps=int(steps),
        evaluations=model.evaluations, status=status, message=message,
        method=options.method, seconds=seconds, disks=tuple(data.disks),
        **_frame_fields(specs, pred, estimates), present=present,
        weights=np.where(present, model.marker_weights, 0.0), tension_residuals=res_t,
        pretension=None if data.displacements is None else pred.unknowns.pretension,
        loss=options.loss, loss_scale=options.loss_scale,
        flagged=flagged_markers(res, present, data.disks, options.loss_scale),
        model=_model_name(data, options.history),
    )
