"""Identification: fit stiffness, friction and geometry parameters to measured static shapes.

The measurement format is that of `cr_jax._io` (`read_measurements`). A fit whose RMS residual
exceeds 5 % of the robot length warns that the residual is implausible (wrong frame, units or
model).

Fitting
-------
`fit_parameters(robot, data, params=("E", "mu"))` minimises Σ |p_model + offset - p_measured|²
over the chosen parameters (`FIT_PARAMETERS`): positive ones as log(value), so they stay positive;
the base-frame offset linearly. Every model evaluation goes through the shared derivative kernel
of `_derivatives.py` (implicit derivatives of all disk positions), so residuals and the exact
Jacobian come together. Methods: "lm" (Levenberg-Marquardt with Marquardt scaling, host loop
around the compiled kernel; default) and "adam" (optax, gradient Jᵀr from the same kernel).

The result reports the fitted values, their standard errors from the Gauss-Newton covariance
σ² (JᵀJ)⁻¹ (σ² = |r|²/(M - P), M scalar measurements, P parameters; transformed from the log
scale), 95 % confidence intervals, and residuals per sample.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._io import Measurements, check_measurements
from .._model import Robot
from ._derivatives import derivative_kernel

#: A fit whose RMS residual exceeds this fraction of the robot length gets a warning.
IMPLAUSIBLE_RMS = 0.05
Z95 = 1.959963984540054


# -- parameters ---------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class _Spec:
    leaf: str | None  # robot leaf scaled (None: the offset)
    unit: str
    kind: str  # "scale": all entries by one factor; "entry": one entry; "offset": linear
    index: int | None = None


#: Names accepted by `fit_parameters(params=...)`.
FIT_PARAMETERS = {
    "E": "Young's modulus of every subsegment, one common factor (Pa; reported as the mean)",
    "EJ": "bending stiffness E*Jxx, one common factor (N m^2; Jxx fixed, E fitted)",
    "E_segments": "Young's modulus per subsegment (names E1..EN, Pa)",
    "G": "shear modulus of every subsegment, one common factor (Pa)",
    "G_segments": "shear modulus per subsegment (names G1..GN, Pa)",
    "mu": "cable-disk friction coefficient (1)",
    "hole_radius": "radius of every cable hole, one common factor (m; reported as the mean)",
    "mass": "mass of every disk, one common factor (kg; reported as the mean)",
    "offset": "base-frame offset of the measured positions (offset_x/y/z, m)",
}


def _expand(params, robot: Robot) -> list[tuple[str, _Spec]]:
    if isinstance(params, str):
        params = [p.strip() for p in params.split(",") if p.strip()]
    params = list(params)
    if not params:
        raise ValueError("fit: choose at least one parameter")
    unknown = [p for p in params if p not in FIT_PARAMETERS]
    if unknown:
        raise ValueError(f"fit: unknown parameters {unknown}; choose from {sorted(FIT_PARAMETERS)}")
    if len(set(params)) != len(params):
        raise ValueError(f"fit: repeated parameters in {params}")
    groups = {"E": {"E", "EJ", "E_segments"}, "G": {"G", "G_segments"}}
    for name, members in groups.items():
        if len(members & set(params)) > 1:
            raise ValueError(f"fit: choose only one of {sorted(members)}")
    specs = []
    for p in params:
        if p in ("E", "EJ"):
            specs.append((p, _Spec("youngs_modulus", "Pa" if p == "E" else "N m^2", "scale")))
        elif p == "G":
            specs.append((p, _Spec("shear_modulus", "Pa", "scale")))
        elif p in ("E_segments", "G_segments"):
            leaf = "youngs_modulus" if p[0] == "E" else "shear_modulus"
            specs += [(f"{p[0]}{i + 1}", _Spec(leaf, "Pa", "entry", i))
                      for i in range(robot.n_disks)]
        elif p == "mu":
            specs.append((p, _Spec("friction_coefficient", "1", "scale")))
        elif p == "hole_radius":
            specs.append((p, _Spec("hole_radius", "m", "scale")))
        elif p == "mass":
            specs.append((p, _Spec("disk_mass", "kg", "scale")))
        elif p == "offset":
            specs += [(f"offset_{a}", _Spec(None, "m", "offset", i)) for i, a in enumerate("xyz")]
    for name, spec in specs:
        if spec.leaf is not None:
            v = np.asarray(getattr(robot, spec.leaf))
            v = v if spec.index is None else v[spec.index]
            if np.any(v <= 0):
                raise ValueError(f"fit: the starting value of {name} must be > 0 (it is fitted "
                                 f"on a log scale), got {v}")
    return specs


_OFFSET_SCALE = 1e-3  # the offset is fitted in mm (keeps the unknowns of order one)


def _reported(robot: Robot, name: str, spec: _Spec) -> float:
    """The physical value reported for a parameter of `robot`."""
    if spec.kind == "offset":
        raise AssertionError
    v = np.asarray(getattr(robot, spec.leaf), dtype=np.float64)
    if spec.kind == "entry":
        return float(v[spec.index])
    if name == "EJ":
        return float(np.mean(v * np.asarray(robot.area_moment)))
    return float(np.mean(v))


def _apply(robot: Robot, specs, u: np.ndarray):
    """Robot and offset (3,) m for unknowns u (log-factors relative to `robot`, offset in mm)."""
    leaves = {}
    offset = np.zeros(3)
    for (_, spec), uk in zip(specs, u):
        if spec.kind == "offset":
            offset[spec.index] = _OFFSET_SCALE * uk
            continue
        base = leaves.get(spec.leaf, np.asarray(getattr(robot, spec.leaf), dtype=np.float64))
        factor = np.ones_like(base)
        if spec.kind == "scale":
            factor = factor * math.exp(uk)
        else:
            factor[spec.index] = math.exp(uk)
        leaves[spec.leaf] = base * factor
    out = robot
    for leaf, value in leaves.items():
        out = eqx.tree_at(lambda r, leaf=leaf: getattr(r, leaf), out, jnp.asarray(value))
    return out, offset


def _columns(robot: Robot, specs, kernel, disk_index):
    """Jacobian columns (S, D, 3, P) of the predicted positions w.r.t. the unknowns u."""
    cols = []
    for _, spec in specs:
        if spec.kind == "offset":
            col = np.zeros(kernel.positions["tensions"].shape[:1] + (len(disk_index), 3))
            col[..., spec.index] = _OFFSET_SCALE
            cols.append(col)
            continue
        d = np.asarray(kernel.positions[spec.leaf])[:, disk_index]  # (S, D, 3, *leaf_shape)
        value = np.asarray(getattr(robot, spec.leaf), dtype=np.float64)
        if spec.kind == "scale":
            col = d * value if value.ndim == 0 else np.sum(d * value, axis=-1)
        else:
            col = d[..., spec.index] * value[spec.index]
        cols.append(col)
    return np.stack(cols, axis=-1)


class _Model:
    """Residuals r (M,) m and Jacobian (M, P) of the fit for unknowns u (host-side, cached)."""

    def __init__(self, robot, data: Measurements, specs, friction_iterations):
        self.robot, self.data, self.specs, self.iterations = robot, data, specs, friction_iterations
        self.disk_index = np.asarray(data.disks) - 1
        shape = (robot.n_disks - 1, robot.n_cables)
        self.s = np.broadcast_to(np.asarray(data.friction, dtype=np.float64)[:, None, None],
                                 (data.n_samples, *shape))
        self.evaluations = 0

    def __call__(self, u):
        robot, offset = _apply(self.robot, self.specs, np.asarray(u, dtype=np.float64))
        out = derivative_kernel(robot, self.data.tensions, self.s, self.iterations)
        self.evaluations += 1
        pos = np.asarray(out.solution.disk_positions)[:, self.disk_index] + offset
        res = pos - self.data.positions
        jac = _columns(robot, self.specs, out, self.disk_index)
        ok = np.asarray(out.solution.status) == 0
        return res, jac, ok, robot, offset


def _lm(model: _Model, u0, max_steps, tol, verbose):
    """Levenberg-Marquardt (Marquardt's diagonal scaling, gain-ratio damping update)."""
    u = np.asarray(u0, dtype=np.float64)
    res, jac, ok, *_ = model(u)
    if not ok.all():
        raise ValueError(f"fit: the statics solve fails at the starting parameters for samples "
                         f"{np.flatnonzero(~ok).tolist()}")
    r, j = res.reshape(-1), jac.reshape(-1, u.size)
    cost = 0.5 * float(r @ r)
    history = [cost]
    lam, nu = 1e-3, 2.0
    message, converged, steps = "step limit reached", False, 0
    for steps in range(1, max_steps + 1):
        jtj, g = j.T @ j, j.T @ r
        if not np.any(g):
            message, converged = "gradient is zero", True
            break
        # Decrease predicted by the undamped Gauss-Newton model: at the noise floor it falls
        # below what the solver tolerance (~1e-10 relative) can resolve, so stop there.
        predicted_gn = 0.5 * float(g @ np.linalg.lstsq(jtj, g, rcond=None)[0])
        if predicted_gn <= 1e-10 * cost:
            message, converged = "converged (predicted decrease below tolerance)", True
            break
        d = np.maximum(np.diag(jtj), 1e-12 * max(np.max(np.diag(jtj)), 1e-300))
        accepted = False
        for _ in range(12):
            try:
                step = -np.linalg.solve(jtj + lam * np.diag(d), g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            res_t, jac_t, ok_t, *_ = model(u + step)
            r_t = res_t.reshape(-1)
            cost_t = 0.5 * float(r_t @ r_t) if ok_t.all() else math.inf
            predicted = -(g @ step) - 0.5 * step @ jtj @ step
            rho = (cost - cost_t) / predicted if predicted > 0 else -1.0
            if math.isfinite(cost_t) and cost_t < cost:
                accepted = True
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                break
            lam *= nu
            nu *= 2.0
        if not accepted:
            message, converged = "no further decrease of the cost (at a minimum)", True
            break
        decrease = cost - cost_t
        u, r, j, cost = u + step, r_t, jac_t.reshape(-1, u.size), cost_t
        history.append(cost)
        if verbose:
            print(f"  LM step {steps}: cost {cost:.6e} m^2, max |du| {np.max(np.abs(step)):.2e}")
        if np.max(np.abs(step)) < tol or decrease <= 1e-14 * cost:
            message, converged = "converged (step below tolerance)", True
            break
    return u, history, steps, converged, message


def _adam(model: _Model, u0, max_steps, tol, verbose, learning_rate):
    import optax

    u = np.asarray(u0, dtype=np.float64)
    opt = optax.adam(learning_rate)
    state = opt.init(jnp.asarray(u))
    history = []
    best = (math.inf, u)
    message, converged, k = "step limit reached", False, 0
    for k in range(1, max_steps + 1):
        res, jac, ok, *_ = model(u)
        r = res.reshape(-1)
        cost = 0.5 * float(r @ r) if ok.all() else math.inf
        history.append(cost)
        if cost < best[0]:
            best = (cost, u)
        g = jac.reshape(-1, u.size).T @ r
        updates, state = opt.update(jnp.asarray(g), state)
        if np.max(np.abs(np.asarray(updates))) < tol:
            message, converged = "converged (update below tolerance)", True
            break
        u = u + np.asarray(updates)
        if verbose and k % 25 == 0:
            print(f"  adam step {k}: cost {cost:.6e} m^2")
    return best[1], history, k, converged, message


def _covariance(j: np.ndarray, sigma2: float):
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


class FitResult(eqx.Module):
    """Result of `fit_parameters` (SI units; see `to_dict` for a JSON-ready summary).

    - `names`, `units`: the fitted parameters; `values`, `initial` (P,).
    - `std` (P,): standard errors from the Gauss-Newton covariance; `ci_low`, `ci_high` (P,): 95 %
      confidence intervals (on the log scale for positive parameters, so they stay positive).
    - `covariance`, `correlation` (P, P), in the units of `values`.
    - `robot`: the fitted `Robot`; `offset` (3,) m.
    - `predicted`, `residuals` (S, D, 3) m (model - measurement); `sample_rms` (S,) m: RMS disk
      position error of each sample; `rms` m over all; `sigma` m: noise estimate
      sqrt(|r|²/(M - P)).
    - `cost_history`: ½|r|² (m²) per accepted step; `iterations`, `evaluations`, `converged`,
      `message`, `method`, `seconds`.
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
    iterations: int
    evaluations: int
    converged: bool
    message: str = eqx.field(static=True)
    method: str = eqx.field(static=True)
    seconds: float
    disks: tuple[int, ...] = eqx.field(static=True)

    def table(self) -> str:
        """The fitted values as a text table."""
        lines = [f"{'parameter':<12} {'value':>13} {'std':>11} {'95% CI':>27}  unit"]
        for k, name in enumerate(self.names):
            lines.append(f"{name:<12} {self.values[k]:13.6g} {self.std[k]:11.3g} "
                         f"[{self.ci_low[k]:12.6g}, {self.ci_high[k]:12.6g}]  {self.units[k]}")
        lines.append(f"RMS residual {1e3 * self.rms:.4g} mm, noise estimate sigma "
                     f"{1e3 * self.sigma:.4g} mm, {self.iterations} steps ({self.message})")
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
            "iterations": int(self.iterations),
            "evaluations": int(self.evaluations),
            "converged": bool(self.converged),
            "message": self.message,
            "method": self.method,
            "seconds": float(self.seconds),
            "robot": self.robot.to_dict(),
        }


def fit_parameters(
    robot: Robot,
    data: Measurements,
    params=("E", "mu"),
    *,
    method: str = "lm",
    max_steps: int | None = None,
    tol: float = 1e-8,
    friction_iterations: int | None = None,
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
    - `friction_iterations`: the friction model (None = exact limit), as in `solve_statics`.
    - `noise_std`: the known measurement noise per coordinate (m), optional: a noise estimate
      sigma above 3 x this warns of a model mismatch.

    **Returns:** a `FitResult`. Warns (`UserWarning`) if the RMS residual exceeds 5 % of the robot
    length or a parameter is not identifiable from the data (singular JᵀJ).
    """
    if noise_std is not None and not (math.isfinite(noise_std) and noise_std > 0):
        raise ValueError(f"fit: noise_std must be a positive length in m, got {noise_std}")
    if method not in ("lm", "adam"):
        raise ValueError(f"fit: method must be 'lm' or 'adam', got {method!r}")
    data = check_measurements(data, robot)
    specs = _expand(params, robot)
    names = tuple(n for n, _ in specs)
    p = len(specs)
    m = data.positions.size
    if m <= p:
        raise ValueError(f"fit: {m} measured coordinates cannot determine {p} parameters")
    if max_steps is None:
        max_steps = 50 if method == "lm" else 500
    model = _Model(robot, data, specs, friction_iterations)
    start = time.perf_counter()
    u0 = np.zeros(p)
    if method == "lm":
        u, history, steps, converged, message = _lm(model, u0, max_steps, tol, verbose)
    else:
        u, history, steps, converged, message = _adam(model, u0, max_steps, tol, verbose,
                                                      learning_rate)
    res, jac, ok, fitted, offset = model(u)
    seconds = time.perf_counter() - start
    if not ok.all():
        converged, message = False, "the statics solve failed at the fitted parameters"
    r, j = res.reshape(-1), jac.reshape(-1, p)
    sigma2 = float(r @ r) / (m - p)
    cov_u, poorly = _covariance(j, sigma2)
    std_u = np.sqrt(np.diag(cov_u))
    if poorly.any():
        warnings.warn(
            f"fit: {[n for n, bad in zip(names, poorly) if bad]} not determined by these data "
            "(relative standard error > 100 % or a singular JᵀJ): a value drifting toward 0 "
            "means the data show no effect of it", stacklevel=2)
    values, initial, std, lo, hi, units, jac_value = [], [], [], [], [], [], []
    for k, (name, spec) in enumerate(specs):
        units.append(spec.unit)
        if spec.kind == "offset":
            val, val0 = float(offset[spec.index]), 0.0
            d = _OFFSET_SCALE
            values.append(val)
            std.append(d * std_u[k])
            lo.append(val - Z95 * d * std_u[k])
            hi.append(val + Z95 * d * std_u[k])
        else:
            val, val0 = _reported(fitted, name, spec), _reported(robot, name, spec)
            d = val  # d value / d u for value = value0 exp(u)
            values.append(val)
            std.append(val * std_u[k])
            spread = min(Z95 * std_u[k], 700.0)  # exp overflows past ~709
            lo.append(val * math.exp(-spread))
            hi.append(val * math.exp(spread) if np.isfinite(std_u[k]) else math.inf)
        initial.append(val0)
        jac_value.append(d)
    dv = np.asarray(jac_value)
    cov = cov_u * np.outer(dv, dv)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_u / np.outer(std_u, std_u)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    np.fill_diagonal(corr, 1.0)
    sample_rms = np.sqrt(np.mean(np.sum(res**2, axis=-1), axis=-1))
    rms = float(np.sqrt(np.mean(np.sum(res**2, axis=-1))))
    length = float(np.sum(np.asarray(robot.segment_length)))
    if noise_std is not None and math.sqrt(sigma2) > 3.0 * noise_std:
        warnings.warn(
            f"fit: the residual noise estimate {1e3 * math.sqrt(sigma2):.3g} mm is "
            f"{math.sqrt(sigma2) / noise_std:.1f} x the stated measurement noise "
            f"{1e3 * noise_std:.3g} mm: the model does not explain the data (model mismatch: "
            "gravity direction, friction law, unmodelled parameters) or the noise is "
            "underestimated", stacklevel=2)
    if rms > IMPLAUSIBLE_RMS * length:
        warnings.warn(
            f"fit: implausible RMS residual {1e3 * rms:.3g} mm (> {100 * IMPLAUSIBLE_RMS:g} % of "
            f"the {1e3 * length:.0f} mm robot): check the units, the base frame (fit 'offset'), "
            "the friction labels and the robot model", stacklevel=2)
    return FitResult(
        names=names, units=tuple(units), values=np.asarray(values), initial=np.asarray(initial),
        std=np.asarray(std), ci_low=np.asarray(lo), ci_high=np.asarray(hi), covariance=cov,
        correlation=corr, robot=fitted, offset=offset, predicted=res + data.positions,
        residuals=res, sample_rms=sample_rms, rms=rms, sigma=math.sqrt(sigma2),
        cost_history=np.asarray(history), iterations=int(steps),
        evaluations=model.evaluations, converged=bool(converged), message=message,
        method=method, seconds=seconds, disks=tuple(data.disks),
    )
