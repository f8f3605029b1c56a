"""Inputs of sweeps and paths: grids and paths of tensions, loading-unloading cycles, and the
friction bound of every step of a path or sample of a batch."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from .._model import Robot, friction_sign
from .._validation import check_friction_factors, check_positive_int, check_tension_batch, is_tracer


def tension_grid(*values) -> np.ndarray:
    """Every combination of per-cable tension values, (prod(len), C) N.

    `values[j]` is a 1-D array (or a scalar) of tensions for cable j; the last cable varies
    fastest, so `result.reshape(len(v0), len(v1), ..., C)` recovers the grid ("ij" indexing).
    """
    if not values:
        raise ValueError("tension_grid: give one array of tensions per cable")
    axes = [np.atleast_1d(np.asarray(v, dtype=np.float64)) for v in values]
    for j, a in enumerate(axes):
        if a.ndim != 1 or a.size == 0:
            raise ValueError(f"tension_grid: cable {j + 1} needs a non-empty 1-D array")
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.reshape(-1) for m in mesh], axis=-1)


def tension_path(robot: Robot, cable: int, start: float, stop: float, steps: int,
                 base=None) -> np.ndarray:
    """Tensions (steps, C) N: cable `cable` (1-based) from `start` to `stop`, the others at `base`
    (C,) (default 0; the swept cable's entry of `base` is ignored)."""
    steps = check_positive_int("steps", steps)
    c = robot.n_cables
    if isinstance(cable, bool) or not isinstance(cable, (int, np.integer)) or not 1 <= cable <= c:
        raise ValueError(f"cable must be in 1..{c} (the robot has {c} cables), got {cable!r}")
    for name, v in (("start", start), ("stop", stop)):
        if not math.isfinite(float(v)) or float(v) < 0:
            raise ValueError(f"{name} tension must be finite and >= 0 N, got {v}")
    path = np.zeros((steps, c)) if base is None else np.tile(
        check_tension_batch(robot, np.asarray(base, dtype=float)[None], "base"), (steps, 1))
    path[:, cable - 1] = np.linspace(float(start), float(stop), steps)
    return path


def cycle_path(robot: Robot, cable: int, start: float, stop: float, steps: int, base=None):
    """A loading-unloading cycle: `steps` tensions from start up to stop on the "loading"
    friction bound, then the same tensions back down on the "unloading" bound.

    **Returns:** `(tensions (2 steps, C), friction list of 2 steps labels)`. The turning tension
    appears twice, once on each friction bound. `steps` >= 2 (a branch of one tension is no
    cycle; `cr-jax sweep` asks the same).
    """
    if check_positive_int("steps", steps) < 2:
        raise ValueError(f"a cycle needs steps >= 2 per branch, got {steps!r}")
    if float(stop) <= float(start):
        raise ValueError(f"a cycle needs stop > start, got start={start}, stop={stop}")
    up = tension_path(robot, cable, start, stop, steps, base)
    return np.concatenate([up, up[::-1]]), ["loading"] * steps + ["unloading"] * steps


def _factor_array(friction) -> np.ndarray:
    try:
        f = np.asarray(friction, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"friction: expected a mode, a list of modes or numbers, got "
                         f"{friction!r}") from err
    check_friction_factors(f)
    return f


def per_step_friction(robot: Robot, friction, steps: int):
    """Friction factors (K, N-1, C) for K steps (of a path) or samples (of a batch).

    `friction` is one friction bound for all ("loading" | "unloading" | "none", a factor s in
    [-1, 1], or an (N-1, C) array of factors) or one per step: a list of K mode names, K factors
    (K,), or (K, N-1, C). numpy out, or jax when `friction` is traced.
    """
    shape = (robot.n_disks - 1, robot.n_cables)
    if isinstance(friction, str):
        return np.broadcast_to(friction_sign(robot, friction), (steps, *shape))
    if isinstance(friction, (list, tuple)) and friction and all(
            isinstance(f, str) for f in friction):
        if len(friction) != steps:
            raise ValueError(f"friction: got {len(friction)} modes for a path of {steps} steps")
        return np.stack([friction_sign(robot, f) for f in friction])
    f = friction if is_tracer(friction) else _factor_array(friction)
    if f.ndim == 1:
        if f.shape[0] != steps:
            raise ValueError(f"friction: got {f.shape[0]} factors for a path of {steps} steps")
        f = f[:, None, None]
    elif f.ndim != 0 and f.shape not in (shape, (steps, *shape)):
        raise ValueError(f"friction array: expected shape (), ({steps},), {shape} or "
                         f"({steps}, {shape[0]}, {shape[1]}), got {f.shape}")
    return (jnp if is_tracer(f) else np).broadcast_to(f, (steps, *shape))
