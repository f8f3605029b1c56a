"""`fit_recording`: identify a motor-driven robot from a mocap recording of its tip (one
quasi-static sequence), by Levenberg-Marquardt on the exact Jacobian of the marker positions
(implicit derivatives of every row's equilibrium, `_predict.py`)."""

from __future__ import annotations

import math
import time

import jax.numpy as jnp
import numpy as np

from .._io import OpenCRRecording
from .._status import CODES, optimiser_status
from .._workflows import (
    MAX_LOG_FACTOR,
    FitOptions,
    ParameterSpec,
    at_bound,
    covariance,
    levenberg_marquardt,
)
from ._parameters import (
    DEFAULT_RECORDING_PARAMETERS,
    PRETENSION_FLOOR,
    RecordingModel,
    quantities,
    recording_blocks,
)
from ._predict import FIT_ROW_SOLVER, recording_jacobian, recording_markers
from ._result import RecordingFit, estimates


class _Objective:
    """Residuals (R, 3) m, Jacobian (R, 3, P) and convergence (R,) of the fit rows for unknowns
    u (what `levenberg_marquardt` calls)."""

    def __init__(self, model, chosen, history, measured, rows, translation0):
        self.model, self.chosen, self.history = model, tuple(chosen), jnp.asarray(history)
        self.measured, self.rows = np.asarray(measured), np.asarray(rows)
        self.translation0 = jnp.asarray(translation0)
        self.specs = [(f"{b.name}.{label}", ParameterSpec(None, unit, "scale" if b.log
                                                          else "offset",
                                                          lower=_lower(model, b, label)))
                      for b in chosen for label, unit in zip(b.labels, b.units)]
        self.evaluations = 0

    def markers(self, u):
        return recording_markers(self.model, self.chosen, u, self.translation0, self.history,
                                 self.rows, FIT_ROW_SOLVER)

    def __call__(self, u):
        markers, x, ok = self.markers(u)
        self.evaluations += 1

        def jacobian():
            return recording_jacobian(self.model, self.chosen, u, self.translation0, self.history,
                                self.rows, x)

        return markers - self.measured[self.rows], jacobian, ok


#: The fit stops where its next Gauss-Newton step is shorter than this many standard errors of
#: the estimate: on real data the last steps of a long crawl, each costing a Jacobian,
#: change the estimate by far less than its interval.
RESOLUTION = 0.1


def _lower(model: RecordingModel, block, label) -> float:
    """The lower bound of an unknown: the pre-tension's x = start + u stops at
    −`PRETENSION_FLOOR` (there T is 0 in effect and flat in x), the others are free."""
    if block.name != "pretension":
        return -math.inf
    first = int(np.flatnonzero(np.asarray(model.cable_segment) == int(label) - 1)[0])
    return -float(model.pretension[first]) - PRETENSION_FLOOR


def _start(objective: _Objective, start):
    """The unknowns u0 (P,) and camera translation (3,) m (None: to be found) to start from."""
    u0 = np.zeros(len(objective.specs))
    if start is None:
        return u0, None
    previous = dict(zip(start.labels, start.unknowns))
    for k, (label, _) in enumerate(objective.specs):
        u0[k] = previous.get(label, 0.0)
    return u0, np.asarray(start.translation0)


def fit_recording(
    model: RecordingModel,
    recording: OpenCRRecording,
    train,
    params=DEFAULT_RECORDING_PARAMETERS,
    *,
    stride: int = 1,
    start: RecordingFit | None = None,
    options: FitOptions | None = None,
) -> RecordingFit:
    """Identify `model`'s parameters from the rows `train` of a recording.

    **Arguments:**
    - `model`: a `RecordingModel` (robot, segments, starting values, friction model).
    - `recording`: the whole history in time order (an `OpenCRRecording`: displacements (K, C)
      m, marker positions (K, 3) m); the friction states run over all of it.
    - `train`: the rows fitted (bool (K,) or indices); `stride`: fit every `stride`-th of them.
    - `params`: names of `RECORDING_PARAMETERS`.
    - `start`: a previous fit to start from (its unknowns where the labels agree, and its
      camera translation; e.g. a friction-free fit before adding friction).
    - `options`: `FitOptions` (its `max_steps`, `tol` and `verbose`; method "lm").

    **Returns:** a `RecordingFit` (values with 95 % intervals, correlations, train RMSE).
    """
    options = options or FitOptions()
    if options.method != "lm" or options.loss != "l2":
        raise ValueError("fit_recording: only FitOptions(method='lm', loss='l2') is supported")
    if not (isinstance(stride, int) and stride >= 1):
        raise ValueError(f"fit_recording: stride must be an integer >= 1, got {stride!r}")
    chosen = recording_blocks(model, list(params))
    train = np.arange(len(recording.time))[train]
    fit_rows = train[::stride]
    history, measured = recording.displacements, recording.tip
    clock = time.perf_counter()
    objective = _Objective(model, chosen, history, measured, fit_rows, np.zeros(3))
    u0, translation0 = _start(objective, start)
    if translation0 is None:
        first, _, ok = objective.markers(u0)
        if not ok.all():
            raise ValueError(f"fit_recording: the statics fail at the start for rows "
                             f"{fit_rows[~ok].tolist()[:10]}")
        translation0 = np.mean(measured[fit_rows] - np.asarray(first), axis=0)
    objective = _Objective(model, chosen, history, measured, fit_rows, translation0)
    p = len(objective.specs)
    u, cost, steps, success, message = levenberg_marquardt(
        objective, u0, options.steps, options.tol, options.verbose, RESOLUTION)
    res, jac, ok = objective(u)
    seconds = time.perf_counter() - clock
    r, j = res.reshape(-1), jac().reshape(-1, p)
    sigma2 = float(r @ r) / max(r.size - p, 1)
    cov_u, poorly = covariance(j, sigma2)
    values = estimates(model, chosen, u, translation0, cov_u)
    status = optimiser_status(success)
    if not ok.all():
        status, message = (CODES["statics_failed"],
                           f"{int((~ok).sum())} train rows did not converge at the fit")
    elif bound := at_bound(objective.specs, u):
        status = CODES["bound_reached"]
        message = (f"{bound} stopped at the bound of the fit (a factor e^±{MAX_LOG_FACTOR:g} "
                   "from the start): the data do not bound them")
    return RecordingFit(
        model=model, params=tuple(params), unknowns=u, translation0=translation0,
        labels=tuple(n for n, _ in objective.specs), **values, poorly_determined=poorly,
        sigma=math.sqrt(sigma2), cost_history=np.asarray(cost), num_steps=int(steps),
        evaluations=objective.evaluations, status=status,
        message=message, seconds=seconds, fit_rows=fit_rows,
        quantities=quantities(model, chosen, jnp.asarray(u), jnp.asarray(translation0)))
