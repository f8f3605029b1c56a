"""The result of `fit_recording`, its intervals, and predictions of other rows with it."""

from __future__ import annotations

import math
import re

import numpy as np

from .._io import OpenCRRecording
from .._status import StatusMixin
from ._parameters import RecordingModel, recording_blocks, recording_values
from ._predict import recording_markers, rmse_mm

Z95 = 1.959963984540054


def estimates(model: RecordingModel, chosen, u, translation0, cov_u) -> dict:
    """Reported values (P,), standard errors, 95 % intervals (log scale for positive
    quantities), covariance and correlation of the unknowns u with covariance `cov_u`."""
    values = recording_values(model, chosen, u, translation0)
    slope = np.concatenate([np.asarray(b.steps) * (1.0 if not b.log else 0.0)
                            for b in chosen])
    log = np.concatenate([[b.log] * len(b.labels) for b in chosen])
    std_u = np.sqrt(np.diag(cov_u))
    with np.errstate(invalid="ignore"):  # inf x 0 in the branch np.where does not pick
        std = np.where(log, np.abs(values) * std_u, slope * std_u)
    spread = np.minimum(Z95 * std_u, 700.0)
    with np.errstate(over="ignore", invalid="ignore"):
        low = np.where(log, values * np.exp(-spread), values - Z95 * std)
        high = np.where(log, values * np.exp(spread), values + Z95 * std)
        corr = cov_u / np.outer(std_u, std_u)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    np.fill_diagonal(corr, 1.0)
    units = tuple(unit for b in chosen for unit in b.units)
    return dict(values=values, std=std, ci_low=low, ci_high=high, units=units,
                correlation=corr)


class RecordingFit(StatusMixin):
    """Result of `fit_recording` (SI units).

    - `labels`, `units`, `values`, `std`, `ci_low`, `ci_high` (P,): each fitted unknown
      (`block.label`: segments 1.., cables 0..), its standard error and 95 % interval from the
      Gauss-Newton covariance on all train rows (the rows are treated as independent; they are
      a time series, so the intervals are, if anything, too narrow); `correlation` (P, P);
      `poorly_determined` (P,) bool: not determined by the data (singular direction, or > 100 %
      error on the log scale).
    - `quantities`: the fitted robot, pre-tension, motor zeros, camera transform and marker
      offset (`Quantities`); `sigma` m: the residual noise estimate per coordinate.
    - `cost_history`, `num_steps`, `evaluations`, `status` (a `RESULTS` code: 0, or
      `max_steps_reached`, `bound_reached`, `statics_failed`), `success` (status 0), `result`,
      `message` (what happened, with its details), `seconds` (wall time of the fit,
      compilation included); `fit_rows`: the rows fitted.
    """

    def __init__(self, **fields):
        self.__dict__.update(fields)

    @property
    def robot(self):
        return self.quantities.robot

    def predict(self, recording: OpenCRRecording, rows) -> tuple[np.ndarray, np.ndarray]:
        """Markers (R, 3) m in the camera frame at `rows` of `recording` (the friction states
        run over the whole recording), and whether each row's statics converged (R,)."""
        rows = np.arange(len(recording.time))[rows]
        chosen = tuple(recording_blocks(self.model, list(self.params)))
        markers, _, ok = recording_markers(self.model, chosen, self.unknowns,
                                           self.translation0, recording.displacements, rows)
        return markers, ok

    def parameters(self) -> dict:
        """{label: {value, std, ci95, unit, determined}} for JSON."""
        return {label: dict(value=float(v), std=float(s), ci95=[float(lo), float(hi)],
                            unit=unit, determined=not bool(bad))
                for label, v, s, lo, hi, unit, bad in zip(
                    self.labels, self.values, self.std, self.ci_low, self.ci_high, self.units,
                    self.poorly_determined)}

    def strongest_correlations(self, count: int = 5) -> list[tuple[str, str, float]]:
        """The `count` largest |correlations| between two unknowns."""
        c = np.triu(self.correlation, 1)
        order = np.argsort(-np.abs(c), axis=None)[:count]
        i, j = np.unravel_index(order, c.shape)
        return [(self.labels[a], self.labels[b], float(c[a, b])) for a, b in zip(i, j)]


def pattern_of(label: str) -> str:
    """A row label's pattern: the label without its repetition number and `_hold` suffix
    (`rep2_sseg3_...` -> `sseg3_...`)."""
    label = re.sub(r"^rep\d+_", "", label)
    return re.sub(r"_hold$", "", label)


def pattern_errors(markers, measured, labels, offset=None) -> dict[str, dict]:
    """Per pattern: rows and tip RMSE (mm), after subtracting `offset` (3,) m (e.g. the mean
    offset of the whole file) from the errors."""
    e = np.asarray(markers) - np.asarray(measured)
    if offset is not None:
        e = e - offset
    out: dict[str, list] = {}
    for k, label in enumerate(labels):
        out.setdefault(pattern_of(label), []).append(k)
    return {p: dict(rows=len(idx), rmse_mm=float(1e3 * math.sqrt(np.mean(np.sum(
        e[idx] ** 2, axis=1))))) for p, idx in sorted(out.items())}


def prediction_summary(fit: RecordingFit, recording: OpenCRRecording, rows) -> dict:
    """RMSE (mm) of the fit's prediction at `rows`: OpenCR's convention (mean offset
    removed) and registered (the camera transform fitted on train, no re-alignment), per
    pattern, and the rows whose statics did not converge."""
    rows = np.arange(len(recording.time))[rows]
    markers, ok = fit.predict(recording, rows)
    measured = recording.tip[rows]
    labels = [recording.labels[k] for k in rows]
    offset = np.mean(markers - measured, axis=0)
    return dict(rmse_mm=rmse_mm(markers, measured, mean_offset=True),
                registered_rmse_mm=rmse_mm(markers, measured, mean_offset=False),
                patterns=pattern_errors(markers, measured, labels, offset),
                failed_rows=int(np.sum(~ok)), markers=markers)

