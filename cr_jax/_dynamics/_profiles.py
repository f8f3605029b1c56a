"""Inputs at the cable bases as functions of time: applied tensions (`TensionProfile`) and motor
displacements (`DisplacementProfile`).

The five shapes (constant, step, ramp, sampled, a JAX function) are written once, as the
abstract bases `ConstantProfile`, `StepProfile`, `RampProfile`, `SampledProfile` and
`FunctionProfile`; each concrete class is one of them with an input kind (`InputKind`: what the
values are, their unit and whether they must be >= 0). Tensions are checked to be >= 0 (cables
cannot push), displacements may have either sign (negative = paid out).

A profile is an `eqx.Module`: its arrays (values, sample times) are pytree leaves, so a batch of
profiles is one profile whose leaves carry a leading batch axis (`_profile_batch`), and
`tip_trajectory_fn` differentiates through them. Known discontinuities of the input or its
slope are `jump_times`, handed to the step-size controller so the solver steps onto them.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model import Robot


class InputKind(NamedTuple):
    """What a profile's values are: `quantity` (plural noun, for messages), `unit` and
    `non_negative` (values < 0 rejected, with `reason`)."""

    quantity: str
    unit: str
    non_negative: bool
    reason: str = ""


#: Applied base tensions, N, >= 0.
TENSION = InputKind("tensions", "N", True, "cables cannot push")
#: Base displacements of the motors, m, positive = pulled in, any sign.
DISPLACEMENT = InputKind("displacements", "m", False)


def check_values(name: str, values, kind: InputKind, n_cables: int | None = None) -> jax.Array:
    """`values` as float64, finite, >= 0 if `kind` asks for it, with `n_cables` columns."""
    v = np.asarray(values, dtype=np.float64)
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name}: {kind.quantity} must be finite, got {v}")
    if kind.non_negative and np.any(v < 0):
        raise ValueError(f"{name}: {kind.quantity} must be >= 0 ({kind.reason}), got {v}")
    if n_cables is not None and v.shape[-1:] != (n_cables,):
        raise ValueError(f"{name}: expected {n_cables} {kind.quantity} (one per cable), got "
                         f"shape {v.shape}")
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


class InputProfile(eqx.Module):
    """An input at the cable bases as a function of time: `profile(t)` -> (C,) values of the
    class's `kind` (`TensionProfile`: N; `DisplacementProfile`: m). `jump_times` lists times
    (s) where the input or its slope is discontinuous."""

    @property
    @abc.abstractmethod
    def kind(self) -> InputKind:
        """What the values are (a class constant of `TensionProfile`, `DisplacementProfile`)."""

    @abc.abstractmethod
    def __call__(self, t) -> jax.Array:
        """Values (C,) at time `t` (s, a scalar)."""

    @property
    @abc.abstractmethod
    def n_cables(self) -> int:
        """Number of cables C."""

    @property
    def jump_times(self) -> tuple[float, ...]:
        return ()


class TensionProfile(InputProfile):
    """Applied cable tensions at the base as a function of time: `profile(t)` -> (C,) N.

    Subclasses: `ConstantTension`, `StepTension`, `RampTension`, `SampledTension`,
    `FunctionTension`. `jump_times` lists times (s) where T(t) or its slope is discontinuous.
    """

    kind = TENSION


class DisplacementProfile(InputProfile):
    """Base displacements of the cables as a function of time: `profile(t)` -> (C,) m,
    positive = pulled in by the motor since the straight robot at zero input, negative = paid
    out (`simulate` of `Displacements`).

    Subclasses: `ConstantDisplacement`, `StepDisplacement`, `RampDisplacement`,
    `SampledDisplacement`, `FunctionDisplacement` (the same shapes as the tension profiles).
    """

    kind = DISPLACEMENT


class ConstantProfile(InputProfile):
    """u(t) = `values` (C,)."""

    values: jax.Array

    def __init__(self, values):
        self.values = check_values(type(self).__name__, np.atleast_1d(values), self.kind)

    def __call__(self, t):
        return self.values

    @property
    def n_cables(self):
        return self.values.shape[0]


class StepProfile(InputProfile):
    """u(t) = `before` (default 0) for t < `time`, `values` for t >= `time` (s)."""

    values: jax.Array
    before: jax.Array
    time: float = eqx.field(static=True)

    def __init__(self, values, time: float = 0.0, before=None):
        name = type(self).__name__
        self.values = check_values(name, np.atleast_1d(values), self.kind)
        b = np.zeros(self.values.shape) if before is None else np.atleast_1d(before)
        self.before = check_values(f"{name}.before", b, self.kind, self.values.shape[0])
        self.time = _check_time(f"{name}: time", time)

    def __call__(self, t):
        return jnp.where(t >= self.time, self.values, self.before)

    @property
    def n_cables(self):
        return self.values.shape[0]

    @property
    def jump_times(self):
        return (self.time,)


class RampProfile(InputProfile):
    """Linear ramp from `initial` (default 0) at `start` to `values` at `start + duration` (s),
    constant before and after."""

    values: jax.Array
    initial: jax.Array
    start: float = eqx.field(static=True)
    duration: float = eqx.field(static=True)

    def __init__(self, values, duration: float, start: float = 0.0, initial=None):
        name = type(self).__name__
        self.values = check_values(name, np.atleast_1d(values), self.kind)
        b = np.zeros(self.values.shape) if initial is None else np.atleast_1d(initial)
        self.initial = check_values(f"{name}.initial", b, self.kind, self.values.shape[0])
        self.start = _check_time(f"{name}: start", start)
        self.duration = _check_time(f"{name}: duration", duration)
        if not self.duration > 0:
            raise ValueError(f"{name}: duration must be > 0 s, got {duration}")

    def __call__(self, t):
        frac = jnp.clip((t - self.start) / self.duration, 0.0, 1.0)
        return self.initial + frac * (self.values - self.initial)

    @property
    def n_cables(self):
        return self.values.shape[0]

    @property
    def jump_times(self):
        return (self.start, self.start + self.duration)


class SampledProfile(InputProfile):
    """Piecewise-linear interpolation of samples `values` (K, C) at increasing `times` (K,) s,
    held constant outside [times[0], times[-1]]."""

    times: jax.Array
    values: jax.Array

    def __init__(self, times, values):
        name = type(self).__name__
        t = np.asarray(times, dtype=np.float64)
        v = np.asarray(values, dtype=np.float64)
        if t.ndim != 1 or t.size < 1 or not np.all(np.isfinite(t)):
            raise ValueError(f"{name}: times must be a finite 1-D array")
        if np.any(np.diff(t) <= 0):
            raise ValueError(f"{name}: times must be strictly increasing")
        if v.ndim == 1:
            v = v[:, None]
        if v.shape[0] != t.size:
            raise ValueError(f"{name}: values must have shape (K, C) with K = {t.size} "
                             f"samples, got {v.shape}")
        self.times = jnp.asarray(t)
        self.values = check_values(name, v, self.kind)

    def __call__(self, t):
        return jax.vmap(lambda col: jnp.interp(t, self.times, col), in_axes=1)(self.values)

    @property
    def n_cables(self):
        return self.values.shape[1]

    @property
    def jump_times(self):
        return tuple(float(x) for x in np.asarray(self.times))


class FunctionProfile(InputProfile):
    """Any JAX-traceable `fn(t) -> (C,)`; list kinks or jumps of `fn` in `jumps` (s) so the
    solver steps onto them. Its values are checked at the output times before integrating."""

    fn: Callable = eqx.field(static=True)
    cables: int = eqx.field(static=True)
    jumps: tuple[float, ...] = eqx.field(static=True)

    def __init__(self, fn: Callable, n_cables: int, jumps=()):
        name = type(self).__name__
        if not callable(fn):
            raise ValueError(f"{name}: fn must be callable, t -> {self.kind.quantity} (C,)")
        self.fn = fn
        self.cables = int(n_cables)
        self.jumps = tuple(_check_time(f"{name}: jumps", x) for x in jumps)
        out = jax.eval_shape(fn, jnp.zeros(()))
        if getattr(out, "shape", None) != (self.cables,):
            raise ValueError(f"{name}: fn(t) must return shape ({self.cables},), got "
                             f"{getattr(out, 'shape', type(out))}")

    def __call__(self, t):
        return jnp.asarray(self.fn(t), dtype=jnp.float64)

    @property
    def n_cables(self):
        return self.cables

    @property
    def jump_times(self):
        return self.jumps


class ConstantTension(ConstantProfile, TensionProfile):
    """T(t) = `values` (C,) N."""


class StepTension(StepProfile, TensionProfile):
    """T(t) = `before` for t < `time`, `values` for t >= `time` (N, s). The paper's steps are
    `StepTension([5, 0, 0])` (at t = 0, from zero)."""


class RampTension(RampProfile, TensionProfile):
    """Linear ramp from `initial` at `start` to `values` at `start + duration` (N, s), constant
    before and after."""


class SampledTension(SampledProfile, TensionProfile):
    """Piecewise-linear interpolation of samples `values` (K, C) N at increasing `times` (K,) s,
    held constant outside [times[0], times[-1]]."""


class FunctionTension(FunctionProfile, TensionProfile):
    """Any JAX-traceable `fn(t) -> (C,)` N, finite and >= 0 (cables cannot push: `simulate`
    rejects a negative or NaN value at an output time); list kinks or jumps of `fn` in `jumps`
    (s) so the solver steps onto them."""


class ConstantDisplacement(ConstantProfile, DisplacementProfile):
    """Δ(t) = `values` (C,) m (positive = pulled in)."""


class StepDisplacement(StepProfile, DisplacementProfile):
    """Δ(t) = `before` (default 0) for t < `time`, `values` for t >= `time` (m, s)."""


class RampDisplacement(RampProfile, DisplacementProfile):
    """Linear ramp of the displacements from `initial` (default 0) at `start` to `values` at
    `start + duration` (m, s), constant before and after."""


class SampledDisplacement(SampledProfile, DisplacementProfile):
    """Piecewise-linear interpolation of displacement samples `values` (K, C) m at increasing
    `times` (K,) s, held constant outside [times[0], times[-1]]."""


class FunctionDisplacement(FunctionProfile, DisplacementProfile):
    """Any JAX-traceable `fn(t) -> (C,)` m, finite (checked at the output times); list kinks
    or jumps of `fn` in `jumps` (s) so the solver steps onto them."""


#: The (constant, function) profile classes of each input kind, for `as_input_profile`.
_CLASSES = {TENSION: (TensionProfile, ConstantTension, FunctionTension),
            DISPLACEMENT: (DisplacementProfile, ConstantDisplacement, FunctionDisplacement)}


def profile_classes(kind: InputKind) -> tuple[type, type, type]:
    """(base, constant, function) profile classes of an input kind, e.g. (`TensionProfile`,
    `ConstantTension`, `FunctionTension`)."""
    return _CLASSES[kind]


def as_input_profile(robot: Robot, values, kind: InputKind) -> InputProfile:
    """The profile of `kind` meant by an input argument: a profile of that kind (returned as
    is), a JAX-traceable callable t -> (C,) (a function profile) or constant values (C,); a
    `ValueError` if it is of another kind or does not give C values."""
    base, constant, function = _CLASSES[kind]
    if isinstance(values, InputProfile):
        if not isinstance(values, base):
            raise ValueError(f"{kind.quantity}: expected a {base.__name__}, got a "
                             f"{type(values).__name__}")
        profile = values
    elif callable(values):
        profile = function(values, robot.n_cables)
    else:
        profile = constant(values)
    if profile.n_cables != robot.n_cables:
        raise ValueError(f"{kind.quantity}: the robot has {robot.n_cables} cables, the profile "
                         f"gives {profile.n_cables}")
    return profile


def as_profile(robot: Robot, tensions) -> TensionProfile:
    """The `TensionProfile` meant by the `tensions` argument of `simulate` and
    `tip_trajectory_fn`.

    **Arguments:**
    - `robot`: the robot (its number of cables C is checked).
    - `tensions`: a `TensionProfile` (returned as is), a JAX-traceable callable t -> (C,) N
      (a `FunctionTension`), or constant tensions (C,) N (a `ConstantTension`).

    **Returns:** the profile; `ValueError` if it does not give C tensions.
    """
    return as_input_profile(robot, tensions, TENSION)
