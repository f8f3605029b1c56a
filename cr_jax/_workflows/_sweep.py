"""Sweeps of static equilibria: batches and grids of tensions (vmap, chunked) and continuation
along a tension path with warm starts (loading then unloading: the friction hysteresis loop).

- `sweep_statics(robot, tensions (B, C))`: independent equilibria, each from the straight pose,
  evaluated by `vmap` in chunks of `chunk_size` (every chunk has the same shape, the last one is
  padded, so one compilation serves any B and memory stays bounded). A progress bar goes to
  stderr for long sweeps.
- `continuation(robot, path (K, C), friction=...)`: equilibria along an ordered path, each solve
  warm-started from the previous equilibrium (`lax.scan` over blocks of `block_size` steps; one
  compilation for any K). The friction mode may change along the path: `hysteresis_loop` raises
  one cable's tension with `friction="loading"` (s = -1) and lowers it with `"unloading"` (s = +1).

Quasi-static friction only gives the two bounds: the loading branch while a tension increases and
the unloading branch while it decreases. At the turning point the shape jumps from one bound to
the other (in reality the cable sticks while the tension changes between the bounds; the bound
model does not resolve that part of the path).

Results are `SweepResult`s: the fields of `StaticsSolution` with a leading batch axis, plus the
tensions and the friction factor of every equilibrium. Nothing is hidden: a solve that did not
converge keeps its residual and `status` (a warm start is then taken from the last converged
equilibrium instead).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._batching import Progress, chunked_map, concatenate, progress_enabled
from .._model import FRICTION_MODES, ExternalLoad, Robot, friction_sign
from .._statics import STATUS_MESSAGES, StaticsSolution, solve_statics
from .._validation import (
    any_tracer,
    check_configuration,
    check_friction_factors,
    check_friction_iterations,
    check_positive_int,
    check_tension_batch,
    is_tracer,
)

DEFAULT_CHUNK = 256
DEFAULT_BLOCK = 64


class SweepResult(eqx.Module):
    """Equilibria of a sweep, B of them (leading axis of every field).

    - `tensions` (B, C) N: applied base tensions.
    - `friction` (B,): friction factor s of each equilibrium (-1 loading, +1 unloading, 0 none;
      for a custom (N-1, C) friction array, its mean).
    - `q` (B, N, 3); `disk_positions` (B, N, 3) m; `disk_rotations` (B, N, 3, 3);
      `segment_tensions` (B, N, C) N — as in `StaticsSolution`.
    - `residual` (B,) N m per rad; `iterations` (B,); `status` (B,): 0 converged, 1 step limit,
      2 non-finite.
    """

    tensions: jax.Array
    friction: jax.Array
    q: jax.Array
    disk_positions: jax.Array
    disk_rotations: jax.Array
    segment_tensions: jax.Array
    residual: jax.Array
    iterations: jax.Array
    status: jax.Array

    @property
    def converged(self) -> jax.Array:
        return self.status == 0

    @property
    def tip_position(self) -> jax.Array:
        """(B, 3) m."""
        return self.disk_positions[:, -1, :]

    @property
    def tip_rotation(self) -> jax.Array:
        """(B, 3, 3)."""
        return self.disk_rotations[:, -1, :, :]

    def __len__(self) -> int:
        return int(self.tensions.shape[0])

    @property
    def friction_labels(self) -> list[str]:
        """'loading' / 'unloading' / 'none' per equilibrium ('custom' for other factors)."""
        names = {v: k for k, v in FRICTION_MODES.items()}
        return [names.get(float(s), "custom") for s in np.asarray(self.friction)]

    def solution(self, index: int) -> StaticsSolution:
        """Equilibrium `index` as a `StaticsSolution`."""
        return StaticsSolution(
            q=self.q[index], disk_positions=self.disk_positions[index],
            disk_rotations=self.disk_rotations[index],
            segment_tensions=self.segment_tensions[index], residual=self.residual[index],
            iterations=self.iterations[index], status=self.status[index],
        )

    def summary(self) -> str:
        """One line: count, converged count, worst residual."""
        status = np.asarray(self.status)
        bad = int(np.sum(status != 0))
        text = f"{len(self)} equilibria, {len(self) - bad} converged"
        if bad:
            worst = int(np.max(status))
            text += f", {bad} not ({STATUS_MESSAGES[worst]})"
        return text + f"; max residual {float(np.max(np.asarray(self.residual))):.2e} N m"


def _friction_scalar(s) -> jax.Array:
    return jnp.mean(jnp.asarray(s, dtype=jnp.float64))


# -- tension grids and paths --------------------------------------------------------------------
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
    """A loading-unloading cycle: `steps` tensions from start up to stop with "loading" friction,
    then the same tensions back down with "unloading".

    **Returns:** `(tensions (2 steps, C), friction list of 2 steps labels)`. The turning tension
    appears twice, once on each friction bound.
    """
    if float(stop) <= float(start):
        raise ValueError(f"a cycle needs stop > start, got start={start}, stop={stop}")
    up = tension_path(robot, cable, start, stop, steps, base)
    return np.concatenate([up, up[::-1]]), ["loading"] * steps + ["unloading"] * steps


# -- batched sweep ------------------------------------------------------------------------------
def _solve_batch(robot, tensions, s, load, iterations):
    def one(t):
        sol = solve_statics(robot, t, friction=s, friction_iterations=iterations, load=load,
                            throw=False)
        return sol

    return jax.vmap(one)(tensions)


_solve_batch_jit = eqx.filter_jit(_solve_batch)


def _result(tensions, friction, sol: StaticsSolution) -> SweepResult:
    return SweepResult(
        tensions=tensions, friction=friction,
        q=sol.q, disk_positions=sol.disk_positions, disk_rotations=sol.disk_rotations,
        segment_tensions=sol.segment_tensions, residual=sol.residual, iterations=sol.iterations,
        status=sol.status,
    )


def sweep_statics(
    robot: Robot,
    tensions,
    *,
    friction="loading",
    friction_iterations: int | None = None,
    load: ExternalLoad | None = None,
    chunk_size: int = DEFAULT_CHUNK,
    progress: bool | None = None,
) -> SweepResult:
    """Independent static equilibria for a batch of tensions (B, C) N, each from the straight pose.

    **Arguments:**
    - `friction`: "loading" | "unloading" | "none", a factor s in [-1, 1] or an (N-1, C) array;
      the same for the whole batch (use `continuation` for a path whose mode changes).
    - `friction_iterations`, `load`: as in `solve_statics` (shared by the batch).
    - `chunk_size`: equilibria per `vmap` call (memory ~ chunk_size; one compilation per size).
    - `progress`: progress bar on stderr (default: for B >= 20,000).

    Under `jax.jit`/`vmap`/`grad` (traced tensions, robot or load) the whole batch is one
    `vmap`, without chunks.

    **Returns:** a `SweepResult` (numpy-backed when called eagerly).
    """
    iterations = check_friction_iterations(friction_iterations)
    s = friction_sign(robot, friction)
    if any_tracer(tensions, robot, load, s):
        t = jnp.asarray(tensions, dtype=jnp.float64)
        sol = _solve_batch(robot, t, s, load, iterations)
        return _result(t, jnp.full(t.shape[0], _friction_scalar(s)), sol)
    if not is_tracer(s):
        check_friction_factors(np.asarray(s))
    t = check_tension_batch(robot, tensions)
    s_arr = jnp.asarray(s, dtype=jnp.float64)
    sol = chunked_map(lambda chunk: _solve_batch_jit(robot, chunk, s_arr, load, iterations),
                      t, chunk_size, progress, "sweep")
    return _result(t, np.full(t.shape[0], float(np.mean(np.asarray(s)))), sol)


def sweep_grid(robot: Robot, *values, **kwargs) -> tuple[SweepResult, tuple[int, ...]]:
    """`sweep_statics` over `tension_grid(*values)`; returns `(result, grid_shape)`.

    Reshape any field with `field.reshape(grid_shape + field.shape[1:])`.
    """
    grid = tension_grid(*values)
    if grid.shape[1] != robot.n_cables:
        raise ValueError(f"sweep_grid: give {robot.n_cables} arrays (one per cable), "
                         f"got {grid.shape[1]}")
    shape = tuple(np.atleast_1d(np.asarray(v)).size for v in values)
    return sweep_statics(robot, grid, **kwargs), shape


# -- continuation -------------------------------------------------------------------------------
def per_step_friction(robot: Robot, friction, steps: int):
    """Friction factors (K, N-1, C) for a path of K steps, from the accepted forms."""
    shape = (robot.n_disks - 1, robot.n_cables)
    if isinstance(friction, str):
        return np.broadcast_to(friction_sign(robot, friction), (steps, *shape))
    if isinstance(friction, (list, tuple)) and friction and all(
            isinstance(f, str) for f in friction):
        if len(friction) != steps:
            raise ValueError(f"friction: got {len(friction)} modes for a path of {steps} steps")
        return np.stack([friction_sign(robot, f) for f in friction])
    if is_tracer(friction):
        f = friction
    else:
        try:
            f = np.asarray(friction, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise ValueError(f"friction: expected a mode, a list of modes or numbers, got "
                             f"{friction!r}") from err
        check_friction_factors(f)
    if f.ndim == 0:
        return jnp.broadcast_to(f, (steps, *shape)) if is_tracer(f) else np.broadcast_to(
            f, (steps, *shape))
    if f.ndim == 1:
        if f.shape[0] != steps:
            raise ValueError(f"friction: got {f.shape[0]} factors for a path of {steps} steps")
        return f[:, None, None] * jnp.ones(shape) if is_tracer(f) else np.broadcast_to(
            f[:, None, None], (steps, *shape))
    if f.shape == shape:
        return jnp.broadcast_to(f, (steps, *shape)) if is_tracer(f) else np.broadcast_to(
            f, (steps, *shape))
    if f.shape == (steps, *shape):
        return f
    raise ValueError(f"friction array: expected shape (), ({steps},), {shape} or "
                     f"({steps}, {shape[0]}, {shape[1]}), got {f.shape}")


def _continuation_scan(robot, tensions, s, q0, load, iterations):
    """Warm-started solves along `tensions` (K, C) with factors `s` (K, N-1, C) from `q0`."""

    def body(q, xs):
        t, s_k = xs
        sol = solve_statics(robot, t, friction=s_k, friction_iterations=iterations, load=load,
                            q0=q, throw=False)
        # Continue from the last converged equilibrium if this one failed.
        return jnp.where(sol.status == 0, sol.q, q), sol

    return jax.lax.scan(body, q0, (tensions, s))


_continuation_scan_jit = eqx.filter_jit(_continuation_scan)


def continuation(
    robot: Robot,
    tensions,
    *,
    friction="loading",
    friction_iterations: int | None = None,
    load: ExternalLoad | None = None,
    q0=None,
    block_size: int = DEFAULT_BLOCK,
    progress: bool | None = None,
) -> SweepResult:
    """Equilibria along an ordered tension path (K, C) N, each warm-started from the previous one.

    **Arguments:**
    - `friction`: one mode / factor / (N-1, C) array for the whole path, or one per step: a list
      of K mode names, K factors (K,), or (K, N-1, C). Use "loading" while tensions increase and
      "unloading" while they decrease (see `hysteresis_loop`).
    - `q0`: start of the first solve ((N, 3) or a `StaticsSolution`); default the straight pose.
    - `block_size`: steps per compiled `lax.scan` (the last block is padded with the final
      tension); `progress`: progress bar on stderr (default: for K >= 20,000).

    Runs eagerly (host loop over compiled blocks, not traceable).

    **Returns:** a `SweepResult` in path order.
    """
    iterations = check_friction_iterations(friction_iterations)
    q_start = check_configuration(robot, q0)
    if q_start is None:
        q_start = jnp.zeros((robot.n_disks, 3))
    if any_tracer(tensions, q_start, robot, load, friction):
        raise ValueError("continuation runs eagerly (a host loop over compiled blocks); to "
                         "differentiate along a path, lax.scan over solve_statics yourself")
    t = check_tension_batch(robot, tensions)
    s = np.asarray(per_step_friction(robot, friction, t.shape[0]), dtype=np.float64)
    block = check_positive_int("block_size", block_size)
    n = t.shape[0]
    bar = Progress(n, "continuation", progress_enabled(progress, n))
    q = q_start
    parts = []
    for k in range(-(-n // block)):
        tb, sb = t[k * block:(k + 1) * block], s[k * block:(k + 1) * block]
        if tb.shape[0] < block:
            extra = block - tb.shape[0]
            tb = np.concatenate([tb, np.repeat(tb[-1:], extra, axis=0)])
            sb = np.concatenate([sb, np.repeat(sb[-1:], extra, axis=0)])
        q, sol = _continuation_scan_jit(robot, jnp.asarray(tb), jnp.asarray(sb), q, load,
                                        iterations)
        parts.append(jax.tree_util.tree_map(np.asarray, sol))
        bar.update(min((k + 1) * block, n))
    return _result(t, s.mean(axis=(1, 2)), concatenate(parts, n))


def hysteresis_loop(robot: Robot, cable: int, stop: float, steps: int, *, start: float = 0.0,
                    base=None, **kwargs) -> SweepResult:
    """Loading (tension of `cable` from start up to stop) then unloading (back down), by
    continuation: 2 x `steps` equilibria on the two friction bounds. kwargs go to
    `continuation`."""
    path, modes = cycle_path(robot, cable, start, stop, steps, base)
    return continuation(robot, path, friction=modes, **kwargs)


def loop_area(tension: np.ndarray, coordinate: np.ndarray, steps: int) -> float:
    """Area enclosed by a cycle of `hysteresis_loop` in the (tension, coordinate) plane, N m.

    The first `steps` points are the loading branch, the rest the unloading branch (reversed
    path); the area is ∫ (unloading - loading) dT by the trapezoidal rule (> 0 when unloading
    bends further, as friction makes it do).
    """
    tension = np.asarray(tension, dtype=float)
    coordinate = np.asarray(coordinate, dtype=float)
    up_t, up_x = tension[:steps], coordinate[:steps]
    down_x = coordinate[steps:][::-1]
    diff = down_x - up_x
    return float(np.sum(0.5 * (diff[1:] + diff[:-1]) * np.diff(up_t)))


def tip_bend_angles(result: SweepResult) -> np.ndarray:
    """Signed bend (B,) deg of the tip axis in the x0-z0 plane (positive toward +x0), unwrapped
    along the disks, so a robot curled past 180 deg reads more than 180. Monotonic in the
    tension of a cable in that plane, unlike the tip coordinates."""
    r = np.asarray(result.disk_rotations)  # (B, N, 3, 3)
    angles = np.arctan2(r[:, :, 0, 2], r[:, :, 2, 2])
    angles = np.concatenate([np.zeros((angles.shape[0], 1)), angles], axis=1)
    return np.degrees(np.unwrap(angles, axis=1)[:, -1])
