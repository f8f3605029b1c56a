"""Applied cable tensions as functions of time (`TensionProfile` and its subclasses).

A profile is an `eqx.Module`: its arrays (tension values, sample times) are pytree leaves, so a
batch of profiles is one profile whose leaves carry a leading batch axis (`_profile_batch`),
and `tip_trajectory_fn` differentiates through them. Known discontinuities of T(t) or its slope
are `jump_times`, handed to the step-size controller so the solver steps onto them.
"""

from __future__ import annotations

import abc
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model import Robot


def _check_values(name: str, values, n_cables: int | None = None) -> jax.Array:
    v = np.asarray(values, dtype=np.float64)
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name}: tensions must be finite, got {v}")
    if np.any(v < 0):
        raise ValueError(f"{name}: tensions must be >= 0 (cables cannot push), got {v}")
    if n_cables is not None and v.shape[-1:] != (n_cables,):
        raise ValueError(f"{name}: expected {n_cables} tensions (one per cable), got shape "
                         f"{v.shape}")
    return jnp.asarray(v)


def _check_time(name: str, value) -> float:
    """A static time field (s) as a float: finite (a NaN or infinite time never comes)."""
    try:
        t = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number of seconds, got {value!r}") from None
    if not np.isfinite(t):
        raise ValueError(f"{name} must be a finite number of seconds, got {value!r}")
    return t


class TensionProfile(eqx.Module):
    """Applied cable tensions at the base as a function of time: `profile(t)` -> (C,) N.

    Subclasses: `ConstantTension`, `StepTension`, `RampTension`, `SampledTension`,
    `FunctionTension`. `jump_times` lists times (s) where T(t) or its slope is discontinuous.
    """

    @abc.abstractmethod
    def __call__(self, t) -> jax.Array:
        """Tensions (C,) N at time `t` (s, a scalar)."""

    @property
    @abc.abstractmethod
    def n_cables(self) -> int:
        """Number of cables C."""

    @property
    def jump_times(self) -> tuple[float, ...]:
        return ()


class ConstantTension(TensionProfile):
    """T(t) = `values` (C,) N."""

    values: jax.Array

    def __init__(self, values):
        self.values = _check_values("ConstantTension", np.atleast_1d(values))

    def __call__(self, t):
        return self.values

    @property
    def n_cables(self):
        return self.values.shape[0]


class StepTension(TensionProfile):
    """T(t) = `before` for t < `time`, `values` for t >= `time` (N, s). The paper's steps are
    `StepTension([5, 0, 0])` (at t = 0, from zero)."""

    values: jax.Array
    before: jax.Array
    time: float = eqx.field(static=True)

    def __init__(self, values, time: float = 0.0, before=None):
        self.values = _check_values("StepTension", np.atleast_1d(values))
        b = np.zeros(self.values.shape) if before is None else np.atleast_1d(before)
        self.before = _check_values("StepTension.before", b, self.values.shape[0])
        self.time = _check_time("StepTension: time", time)

    def __call__(self, t):
        return jnp.where(t >= self.time, self.values, self.before)

    @property
    def n_cables(self):
        return self.values.shape[0]

    @property
    def jump_times(self):
        return (self.time,)


class RampTension(TensionProfile):
    """Linear ramp from `initial` at `start` to `values` at `start + duration` (N, s), constant
    before and after."""

    values: jax.Array
    initial: jax.Array
    start: float = eqx.field(static=True)
    duration: float = eqx.field(static=True)

    def __init__(self, values, duration: float, start: float = 0.0, initial=None):
        self.values = _check_values("RampTension", np.atleast_1d(values))
        b = np.zeros(self.values.shape) if initial is None else np.atleast_1d(initial)
        self.initial = _check_values("RampTension.initial", b, self.values.shape[0])
        self.start = _check_time("RampTension: start", start)
        self.duration = _check_time("RampTension: duration", duration)
        if not self.duration > 0:
            raise ValueError(f"RampTension: duration must be > 0 s, got {duration}")

    def __call__(self, t):
        frac = jnp.clip((t - self.start) / self.duration, 0.0, 1.0)
        return self.initial + frac * (self.values - self.initial)

    @property
    def n_cables(self):
        return self.values.shape[0]

    @property
    def jump_times(self):
        return (self.start, self.start + self.duration)


class SampledTension(TensionProfile):
    """Piecewise-linear interpolation of samples `values` (K, C) N at increasing `times` (K,) s,
    held constant outside [times[0], times[-1]]."""

    times: jax.Array
    values: jax.Array

    def __init__(self, times, values):
        t = np.asarray(times, dtype=np.float64)
        v = np.asarray(values, dtype=np.float64)
        if t.ndim != 1 or t.size < 1 or not np.all(np.isfinite(t)):
            raise ValueError("SampledTension: times must be a finite 1-D array")
        if np.any(np.diff(t) <= 0):
            raise ValueError("SampledTension: times must be strictly increasing")
        if v.ndim == 1:
            v = v[:, None]
        if v.shape[0] != t.size:
            raise ValueError(f"SampledTension: values must have shape (K, C) with K = {t.size} "
                             f"samples, got {v.shape}")
        self.times = jnp.asarray(t)
        self.values = _check_values("SampledTension", v)

    def __call__(self, t):
        return jax.vmap(lambda col: jnp.interp(t, self.times, col), in_axes=1)(self.values)

    @property
    def n_cables(self):
        return self.values.shape[1]

    @property
    def jump_times(self):
        return tuple(float(x) for x in np.asarray(self.times))


class FunctionTension(TensionProfile):
    """Any JAX-traceable `fn(t) -> (C,)` N, finite and >= 0 (cables cannot push: `simulate`
    rejects a negative or NaN value at an output time); list kinks or jumps of `fn` in `jumps`
    (s) so the solver steps onto them."""

    fn: Callable = eqx.field(static=True)
    cables: int = eqx.field(static=True)
    jumps: tuple[float, ...] = eqx.field(static=True)

    def __init__(self, fn: Callable, n_cables: int, jumps=()):
        if not callable(fn):
            raise ValueError("FunctionTension: fn must be callable, t -> tensions (C,)")
        self.fn = fn
        self.cables = int(n_cables)
        self.jumps = tuple(_check_time("FunctionTension: jumps", x) for x in jumps)
        out = jax.eval_shape(fn, jnp.zeros(()))
        if getattr(out, "shape", None) != (self.cables,):
            raise ValueError(f"FunctionTension: fn(t) must return shape ({self.cables},), got "
                             f"{getattr(out, 'shape', type(out))}")

    def __call__(self, t):
        return jnp.asarray(self.fn(t), dtype=jnp.float64)

    @property
    def n_cables(self):
        return self.cables

    @property
    def jump_times(self):
        return self.jumps


def as_profile(robot: Robot, tensions) -> TensionProfile:
    """The `TensionProfile` meant by the `tensions` argument of `simulate` and
    `tip_trajectory_fn`.

    **Arguments:**
    - `robot`: the robot (its number of cables C is checked).
    - `tensions`: a `TensionProfile` (returned as is), a JAX-traceable callable t -> (C,) N
      (a `FunctionTension`), or constant tensions (C,) N (a `ConstantTension`).

    **Returns:** the profile; `ValueError` if it does not give C tensions.
    """
    if isinstance(tensions, TensionProfile):
        profile = tensions
    elif callable(tensions):
        profile = FunctionTension(tensions, robot.n_cables)
    else:
        profile = ConstantTension(tensions)
    if profile.n_cables != robot.n_cables:
        raise ValueError(f"tensions: the robot has {robot.n_cables} cables, the profile gives "
                         f"{profile.n_cables}")
    return profile
