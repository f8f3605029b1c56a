"""Identification: fit stiffness, friction and geometry parameters to measured static shapes.

The measurement format is that of `cr_jax._io` (`read_measurements`). A fit whose RMS residual
exceeds 5 % of the robot length warns that the residual is implausible (wrong frame, units or
model).

Fitting
-------
`fit_parameters(robot, data, params=("E", "mu"))` minimises Σ |p_model + offset - p_measured|²
over the chosen parameters (`FIT_PARAMETERS`): positive ones as log(value), so they stay positive;
the base-frame offset linearly. Every model evaluation (`FitModel` in `_fit_specs.py`) goes
through the shared derivative kernel of `_derivatives.py` (implicit derivatives of all disk
positions), so residuals and the exact Jacobian come together. Methods (`_fit_optimisers.py`):
"lm" (Levenberg-Marquardt with Marquardt scaling, host loop around the compiled kernel; default)
and "adam" (optax, gradient Jᵀr from the same kernel).

The result reports the fitted values, their standard errors from the Gauss-Newton covariance
σ² (JᵀJ)⁻¹ (σ² = |r|²/(M - P), M scalar measurements, P parameters; transformed from the log
scale), 95 % confidence intervals, and residuals per sample (`_fit_result.py`).
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np

from .._io import Measurements, check_measurements
from .._model import Robot, check_robot
from .._statics import StaticsSolver, resolve_solver
from ._fit_optimisers import adam, levenberg_marquardt
from ._fit_result import FitResult, covariance, parameter_estimates
from ._fit_specs import MAX_LOG_FACTOR, FitModel, at_bound, expand_parameters

#: A fit whose RMS residual exceeds this fraction of the robot length gets a warning.
IMPLAUSIBLE_RMS = 0.05


def _check_inputs(robot, data, params, method, noise_std):
    """The checked measurements and the unknowns (name, spec) of a fit."""
    check_robot(robot)
    if noise_std is not None and not (math.isfinite(noise_std) and noise_std > 0):
        raise ValueError(f"fit: noise_std must be a positive length in m, got {noise_std}")
    if method not in ("lm", "adam"):
        raise ValueError(f"fit: method must be 'lm' or 'adam', got {method!r}")
    data = check_measurements(data, robot)
    specs = expand_parameters(params, robot)
    m, p = data.positions.size, len(specs)
    if m <= p:
        raise ValueError(f"fit: {m} measured coordinates cannot determine {p} parameters")
    return data, specs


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
            f"the {1e3 * length:.0f} mm robot): check the units, the base frame (fit 'offset'), "
            "the friction labels and the robot model", stacklevel=3)


def fit_parameters(
    robot: Robot,
    data: Measurements,
    params=("E", "mu"),
    *,
    method: str = "lm",
    max_steps: int | None = None,
    tol: float = 1e-8,
    friction_iterations: int | None = None,
    solver: StaticsSolver | None = None,
    learning_rate: float = 0.02,
    noise_std: float | None = None,
    verbose: bool = False,
) -> FitResult:
    """Fit robot parameters to measured static shapes (least squares on positions).

    **Arguments:**
    - `robot`: the model; its values are the starting point (positive parameters must be > 0).
    - `data`: `Measurements` (e.g. from `read_measurements`); checked against `robot`.
    - `params`: names from `FIT_PARAMETERS` (a list or "E,mu").
    - `method`: "lm" (Levenberg-Marquardt, default) or "adam" (optax).
    - `max_steps`: default 50 (lm) / 500 (adam); `tol`: stop when the largest change of an unknown
      (log-factor, or offset in mm) is below it.
    - `friction_iterations`: the friction model (None = exact limit), as in `solve_statics`;
      each sample's friction bound comes from `data.friction`.
    - `solver`: the `StaticsSolver` settings of every statics solve of the fit (note that
      `max_steps` and `tol` here are the fit's own).
    - `noise_std`: the known measurement noise per coordinate (m), optional: a noise estimate
      sigma above 3 x this warns of a model mismatch.

    **Returns:** a `FitResult`. Warns (`UserWarning`) if the RMS residual exceeds 5 % of the robot
    length or a parameter is not identifiable from the data (singular JᵀJ). Positive parameters
    stay within a factor e^±50 of their start; a fit that ends at that bound (or where the
    statics solve fails) has `converged` False and says so in `message`.
    """
    data, specs = _check_inputs(robot, data, params, method, noise_std)
    names = tuple(n for n, _ in specs)
    p, m = len(specs), data.positions.size
    if max_steps is None:
        max_steps = 50 if method == "lm" else 500
    model = FitModel(robot, data, specs, friction_iterations, resolve_solver(solver))
    start = time.perf_counter()
    u0 = np.zeros(p)
    if method == "lm":
        u, history, steps, converged, message = levenberg_marquardt(model, u0, max_steps, tol,
                                                                    verbose)
    else:
        u, history, steps, converged, message = adam(model, u0, max_steps, tol, verbose,
                                                     learning_rate)
    res, jac, ok, fitted, offset = model(u)
    seconds = time.perf_counter() - start
    if not ok.all():
        converged, message = False, "the statics solve failed at the fitted parameters"
    elif bound := at_bound(specs, u):
        converged, message = False, (
            f"{bound} stopped at the bound of the fit (a factor e^±{MAX_LOG_FACTOR:g} from the "
            "start): the data do not bound them (does the model fit the data?)")
    r, j = res.reshape(-1), jac.reshape(-1, p)
    sigma2 = float(r @ r) / (m - p)
    cov_u, poorly = covariance(j, sigma2)
    std_u = np.sqrt(np.diag(cov_u))
    if poorly.any():
        warnings.warn(
            f"fit: {[n for n, bad in zip(names, poorly) if bad]} not determined by these data "
            "(relative standard error > 100 % or a singular JᵀJ): a value drifting toward 0 "
            "means the data show no effect of it", stacklevel=2)
    estimates = parameter_estimates(specs, robot, fitted, offset, cov_u, std_u)
    sample_rms = np.sqrt(np.mean(np.sum(res**2, axis=-1), axis=-1))
    rms = float(np.sqrt(np.mean(np.sum(res**2, axis=-1))))
    _warn_if_implausible(robot, sigma2, rms, noise_std)
    return FitResult(
        names=names, **estimates, robot=fitted, offset=offset, predicted=res + data.positions,
        residuals=res, sample_rms=sample_rms, rms=rms, sigma=math.sqrt(sigma2),
        cost_history=np.asarray(history), iterations=int(steps),
        evaluations=model.evaluations, converged=bool(converged), message=message,
        method=method, seconds=seconds, disks=tuple(data.disks),
    )
