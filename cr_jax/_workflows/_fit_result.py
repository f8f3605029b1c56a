"""What `fit_parameters` reports: the Gauss-Newton covariance of the unknowns, the fitted values
with standard errors and 95 % confidence intervals in physical units, and `FitResult`."""

from __future__ import annotations

import math

import equinox as eqx
import numpy as np

from .._model import Robot
from .._status import StatusMixin
from ._fit_specs import reported_value

Z95 = 1.959963984540054  # the two-sided 95 % quantile of the standard normal distribution
#: A marker whose residual exceeds this multiple of a robust loss's scale is reported as flagged.
FIT_FLAG_MULTIPLE = 3.0


def covariance(j: np.ndarray, sigma2: float):
    """Gauss-Newton covariance σ² (JᵀJ)⁻¹ of the unknowns, computed on the column-scaled normal
    matrix (so that a tiny column means a huge error, not a dropped one), and a flag per unknown
    that is not determined (zero column, singular direction, or standard error > 1 on the log
    scale, i.e. > 100 %)."""
    jtj = j.T @ j
    d = np.sqrt(np.diag(jtj))
    zero = d <= 1e-300
    ds = np.where(zero, 1.0, d)
    a = jtj / np.outer(ds, ds)
    w, v = np.linalg.eigh(a)
    singular = w <= 1e-12 * max(float(w[-1]), 1e-300)
    inv_w = np.where(singular, 0.0, 1.0 / np.where(singular, 1.0, w))
    cov = sigma2 * (v * inv_w) @ v.T / np.outer(ds, ds)
    # Unknowns with a weight in a singular direction have an unbounded error.
    undetermined = zero | (np.abs(v[:, singular]) > 1e-3).any(axis=1)
    var = np.where(undetermined, np.inf, np.diag(cov))
    cov = cov.copy()
    cov[np.diag_indices_from(cov)] = var
    return cov, undetermined | (np.sqrt(var) > 1.0)


def parameter_estimates(specs, robot: Robot, fitted: Robot, linear: dict, cov_u, std_u,
                        pretension=(None, None)) -> dict:
    """The fitted values in physical units from the unknowns' covariance `cov_u` (P, P) and
    standard errors `std_u` (P,): positive parameters on the log scale (value = value0 exp(u),
    so their intervals stay positive; fractions on the log scale of their margin 1 - value, so
    theirs stay in [0, 1)); the frame unknowns k linearly, `linear[k]` = (value,
    initial value, d value / d u) (offset and translation in mm: 1e-3; the rotation vector
    with `cov_u` already transformed to it: 1). `pretension`: (start, fitted) (C,) N.

    **Returns:** a dict of the `FitResult` fields `values`, `initial`, `std`, `ci_low`,
    `ci_high` (P,), `units`, `covariance` and `correlation` (P, P).
    """
    values, initial, std, lo, hi, units, jac_value = [], [], [], [], [], [], []
    for k, (name, spec) in enumerate(specs):
        units.append(spec.unit)
        if not spec.log_factor:
            val, val0, d = linear[k]
            values.append(val)
            std.append(d * std_u[k])
            lo.append(val - Z95 * d * std_u[k])
            hi.append(val + Z95 * d * std_u[k])
        else:
            val = reported_value(fitted, name, spec, pretension[1])
            val0 = reported_value(robot, name, spec, pretension[0])
            spread = min(Z95 * std_u[k], 700.0)  # exp overflows past ~709
            values.append(val)
            if spec.kind == "margin":  # 1 - value = (1 - value0) exp(power u), value in [0, 1)
                d = float(spec.slope(np.asarray(val)))
                std.append(abs(d) * std_u[k])
                lo.append(max(1.0 - (1.0 - val) * math.exp(spread), 0.0))
                hi.append(1.0 - (1.0 - val) * math.exp(-spread))
            else:
                # d value / d u: the leaf is leaf0 exp(power u) and the value reported is
                # leaf**power (e.g. a stiffness for a compliance), so value = value0
                # exp(power² u) (a mean of such for a common factor)
                d = spec.power**2 * val
                std.append(val * std_u[k])
                lo.append(val * math.exp(-spread))
                hi.append(val * math.exp(spread) if np.isfinite(std_u[k]) else math.inf)
        initial.append(val0)
        jac_value.append(d)
    dv = np.asarray(jac_value)
    with np.errstate(invalid="ignore"):
        cov = cov_u * np.outer(dv, dv)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_u / np.outer(std_u, std_u)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    np.fill_diagonal(corr, 1.0)
    return dict(values=np.asarray(values), initial=np.asarray(initial), std=np.asarray(std),
                ci_low=np.asarray(lo), ci_high=np.asarray(hi), units=tuple(units),
                covariance=cov, correlation=corr)


class FitResult(eqx.Module, StatusMixin):
    """Result of `fit_parameters` (SI units; see `to_dict` for a JSON-ready summary).

    - `names`, `units`: the fitted parameters; `values`, `initial` (P,).
    - `std` (P,): standard errors from the Gauss-Newton covariance; `ci_low`, `ci_high` (P,): 95 %
      confidence intervals (on the log scale for positive parameters, so they stay positive).
    - `covariance`, `correlation` (P, P), in the units of `values`.
    - `robot`: the fitted `Robot`; `offset` (3,) m: the fitted offset, or the registration's
      translation (the base point in the measurement frame).
    - `rotation` (3, 3), `rotation_vector` (3,) rad and `translation` (3,) m: the transform
      p_meas = R p_base + t (identity and `offset` without "registration"), with the standard
      errors `rotation_vector_std`, `translation_std` (0 where not fitted).
    - `predicted`, `residuals` (S, D, 3) m (model - measurement) in the measurement frame,
      residuals 0 at missing markers (`present` (S, D) False); `sample_rms` (S,) m: RMS disk
      position error of each sample (its present markers); `rms` m over all; `sigma` m: noise
      estimate sqrt(rᵀWr/(M - P)) (W the final robust weights, M the data rows).
    - `tension_residuals` (S, C) N (model - measurement) where measured tensions were data,
      else None; `pretension` (C,) N of a displacement model (else None).
    - `loss`, `loss_scale` m, `weights` (S, D): the robust loss and each marker's final weight
      (1 for "l2"); `flagged`: (sample index, disk) of the markers whose residual exceeds
      `FIT_FLAG_MULTIPLE` x `loss_scale` (none for "l2").
    - `model`: "tension", "displacement" or "history".
    - `cost_history`: ½|r|² (m²) per accepted step; `num_steps`: the optimiser's steps (summed
      over the reweighting rounds of a robust loss); `evaluations`: model (kernel) evaluations;
      `status`: a `RESULTS` code, 0 where the optimiser stopped at a minimum, inside the
      bounds of the unknowns, with every statics solve converged (else `max_steps_reached`,
      `bound_reached` or `statics_failed`); `success` (status 0), `result` (the item);
      `message` says what happened, with its details; `method`, `seconds`.
    """

    names: tuple[str, ...] = eqx.field(static=True)
    units: tuple[str, ...] = eqx.field(static=True)
    values: np.ndarray
    initial: np.ndarray
    std: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    covariance: np.ndarray
    correlation: np.ndarray
    robot: Robot
    offset: np.ndarray
    predicted: np.ndarray
    residuals: np.ndarray
    sample_rms: np.ndarray
    rms: float
    sigma: float
    cost_history: np.ndarray
    num_steps: int
    evaluations: int
    status: int
    message: str = eqx.field(static=True)
    method: str = eqx.field(static=True)
    seconds: float
    disks: tuple[int, ...] = eqx.field(static=True)
    rotation: np.ndarray
    rotation_vector: np.ndarray
    rotation_vector_std: np.ndarray
    translation: np.ndarray
    translation_std: np.ndarray
    present: np.ndarray
    weights: np.ndarray
    tension_residuals: np.ndarray | None
    pretension: np.ndarray | None
    loss: str = eqx.field(static=True)
    loss_scale: float | None = eqx.field(static=True)
    flagged: tuple[tuple[int, int], ...] = eqx.field(static=True)
    model: str = eqx.field(static=True)

    def table(self) -> str:
        """The fitted values as a text table."""
        lines = [f"{'parameter':<12} {'value':>13} {'std':>11} {'95% CI':>27}  unit"]
        for k, name in enumerate(self.names):
            lines.append(f"{name:<12} {self.values[k]:13.6g} {self.std[k]:11.3g} "
                         f"[{self.ci_low[k]:12.6g}, {self.ci_high[k]:12.6g}]  {self.units[k]}")
        lines.append(f"RMS residual {1e3 * self.rms:.4g} mm, noise estimate sigma "
                     f"{1e3 * self.sigma:.4g} mm, {self.num_steps} steps ({self.message})")
        if self.loss != "l2":
            where = ", ".join(f"row {k} disk {d}" for k, d in self.flagged) or "none"
            lines.append(f"{self.loss} loss, scale {1e3 * self.loss_scale:.4g} mm; flagged "
                         f"markers (> {FIT_FLAG_MULTIPLE:g} x scale): {where}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-ready summary (floats and lists, SI units)."""
        def num(x):
            x = float(x)
            return x if math.isfinite(x) else None  # strict JSON: unbounded -> null

        params = {
            name: {"value": num(self.values[k]), "initial": num(self.initial[k]),
                   "std": num(self.std[k]), "ci95": [num(self.ci_low[k]), num(self.ci_high[k])],
                   "unit": self.units[k]}
            for k, name in enumerate(self.names)
        }
        return {
            "parameters": params,
            "correlation": np.asarray(self.correlation).tolist(),
            "offset_m": np.asarray(self.offset).tolist(),
            "rms_m": float(self.rms),
            "sigma_m": float(self.sigma),
            "sample_rms_m": np.asarray(self.sample_rms).tolist(),
            "residuals_m": np.asarray(self.residuals).tolist(),
            "disks": list(self.disks),
            "cost_history_m2": np.asarray(self.cost_history).tolist(),
            "num_steps": int(self.num_steps),
            "evaluations": int(self.evaluations),
            "success": self.success,
            "status": int(self.status),
            "message": self.message,
            "method": self.method,
            "seconds": float(self.seconds),
            "robot": self.robot.to_dict(),
            "model": self.model,
            "registration": {
                "rotation_matrix": np.asarray(self.rotation).tolist(),
                "rotation_vector_rad": np.asarray(self.rotation_vector).tolist(),
                "rotation_vector_std_rad": np.asarray(self.rotation_vector_std).tolist(),
                "translation_m": np.asarray(self.translation).tolist(),
                "translation_std_m": np.asarray(self.translation_std).tolist(),
                "frame": "p_measurement = R p_base + t; predicted and residuals in the "
                         "measurement frame",
            },
            "present": np.asarray(self.present).tolist(),
            "robust": {"loss": self.loss,
                       "scale_m": None if self.loss_scale is None else float(self.loss_scale),
                       "flag_multiple": FIT_FLAG_MULTIPLE,
                       "flagged": [{"sample": k, "disk": d} for k, d in self.flagged],
                       "weights": np.asarray(self.weights).tolist()},
            "predicted_m": np.asarray(self.predicted).tolist(),
            "tension_residuals_N": (None if self.tension_residuals is None
                                    else np.asarray(self.tension_residuals).tolist()),
            "pretension_N": (None if self.pretension is None
                             else np.asarray(self.pretension).tolist()),
        }
