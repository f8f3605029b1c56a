"""Robust losses of `fit_parameters` (`FitOptions(loss="l2" | "huber" | "cauchy", loss_scale=c)`,
c in m), solved by iteratively reweighted Levenberg-Marquardt.

The loss acts on whole markers: a marker's residual is the length e = |r| (m) of its 3-D
position error (a mocap outlier moves a whole point), a measured tension's is its weighted
error (m-equivalent, see `FitModel`). With scale c, the weights are

    huber:  w = 1 for e <= c, c / e beyond (ρ = e²/2 inside, c e - c²/2 outside);
    cauchy: w = 1 / (1 + (e/c)²)           (ρ = c²/2 log(1 + (e/c)²)).

Each outer round fixes the weights at the current residuals and runs LM on the weighted rows
√w r to convergence; the rounds stop when no weight changes by more than `WEIGHT_TOLERANCE`
(then Σ w Jᵀr = 0 is the M-estimator's own stationarity condition) or after `MAX_REWEIGHTS`.
"""

from __future__ import annotations

import math

import numpy as np

from ._fit_model import FitModel
from ._fit_result import FIT_FLAG_MULTIPLE

FIT_LOSSES = ("l2", "huber", "cauchy")
#: Outer reweighting rounds at most, and the largest weight change that ends them.
MAX_REWEIGHTS = 20
WEIGHT_TOLERANCE = 1e-3


def check_loss(loss: str, loss_scale) -> None:
    """`loss` and its scale (m) checked (one-line `ValueError`s): a robust loss needs a finite
    scale > 0 (a float); "l2" takes none."""
    if loss not in FIT_LOSSES:
        raise ValueError(f"FitOptions: loss must be one of {list(FIT_LOSSES)}, got {loss!r}")
    if loss == "l2":
        if loss_scale is not None:
            raise ValueError("FitOptions: loss_scale is for the robust losses (huber, cauchy), "
                             "not l2")
        return
    if loss_scale is None:
        raise ValueError(f"FitOptions: the {loss} loss needs loss_scale, a length > 0 in m "
                         "(e.g. 3 x the marker noise)")
    if not (isinstance(loss_scale, float) and math.isfinite(loss_scale) and loss_scale > 0):
        raise ValueError(f"FitOptions: loss_scale must be a length > 0 in m, got {loss_scale!r}")


def loss_weights(loss: str, scale: float, e: np.ndarray) -> np.ndarray:
    """IRLS weights w(e) (same shape as the residual lengths e >= 0, m)."""
    if loss == "huber":
        return np.where(e <= scale, 1.0, scale / np.maximum(e, scale))
    return 1.0 / (1.0 + (e / scale) ** 2)


def flagged_markers(residuals: np.ndarray, present, disks, scale) -> tuple:
    """(sample index, disk) of the present markers with |residual| > `FIT_FLAG_MULTIPLE` x
    `scale` (none without a scale)."""
    if scale is None:
        return ()
    hit = present & (np.linalg.norm(residuals, axis=-1) > FIT_FLAG_MULTIPLE * scale)
    return tuple((int(k), int(disks[d])) for k, d in np.argwhere(hit))


def _set_weights(model: FitModel, loss: str, scale: float, u) -> float:
    """The weights at u put into `model`; returns the largest change."""
    res, res_t = model.residuals(model.predict(u))
    w = loss_weights(loss, scale, np.linalg.norm(res, axis=-1)) * model.present
    change = float(np.max(np.abs(w - model.marker_weights)))
    model.marker_weights = w
    if res_t is not None:
        wt = loss_weights(loss, scale, np.abs(model.tension_weight * res_t))
        change = max(change, float(np.max(np.abs(wt - model.tension_weights))))
        model.tension_weights = wt
    return change


def reweighted(solve, model: FitModel, u0, loss: str, scale):
    """`solve(u) -> (u, history, steps, success, message)` (an optimiser on `model`) under
    the robust `loss`: the outer reweighting rounds of the module docstring (plain `solve` for
    "l2"). Returns what `solve` does, the history and steps summed over the rounds."""
    if loss == "l2":
        return solve(u0)
    u, history, steps = np.asarray(u0, dtype=np.float64), [], 0
    success, message = False, "reweighting limit reached"
    for rounds in range(1, MAX_REWEIGHTS + 1):
        if _set_weights(model, loss, scale, u) <= WEIGHT_TOLERANCE and rounds > 1:
            success, message = True, f"{message}; weights settled after {rounds - 1} rounds"
            break
        u, part, k, success, message = solve(u)
        history += part
        steps += k
        if not success:
            break
    # The last round's weights stay: the covariance is computed on them.
    return u, history, steps, success, message
