"""Batches of independent static equilibria: `sweep_statics` over tensions (B, C),
`sweep_statics_displacement` over base displacements (B, C) and `sweep_grid` over every
combination of per-cable tensions, and their result, `SweepResult` (also what `continuation`
returns).

Each equilibrium starts from the straight pose; the batch is evaluated by `vmap` in chunks of
`chunk_size` (every chunk has the same shape, the last one is padded, so one compilation serves
any B and memory stays bounded). A progress bar goes to stderr for long sweeps. Nothing is
hidden: a solve that did not converge keeps its residual and `status`.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._batching import chunked_map
from .._model import FRICTION_MODES, ExternalLoad, Robot, check_robot, friction_sign
from .._statics import (
    STATUS_MESSAGES,
    DisplacementSolution,
    StaticsSolution,
    StaticsSolver,
    pretension_argument,
    resolve_solver,
    solve_statics,
    solve_statics_displacement,
)
from .._validation import (
    any_tracer,
    check_displacement_batch,
    check_friction_iterations,
    check_tension_batch,
)
from ._paths import tension_grid

DEFAULT_CHUNK = 256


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
      (B,) quasi-Newton steps (also `iterations`); `status` (B,): the codes of
      `StaticsSolution.status` (0 converged, 1 step limit, 2 non-finite, 3 invalid input,
      4 restart limit); `converged` (B,); `tip_position` (B, 3) m; `tip_rotation` (B, 3, 3).
    - `displacements` (B, C) m: the base displacements of a displacement sweep
      (`sweep_statics_displacement`; None otherwise). There `tensions` are the tensions solved
      for, `solutions` is a batched `DisplacementSolution`, and `slack` (B, C) bool, `gap`
      (B, C) m and `elongation` (B, C) m are its fields (None for a tension sweep).
    """

    tensions: jax.Array
    friction: jax.Array
    solutions: StaticsSolution | DisplacementSolution
    displacements: jax.Array | None = None

    q = _of_solutions("q", "(B, N, 3): (β [1/m], γ [1/m], ε [rad]) per subsegment.")
    disk_positions = _of_solutions("disk_positions", "(B, N, 3) m, base frame.")
    disk_rotations = _of_solutions("disk_rotations", "(B, N, 3, 3), base frame.")
    segment_tensions = _of_solutions("segment_tensions", "(B, N, C) N.")
    residual = _of_solutions("residual", "(B,) max |Q|, N m per rad.")
    num_steps = _of_solutions("num_steps", "(B,) quasi-Newton steps.")
    iterations = _of_solutions("num_steps", "(B,) quasi-Newton steps (older name of num_steps).")
    status = _of_solutions("status", "(B,) codes of `StaticsSolution.status` (0 converged).")
    converged = _of_solutions("converged", "(B,) status == 0.")
    tip_position = _of_solutions("tip_position", "(B, 3) m.")
    tip_rotation = _of_solutions("tip_rotation", "(B, 3, 3).")

    slack = property(lambda self: self._of_displacement("slack"),
                     doc="(B, C) bool: slack cables (a displacement sweep; else None).")
    gap = property(lambda self: self._of_displacement("gap"),
                   doc="(B, C) m: spare unstretched cable (a displacement sweep; else None).")
    elongation = property(lambda self: self._of_displacement("elongation"),
                          doc="(B, C) m: cable stretch (a displacement sweep; else None).")

    def _of_displacement(self, name: str):
        return None if self.displacements is None else getattr(self.solutions, name)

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
            text += f", {bad} not ({STATUS_MESSAGES[worst]})"
        return text + f"; max residual {float(np.max(np.asarray(self.residual))):.2e} N m"


def _solve_batch(robot, tensions, s, load, iterations, solver):
    def one(t):
        return solve_statics(robot, t, friction=s, friction_iterations=iterations, load=load,
                             solver=solver, throw=False)

    return jax.vmap(one)(tensions)


def _solve_displacement_batch(robot, displacements, s, load, iterations, solver, pretension):
    def one(d):
        return solve_statics_displacement(robot, d, friction=s, friction_iterations=iterations,
                                          pretension=pretension, load=load, solver=solver,
                                          throw=False)

    return jax.vmap(one)(displacements)


_solve_batch_compiled = eqx.filter_jit(_solve_batch)
_solve_displacement_batch_compiled = eqx.filter_jit(_solve_displacement_batch)


def _batch_solve(solve, compiled, check, robot, inputs, s, options, chunk_size, progress,
                 workers):
    """A sweep's `solve(robot, inputs (B, C), s, *options)`: one `vmap` when anything is
    traced, else the batch `check`ed and solved by `compiled` (the same, jitted) in chunks.

    **Returns:** `(inputs, solutions, friction (B,))`, the friction factor of each row the
    mean of `s` (`SweepResult.friction`)."""
    if any_tracer(inputs, robot, s, options):
        x = jnp.asarray(inputs, dtype=jnp.float64)
        mean = jnp.mean(jnp.asarray(s, dtype=jnp.float64))
        return x, solve(robot, x, s, *options), jnp.full(x.shape[0], mean)
    x = check(robot, inputs)
    s_arr = jnp.asarray(s, dtype=jnp.float64)
    sol = chunked_map(lambda chunk: compiled(robot, chunk, s_arr, *options), x, chunk_size,
                      progress, "sweep", workers)
    return x, sol, np.full(x.shape[0], float(np.mean(np.asarray(s))))


def sweep_statics(
    robot: Robot, tensions, *, friction="loading", friction_iterations: int | None = None,
    load: ExternalLoad | None = None, solver: StaticsSolver | None = None,
    chunk_size: int = DEFAULT_CHUNK, workers: int | None = None, progress: bool | None = None,
) -> SweepResult:
    """Independent static equilibria for a batch of tensions (B, C) N, each from the straight pose.

    **Arguments:**
    - `friction`: the friction bound, as in `solve_statics` ("loading" | "unloading" | "none",
      a factor s in [-1, 1] or an (N-1, C) array), the same for the whole batch (use
      `continuation` for a path whose bound changes).
    - `friction_iterations`, `load`, `solver` (a `StaticsSolver`): as in `solve_statics`,
      shared by the batch.
    - `chunk_size`: equilibria per `vmap` call (memory ~ chunk_size; one compilation per size).
    - `workers`: chunks solved at once on a single CPU device, one per core (default: the
      cores this process may use; 1 on GPUs and with several devices); the results do not
      depend on it.
    - `progress`: progress bar on stderr (default: for B >= 20,000).

    Under `jax.jit`/`vmap`/`grad` (traced tensions, robot or load) the whole batch is one
    `vmap`, without chunks.

    **Returns:** a `SweepResult` (numpy-backed when called eagerly).
    """
    check_robot(robot)
    options = (load, check_friction_iterations(friction_iterations), resolve_solver(solver))
    t, sol, s = _batch_solve(_solve_batch, _solve_batch_compiled, check_tension_batch, robot,
                             tensions, friction_sign(robot, friction), options, chunk_size,
                             progress, workers)
    return SweepResult(t, s, sol)


def sweep_statics_displacement(
    robot: Robot, displacements, *, friction="loading", friction_iterations: int | None = None,
    pretension=None, load: ExternalLoad | None = None, solver: StaticsSolver | None = None,
    chunk_size: int = DEFAULT_CHUNK, workers: int | None = None, progress: bool | None = None,
) -> SweepResult:
    """Independent displacement-controlled equilibria for a batch of base displacements
    (B, C) m (positive = pulled in), each from the straight pose with the pre-tension: the
    batched `solve_statics_displacement`.

    **Arguments:** `friction`, `friction_iterations`, `pretension` (None, a scalar or (C,) N),
    `load`, `solver`: as in `solve_statics_displacement`, shared by the batch; `chunk_size`,
    `workers`, `progress`: as in `sweep_statics` (chunks are split across local devices the
    same way).

    **Returns:** a `SweepResult` with `displacements` (B, C) m, the solved `tensions` (B, C) N,
    `slack`, `gap`, `elongation` (B, C) and, per row, `q`, `status`, `num_steps`, ...
    (`solutions` is a batched `DisplacementSolution`). Rows that did not converge keep their
    `status` (nothing is raised).
    """
    check_robot(robot)
    options = (load, check_friction_iterations(friction_iterations), resolve_solver(solver),
               pretension_argument(robot, pretension))
    d, sol, s = _batch_solve(_solve_displacement_batch, _solve_displacement_batch_compiled,
                             check_displacement_batch, robot, displacements,
                             friction_sign(robot, friction), options, chunk_size, progress,
                             workers)
    return SweepResult(sol.tensions, s, sol, d)


def sweep_grid(robot: Robot, *values, **kwargs) -> tuple[SweepResult, tuple[int, ...]]:
    """`sweep_statics` over `tension_grid(*values)` (one array of tensions per cable, N);
    `kwargs` go to `sweep_statics` (`friction`, `friction_iterations`, `load`, `solver`,
    `chunk_size`, `workers`, `progress`).

    **Returns:** `(result, grid_shape)`; reshape any field with
    `field.reshape(grid_shape + field.shape[1:])`.
    """
    grid = tension_grid(*values)
    if grid.shape[1] != robot.n_cables:
        raise ValueError(f"sweep_grid: give {robot.n_cables} arrays (one per cable), "
                         f"got {grid.shape[1]}")
    shape = tuple(np.atleast_1d(np.asarray(v)).size for v in values)
    return sweep_statics(robot, grid, **kwargs), shape


def tip_bend_angles(result: SweepResult) -> np.ndarray:
    """Signed bend (B,) deg of the tip axis in the x0-z0 plane (positive toward +x0), unwrapped
    along the disks, so a robot curled past 180 deg reads more than 180. Monotonic in the
    tension of a cable in that plane, unlike the tip coordinates."""
    r = np.asarray(result.disk_rotations)  # (B, N, 3, 3)
    angles = np.arctan2(r[:, :, 0, 2], r[:, :, 2, 2])
    angles = np.concatenate([np.zeros((angles.shape[0], 1)), angles], axis=1)
    return np.degrees(np.unwrap(angles, axis=1)[:, -1])
