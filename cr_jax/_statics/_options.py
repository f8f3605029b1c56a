"""The settings of the statics solver as one options object, `StaticsSolver` (in the manner of
diffrax's and optimistix's solvers: settings are fields, checked once when it is made).

Every entry point that solves statics (`solve_statics`, the sweeps, continuation, the Jacobians,
inverse statics, modal analysis, identification) takes `solver=StaticsSolver(...)`.
"""

from __future__ import annotations

import math
from typing import final

import equinox as eqx
import jax
import numpy as np

from .._validation import is_tracer

_INT32_MAX = int(np.iinfo(np.int32).max)


def _python_scalar(x):
    """A concrete 0-d array as its Python value; anything else unchanged."""
    if isinstance(x, (np.ndarray, jax.Array)) and not is_tracer(x) and x.ndim == 0:
        return x.item()
    return x


def _as_float64(x):
    # numpy scalars are arrays to `eqx.filter_jit`, so the settings are traced (changing them
    # does not recompile); a Python float would be a static argument. Anything that is not a
    # number is kept as given, for `__check_init__` to reject with a clear message.
    x = _python_scalar(x)
    real = isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)
    return np.float64(x) if real else x


def _as_int32(x):
    x = _python_scalar(x)
    whole = isinstance(x, (int, np.integer)) and not isinstance(x, bool)
    return np.int32(x) if whole and abs(int(x)) <= _INT32_MAX else x


def _shown(x) -> str:
    return repr(x.item() if isinstance(x, np.generic) else x)


@final
class StaticsSolver(eqx.Module):
    """Settings of the globalised quasi-Newton statics solver.

    **Arguments:**
    - `atol` N m per rad, `rtol` (1): the solve stops when max|Q| <= atol + rtol · max|K q|,
      with Q (the generalized static force) and K q (its elastic part) scaled to N m per radian
      of subsegment bend or twist. Both >= 0, not both 0.
    - `max_steps`: the step limit of the whole solve (quasi-Newton steps and, after them, the
      iterations of the continuation fallback), an integer >= 1; a solve that reaches it
      reports `status` 1.
    - `max_step` rad: the largest change of bend or twist of any subsegment in one step, > 0.
    - `continuation`: when the quasi-Newton solve fails, solve again by load continuation from
      the straight robot, each stage a quasi-Newton solve (True, the default; it has the steps
      the quasi-Newton solve left of `max_steps`), or report the failure at once (False).
      A failed continuation reports `status` 5 and the load fraction it reached.
    - `min_hole_gap` (1): a converged shape in which consecutive holes of a cable are closer
      than this fraction of the subsegment length (neighbouring disks would collide), or whose
      backbone passes through itself, reports `status` 6; in [0, 1), 0 turns the check off.

    The values are stored as numpy scalars (float64, int32): JAX traces them as data, so a
    solve with other settings reuses the compiled program, and a `StaticsSolver` can be passed
    into a jitted function as an argument (a pytree of five scalars). Invalid settings raise
    `ValueError` when it is made.
    """

    atol: float = eqx.field(default=1e-12, converter=_as_float64)
    rtol: float = eqx.field(default=1e-10, converter=_as_float64)
    max_steps: int = eqx.field(default=200, converter=_as_int32)
    max_step: float = eqx.field(default=0.5, converter=_as_float64)
    continuation: bool = eqx.field(default=True, static=True)
    min_hole_gap: float = eqx.field(default=0.1, converter=_as_float64)

    def __check_init__(self):
        for name, low in (("atol", ">= 0"), ("rtol", ">= 0"), ("max_step", "> 0")):
            value = getattr(self, name)
            if is_tracer(value):
                continue
            if not isinstance(value, np.float64) or not math.isfinite(value) or (
                    value < 0 if low == ">= 0" else value <= 0):
                raise ValueError(f"StaticsSolver: {name} must be a finite number {low}, "
                                 f"got {_shown(value)}")
        if not any(map(is_tracer, (self.atol, self.rtol))) and self.atol == self.rtol == 0:
            raise ValueError("StaticsSolver: atol and rtol cannot both be 0 (the solve could "
                             "never stop)")
        gap = self.min_hole_gap
        if not is_tracer(gap) and not (isinstance(gap, np.float64) and 0 <= gap < 1):
            raise ValueError(f"StaticsSolver: min_hole_gap must be a number in [0, 1), "
                             f"got {_shown(gap)}")
        if not isinstance(self.continuation, bool):
            raise ValueError(f"StaticsSolver: continuation must be True or False, "
                             f"got {self.continuation!r}")
        steps = self.max_steps
        if not is_tracer(steps) and not (isinstance(steps, np.int32) and steps >= 1):
            raise ValueError(f"StaticsSolver: max_steps must be an integer in 1..{_INT32_MAX}, "
                             f"got {_shown(steps)}")


def resolve_solver(solver: StaticsSolver | None = None) -> StaticsSolver:
    """The solver settings of a call: `solver`, or `StaticsSolver()` for None; anything else
    is a one-line `ValueError`."""
    if solver is None:
        # Making a StaticsSolver runs its converters and checks: the default is made once.
        return DEFAULT_SOLVER
    if not isinstance(solver, StaticsSolver):
        raise ValueError(f"solver must be a StaticsSolver, got {type(solver).__name__}")
    return solver


#: `StaticsSolver()`, shared by every call that gives no solver settings.
DEFAULT_SOLVER = StaticsSolver()
