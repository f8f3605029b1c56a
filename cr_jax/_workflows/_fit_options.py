"""The settings of an identification as one options object, `FitOptions` (in the manner of
diffrax's and optimistix's solvers and of `StaticsSolver`: settings are fields with defaults,
checked once when it is made): the optimiser and its tolerances, the loss, the noise model and
how the data are read. `fit_parameters(..., options=FitOptions(...))` takes it; what is
modelled (friction iterations, pre-tension) and how each statics solve runs (`StaticsSolver`)
stay keywords of `fit_parameters`, as in the other entry points.
"""

from __future__ import annotations

import math
from typing import Literal

import equinox as eqx
import numpy as np

from ._fit_robust import check_loss

FIT_METHODS = ("lm", "adam")
#: The default tension noise (N) of measured tensions used as data, and the position noise (m)
#: a tension noise is weighed against when `noise_std` is not given.
DEFAULT_TENSION_NOISE = 0.05
REFERENCE_POSITION_NOISE = 1e-4


def _real(x):
    """A real number (Python or numpy, not bool) as a Python float; anything else unchanged,
    for `__check_init__` to reject with a clear message."""
    real = isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(
        x, (bool, np.bool_))
    return float(x) if real else x


def _whole(x):
    """A whole number (Python or numpy, not bool) as a Python int; anything else unchanged."""
    whole = isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))
    return int(x) if whole else x


def _flag(x):
    return bool(x) if isinstance(x, np.bool_) else x


def _check_number(name: str, value, *, optional: bool, zero: bool = False) -> None:
    """`value` is a finite float > 0 (>= 0 with `zero`), or None when `optional`."""
    if value is None and optional:
        return
    if not (isinstance(value, float) and math.isfinite(value)
            and (value >= 0 if zero else value > 0)):
        bound = ">= 0" if zero else "> 0"
        raise ValueError(f"FitOptions: {name} must be a finite number {bound}"
                         f"{' or None' if optional else ''}, got {value!r}")


class FitOptions(eqx.Module):
    """Settings of `fit_parameters`: the optimiser, the loss, the noise model and the data.

    **Arguments:**
    - `method`: "lm" (Levenberg-Marquardt with Marquardt scaling, the default) or "adam"
      (optax, on the gradient Jᵀr).
    - `max_steps`: the optimiser's step limit per reweighting round of a robust loss, an
      integer >= 1; None (the default): 50 for "lm", 500 for "adam". The statics solves have
      their own (`StaticsSolver.max_steps`).
    - `tol` (>= 0, default 1e-8): stop when the largest change of an unknown in one step is
      below it, in the unknowns' units: the log-factor of a positive parameter (1), rad for a
      rotation, mm for an offset or translation.
    - `learning_rate` (> 0, default 0.02): Adam's step size, in the same units as `tol`.
    - `loss`: "l2" (default), "huber" or "cauchy", on each marker's error length (m), with
      `loss_scale` m (> 0; required for the robust losses, none for "l2"; e.g. 3-5 x the
      marker noise). Markers beyond `FIT_FLAG_MULTIPLE` x the scale are reported as flagged.
    - `noise_std` m (> 0, optional): the known measurement noise per coordinate; a fitted
      noise estimate above 3 x it warns of a model mismatch.
    - `tension_noise` N (> 0, default 0.05): the noise of measured tensions used as data
      (displacement inputs with tensions): a tension row is (T_model - T_meas) x noise_std /
      tension_noise, with noise_std 0.1 mm when not given.
    - `allow_missing`: accept data with missing markers (`Measurements.present`); they are left
      out of the fit (default False: such data are refused).
    - `history`: the rows are one quasi-static sequence in time order (`solve_statics_history`:
      each contact's friction carried from row to row, the first row's friction label its
      initial state); fits `mu`, `presliding_length`, `stick_fraction` and stiffnesses
      (default False: the rows are independent equilibria).
    - `verbose`: print the cost after each step (LM) or every 25 steps (Adam).

    Invalid settings raise a one-line `ValueError` when it is made.
    """

    method: Literal["lm", "adam"] = eqx.field(default="lm", static=True)
    max_steps: int | None = eqx.field(default=None, converter=_whole)
    tol: float = eqx.field(default=1e-8, converter=_real)
    learning_rate: float = eqx.field(default=0.02, converter=_real)
    loss: Literal["l2", "huber", "cauchy"] = eqx.field(default="l2", static=True)
    loss_scale: float | None = eqx.field(default=None, converter=_real)
    noise_std: float | None = eqx.field(default=None, converter=_real)
    tension_noise: float = eqx.field(default=DEFAULT_TENSION_NOISE, converter=_real)
    allow_missing: bool = eqx.field(default=False, converter=_flag)
    history: bool = eqx.field(default=False, converter=_flag)
    verbose: bool = eqx.field(default=False, converter=_flag)

    def __check_init__(self):
        if self.method not in FIT_METHODS:
            raise ValueError(f"FitOptions: method must be 'lm' or 'adam', got {self.method!r}")
        steps = self.max_steps
        if steps is not None and not (type(steps) is int and steps >= 1):
            raise ValueError(f"FitOptions: max_steps must be an integer >= 1 or None, "
                             f"got {steps!r}")
        _check_number("tol", self.tol, optional=False, zero=True)
        _check_number("learning_rate", self.learning_rate, optional=False)
        check_loss(self.loss, self.loss_scale)
        _check_number("noise_std (m)", self.noise_std, optional=True)
        _check_number("tension_noise (N)", self.tension_noise, optional=False)
        for name in ("allow_missing", "history", "verbose"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"FitOptions: {name} must be True or False, "
                                 f"got {getattr(self, name)!r}")

    @property
    def steps(self) -> int:
        """`max_steps`, or the method's default when it is None."""
        if self.max_steps is not None:
            return self.max_steps
        return 50 if self.method == "lm" else 500

    @property
    def tension_weight(self) -> float:
        """The factor (m per N) from a tension error to a position-equivalent row."""
        return (self.noise_std or REFERENCE_POSITION_NOISE) / self.tension_noise


#: `FitOptions()`, shared by every fit that gives no options.
DEFAULT_FIT_OPTIONS = FitOptions()
