"""Batches of independent static equilibria: `sweep_statics` over tensions or base
displacements (B, C) and `sweep_grid` over every combination of per-cable tensions, and their
result, `SweepResult` (also what `continuation` returns).

Each equilibrium starts from the straight pose; the batch is evaluated by `vmap` in chunks of
`Batching.chunk_size` (every chunk has the same shape, the last one is padded, so one
compilation serves any B and memory stays bounded). A progress bar goes to stderr for long
sweeps. Nothing is hidden: a solve that did not converge keeps its residual and `status`.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._batching import as_batching, chunked_map
from .._inputs import Displacements, as_inputs
from .._model import FRICTION_MODES, ExternalLoad, Robot, check_robot, friction_sign
from .._statics import (
    CONTINUATION,
    QUASI_NEWTON,
    RETRY_STATUSES,
    StaticsSolution,
    StaticsSolver,
    check_converged,
    pretension_argument,
    resolve_solver,
    solve_displaced,
    solve_tensioned,
    warn_if_overconstrained,
)
from .._status import status_message
from .._validation import (
    any_tracer,
    check_displacement_batch,
    check_friction_iterations,
    check_tension_batch,
)
from ._paths import tension_grid

#: Members per compiled call of a sweep (`Batching.chunk_size` None) of tensions, and of
#: displacements. Under `vmap` a chunk's loop runs as long as its slowest member needs, and the
#: displacement solve's Jacobian rebuilds and damped steps run for the whole chunk whenever
#: one member takes them: small chunks confine both (docs/guide/performance.md).
DEFAULT_CHUNK, DISPLACEMENT_CHUNK = 256, 16


def _of_solutions(name: str, doc: str) -> property:
    """A read-only view of the field `name` of the batched `StaticsSolution`."""
    return property(lambda self: getattr(self.solutions, name), doc=doc)


class SweepResult(eqx.Module):
    """Equilibria of a sweep or a path, B of them (leading axis of every array).

    - `tensions` (B, C) N: applied base tensions.
    - `friction` (B,): friction factor s of each equilibrium (the bound: -1 loading, +1
      unloading, 0 none; for a custom (N-1, C) friction array, its mean).
    - `solutions`: the equilibria as one batched `StaticsSolution`, whose fields and properties
      the result also has: `q` (B, N, 3); `disk_positions` (B, N, 3) m; `disk_rotations`
      (B, N, 3, 3); `segment_tensions` (B, N, C) N; `residual` (B,) N m per rad; `num_steps`
      (B,) quasi-Newton steps; `status` (B,): the codes of `StaticsSolution.status`
      (0 converged, 1 step limit, 2 non-finite, 3 invalid input, 4 restart limit, ...);
      `success` (B,); `tip_position` (B, 3) m; `tip_rotation` (B, 3, 3).
    - `displacements` (B, C) m: the base displacements of a sweep over `Displacements` (None
      otherwise). There `tensions` are the tensions solved for, and `slack` (B, C) bool, `gap`
      (B, C) m and `elongation` (B, C) m are the solutions' fields (None for a tension sweep).
    """

    tensions: jax.Array
    friction: jax.Array
    solutions: StaticsSolution
    displacements: jax.Array | None = None

    q = _of_solutions("q", "(B, N, 3): (β [1/m], γ [1/m], ε [rad]) per subsegment.")
    disk_positions = _of_solutions("disk_positions", "(B, N, 3) m, base frame.")
    disk_rotations = _of_solutions("disk_rotations", "(B, N, 3, 3), base frame.")
    segment_tensions = _of_solutions("segment_tensions", "(B, N, C) N.")
    residual = _of_solutions("residual", "(B,) max |Q|, N m per rad.")
    num_steps = _of_solutions("num_steps", "(B,) quasi-Newton steps.")
    status = _of_solutions("status", "(B,) codes of `StaticsSolution.status` (0 converged).")
    success = _of_solutions("success", "(B,) status == 0.")
    tip_position = _of_solutions("tip_position", "(B, 3) m.")
    tip_rotation = _of_solutions("tip_rotation", "(B, 3, 3).")

    slack = _of_solutions("slack", "(B, C) bool: slack cables (a displacement sweep; else None).")
    gap = _of_solutions(
        "gap", "(B, C) m: spare unstretched cable (a displacement sweep; else None)."
    )
    elongation = _of_solutions(
        "elongation", "(B, C) m: cable stretch (a displacement sweep; else None)."
    )

    def __len__(self) -> int:
        return int(self.tensions.shape[0])

    @property
    def friction_labels(self) -> list[str]:
        """'loading' / 'unloading' / 'none' per equilibrium ('custom' for other factors)."""
        names = {v: k for k, v in FRICTION_MODES.items()}
        return [names.get(float(s), "custom") for s in np.asarray(self.friction)]

    def solution(self, index: int) -> StaticsSolution:
        """Equilibrium `index` as a `StaticsSolution`."""
        return jax.tree_util.tree_map(lambda x: x[index], self.solutions)

    def summary(self) -> str:
        """One line: count, converged count, worst residual."""
        status = np.asarray(self.status)
        bad = int(np.sum(status != 0))
        text = f"{len(self)} equilibria, {len(self) - bad} converged"
        if bad:
            worst = int(np.max(status))
            text += f", {bad} not ({status_message(worst)})"
        return text + f"; max residual {float(np.max(np.asarray(self.residual))):.2e} N m"


#: Members per compiled call of the continuation that a sweep runs for the members whose
#: quasi-Newton solve failed (under `vmap` every member of a call pays for the slowest).
RETRY_CHUNK = 8


def _solve_batch(robot, tensions, s, load, iterations, solver, pretension, phases=None,
                 budgets=None):
    """`vmap` of the solve over the inputs `tensions` (B, C); `phases` as in
    `solve_with_fallback` (None: both, traced); `budgets` (B,) the members' step limits (None:
    the solver's)."""
    def one(x, budget):
        settings = solver if budget is None else eqx.tree_at(lambda r: r.max_steps, solver,
                                                             budget)
        if pretension is None:
            return solve_tensioned(robot, x, s, iterations, load, None, settings, False, phases)
        return solve_displaced(robot, x, pretension, s, iterations, load, None, settings, False,
                               phases)

    return jax.vmap(one)(tensions, budgets)


_solve_batch_compiled = eqx.filter_jit(_solve_batch)


def _batch_solve(robot, inputs, s, options, check, batching):
    """A sweep's solve of `inputs` (B, C) with `options` (load, friction iterations, solver,
    pretension or None): one `vmap` when anything is traced, else the batch `check`ed and
    solved in compiled chunks (`Batching`).

    **Returns:** `(inputs, solutions, friction (B,))`, the friction factor of each row the
    mean of `s` (`SweepResult.friction`)."""
    if any_tracer(inputs, robot, s, options):
        x = jnp.asarray(inputs, dtype=jnp.float64)
        mean = jnp.mean(jnp.asarray(s, dtype=jnp.float64))
        return x, _solve_batch(robot, x, s, *options), jnp.full(x.shape[0], mean)
    x = check(robot, inputs)
    s_arr = jnp.asarray(s, dtype=jnp.float64)
    sol = chunked_map(
        lambda chunk: _solve_batch_compiled(robot, chunk, s_arr, *options, QUASI_NEWTON),
        x,
        batching.chunk(DEFAULT_CHUNK if options[3] is None else DISPLACEMENT_CHUNK),
        batching.progress,
        "sweep",
        batching.workers,
    )
    return x, _continue_failed(robot, x, s_arr, options, sol, batching), np.full(
        x.shape[0], float(np.mean(np.asarray(s))))


def _continue_failed(robot, x, s, options, sol, batching):
    """The load continuation for the members of a sweep whose quasi-Newton solve `sol` failed
    (as an eager `solve_statics` runs it: from straight, with the steps left), in calls of
    `RETRY_CHUNK` members, so that the others do not pay for it; `sol` with those rows
    replaced (their steps summed)."""
    solver = options[2]
    max_steps = int(solver.max_steps)
    steps = np.asarray(sol.num_steps)
    rows = np.flatnonzero(np.isin(np.asarray(sol.status), RETRY_STATUSES) & (steps < max_steps))
    if not solver.continuation or rows.size == 0:
        return sol
    retry = chunked_map(
        lambda chunk: _solve_batch_compiled(robot, chunk[0], s, *options, CONTINUATION,
                                            chunk[1]),
        (x[rows], (max_steps - steps[rows]).astype(np.int32)),
        RETRY_CHUNK,
        False,
        "sweep",
        batching.workers,
    )
    retry = eqx.tree_at(lambda r: r.num_steps, retry, retry.num_steps + steps[rows])

    def put(first, again):
        merged = np.array(first, copy=True)
        merged[rows] = again
        return merged

    return jax.tree_util.tree_map(put, sol, retry)


def sweep_statics(
    robot: Robot,
    inputs,
    *,
    friction_bound="loading",
    friction_iterations: int | None = None,
    load: ExternalLoad | None = None,
    solver: StaticsSolver | None = None,
    batching=None,
    throw: bool = True,
) -> SweepResult:
    """Independent static equilibria for a batch of inputs, each from the straight pose (with
    the pre-tension): `Tensions` (B, C) N (a plain array means tensions) or `Displacements`
    (B, C) m with one pre-tension (None, a scalar or (C,) N) for the batch.

    **Arguments:**
    - `friction_bound`: as in `solve_statics` ("loading" | "unloading" | "none", a factor s in
      [-1, 1] or an (N-1, C) array), the same for the whole batch (use `continuation` for a
      path whose bound changes).
    - `friction_iterations`, `load`, `solver` (a `StaticsSolver`): as in `solve_statics`,
      shared by the batch.
    - `batching`: a `Batching` (chunk size, default 256; workers; progress bar, default for
      B >= 20,000).
    - `throw`: raise `NonConvergenceError` if any equilibrium did not converge; False keeps
      every row with its `status` and residual.

    Under `jax.jit`/`vmap`/`grad` (traced inputs, robot or load) the whole batch is one
    `vmap`, without chunks.

    **Returns:** a `SweepResult` (numpy-backed when called eagerly); under `Displacements`
    with `displacements` (B, C) m, the solved `tensions` (B, C) N and `slack`, `gap`,
    `elongation` (B, C).
    """
    check_robot(robot)
    inputs, batching = as_inputs(inputs, "sweep_statics"), as_batching(batching)
    displaced = isinstance(inputs, Displacements)
    pretension = pretension_argument(robot, inputs.pretension) if displaced else None
    options = (
        load,
        check_friction_iterations(friction_iterations),
        resolve_solver(solver),
        pretension,
    )
    check = check_displacement_batch if displaced else check_tension_batch
    x, sol, s = _batch_solve(
        robot, inputs.values, friction_sign(robot, friction_bound), options, check, batching
    )
    if displaced and not any_tracer(x):
        warn_if_overconstrained(robot, sol, "sweep_statics")
    result = SweepResult(sol.tensions, s, sol, x) if displaced else SweepResult(x, s, sol)
    return check_converged(result, sol, "sweep_statics") if throw else result


def sweep_grid(robot: Robot, *values, friction_bound="loading",
               friction_iterations: int | None = None, load: ExternalLoad | None = None,
               solver: StaticsSolver | None = None, batching=None,
               throw: bool = True) -> tuple[SweepResult, tuple[int, ...]]:
    """`sweep_statics` over `tension_grid(*values)` (one array of tensions per cable, N); the
    other arguments as there.

    **Returns:** `(result, grid_shape)`; reshape any field with
    `field.reshape(grid_shape + field.shape[1:])`.
    """
    grid = tension_grid(*values)
    if grid.shape[1] != robot.n_cables:
        raise ValueError(
            f"sweep_grid: give {robot.n_cables} arrays (one per cable), got {grid.shape[1]}"
        )
    shape = tuple(np.atleast_1d(np.asarray(v)).size for v in values)
    result = sweep_statics(robot, grid, friction_bound=friction_bound,
                           friction_iterations=friction_iterations, load=load, solver=solver,
                           batching=batching, throw=throw)
    return result, shape


def tip_bend_angles(result: SweepResult) -> np.ndarray:
    """Signed bend (B,) deg of the tip axis in the x0-z0 plane (positive toward +x0), unwrapped
    along the disks, so a robot curled past 180 deg reads more than 180. Monotonic in the
    tension of a cable in that plane, unlike the tip coordinates."""
    r = np.asarray(result.disk_rotations)  # (B, N, 3, 3)
    angles = np.arctan2(r[:, :, 0, 2], r[:, :, 2, 2])
    angles = np.concatenate([np.zeros((angles.shape[0], 1)), angles], axis=1)
    return np.degrees(np.unwrap(angles, axis=1)[:, -1])
