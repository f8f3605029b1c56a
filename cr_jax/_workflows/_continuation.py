"""Continuation: equilibria along an ordered tension path, each warm-started from the previous
one (`lax.scan` over blocks of `block_size` steps; one compilation for any path length).

The friction bound may change along the path: `hysteresis_loop` raises one cable's tension on
the "loading" bound (s = -1) and lowers it on the "unloading" bound (s = +1). Quasi-static
friction only gives these two bounds; at the turning point the shape jumps from one to the other
(in reality the cable sticks while the tension changes between the bounds; the bound model does
not resolve that part of the path). A solve that does not converge keeps its residual and
`status`, and the next one starts from the last converged equilibrium instead.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._batching import Progress, concatenate, progress_enabled
from .._model import ExternalLoad, Robot, check_robot
from .._statics import StaticsSolver, resolve_solver, solve_tensioned
from .._validation import (
    any_tracer,
    check_configuration,
    check_friction_iterations,
    check_positive_int,
    check_tension_batch,
)
from ._paths import cycle_path, per_step_friction
from ._sweep import SweepResult

DEFAULT_BLOCK = 64


def _continuation_scan(robot, tensions, s, q0, load, iterations, solver):
    """Warm-started solves along `tensions` (K, C) with factors `s` (K, N-1, C) from `q0`."""

    def body(q, xs):
        t, s_k = xs
        sol = solve_tensioned(robot, t, s_k, iterations, load, q, solver, False)
        # Continue from the last converged equilibrium if this one failed.
        return jnp.where(sol.status == 0, sol.q, q), sol

    return jax.lax.scan(body, q0, (tensions, s))


_continuation_scan_compiled = eqx.filter_jit(_continuation_scan)


def _padded(block: np.ndarray, size: int) -> np.ndarray:
    """`block` (k, ...) padded to `size` rows by repeating its last row."""
    extra = size - block.shape[0]
    return block if extra == 0 else np.concatenate([block, np.repeat(block[-1:], extra, axis=0)])


def continuation(
    robot: Robot, tensions, *, friction_bound="loading", friction_iterations: int | None = None,
    load: ExternalLoad | None = None, q0=None, solver: StaticsSolver | None = None,
    block_size: int = DEFAULT_BLOCK, progress: bool | None = None,
) -> SweepResult:
    """Equilibria along an ordered tension path (K, C) N, each warm-started from the previous one.

    **Arguments:**
    - `friction_bound`: the friction bound (as in `solve_statics`) for the whole path, or one per
      step: a list of K mode names, K factors (K,), or (K, N-1, C). Use "loading" while tensions
      increase and "unloading" while they decrease (see `hysteresis_loop`).
    - `friction_iterations`, `load`, `solver` (a `StaticsSolver`): as in `solve_statics`.
    - `q0`: start of the first solve ((N, 3) or a `StaticsSolution`); default the straight pose.
    - `block_size`: steps per compiled `lax.scan` (the last block is padded with the final
      tension); `progress`: progress bar on stderr (default: for K >= 20,000).

    Runs eagerly (host loop over compiled blocks, not traceable).

    **Returns:** a `SweepResult` in path order.
    """
    check_robot(robot)
    iterations = check_friction_iterations(friction_iterations)
    solver = resolve_solver(solver)
    q_start = check_configuration(robot, q0)
    if q_start is None:
        q_start = jnp.zeros((robot.n_disks, 3))
    if any_tracer(tensions, q_start, robot, load, friction_bound, solver):
        raise ValueError("continuation runs eagerly (a host loop over compiled blocks); to "
                         "differentiate along a path, lax.scan over solve_statics yourself")
    t = check_tension_batch(robot, tensions)
    s = np.asarray(per_step_friction(robot, friction_bound, t.shape[0]), dtype=np.float64)
    block = check_positive_int("block_size", block_size)
    n = t.shape[0]
    bar = Progress(n, "continuation", progress_enabled(progress, n))
    q = q_start
    parts = []
    for k in range(-(-n // block)):
        tb = _padded(t[k * block:(k + 1) * block], block)
        sb = _padded(s[k * block:(k + 1) * block], block)
        q, sol = _continuation_scan_compiled(robot, jnp.asarray(tb), jnp.asarray(sb), q, load,
                                             iterations, solver)
        parts.append(jax.tree_util.tree_map(np.asarray, sol))
        bar.update(min((k + 1) * block, n))
    return SweepResult(t, s.mean(axis=(1, 2)), concatenate(parts, n))


def hysteresis_loop(robot: Robot, cable: int, stop: float, steps: int, *, start: float = 0.0,
                    base=None, friction_iterations: int | None = None,
                    solver: StaticsSolver | None = None, progress: bool | None = None
                    ) -> SweepResult:
    """Loading (tension of `cable` (0-based) from `start` up to `stop` N, "loading" bound, the
    other cables at `base` (C,) N, default 0) then unloading (back down, "unloading" bound), by
    `continuation` from straight: 2 x `steps` equilibria (`steps` >= 2);
    `friction_iterations`, `solver`, `progress` as there."""
    path, modes = cycle_path(robot, cable, start, stop, steps, base)
    return continuation(robot, path, friction_bound=modes, friction_iterations=friction_iterations,
                        solver=solver, progress=progress)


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
