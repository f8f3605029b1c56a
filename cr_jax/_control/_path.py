"""Quasi-static path following with hysteresis compensation (`plan_path`): the tensions, row by
row, that put the tip on a target path under the statics with friction history
(`solve_statics_history`), or the memoryless plan that ignores the history.

The compensated plan solves each row through the history step from the previous row's
equilibrium (`_kernel`). The memoryless plan is inverse statics point by point on the
frictionless robot (μ = 0: its equilibria do not depend on the history, so the same kernel
solves them, with the same objective and bounds). Both are then replayed through the history
statics of the real robot from the same start: for the compensated plan the replay is the
history it planned through; for the memoryless plan it shows the error that friction's memory
makes (the hysteresis error). docs/guide/control.md has the equations and the measured
numbers.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._model import Robot, check_robot, friction_sign, friction_state_from_factor
from .._statics import HistorySolution, solve_statics, solve_statics_history
from .._status import CODES, StatusMixin
from .._validation import as_float64, check_positive_int, check_tensions
from ._kernel import STEP_LIMIT, plan_chunk

#: Rows per compiled chunk: the kernel is one `lax.scan` over this many rows, run chunk after
#: chunk (the last one padded with its final target), so that one compilation serves paths of
#: any length.
CHUNK_ROWS = 8


def as_axes(axes):
    """A list or array of axes as a tuple (anything else is left for `check_axes`)."""
    return tuple(int(a) if isinstance(a, np.integer) else a for a in axes) if isinstance(
        axes, (list, tuple, np.ndarray)) else axes


def check_axes(owner: str, axes) -> None:
    """`axes`: a non-empty tuple of distinct tip coordinates in 0..2 (x, y, z), else a
    one-line `ValueError` naming `owner`."""
    if (not isinstance(axes, tuple) or not axes or len(set(axes)) != len(axes)
            or not all(isinstance(a, int) and not isinstance(a, bool) and 0 <= a <= 2
                       for a in axes)):
        raise ValueError(f"{owner}: axes must be a tuple of distinct tip coordinates in 0..2 "
                         f"(x, y, z), got {axes!r}")


class PathOptions(eqx.Module):
    """Settings of `plan_path`.

    **Arguments:**
    - `tolerance` m: a row is on target when its matched tip coordinates are within this
      distance of the target (> 0; default 10 µm). The planner iterates to a tenth of it.
    - `max_steps`: trials (statics solves) per row at most (>= 3).
    - `regularization` ρ m/N: the objective of a row is ½|P p − p*|² + ½ρ²|T|². It fixes the
      redundancy (C tensions for fewer coordinates; on the paper robot 3 for 2): among the
      tensions that reach the target it picks the lowest (least |T|; one cable is then
      usually slack). It moves the optimum off the target by about ρ²|T|/|J| (~5 nm for
      1 N on the paper robot at the default). > 0.
    - `axes`: the tip coordinates matched (indices into x, y, z of the base frame), distinct;
      default (0, 1), the tip's x and y.
    - `max_tension` N: the upper bound of every tension (the lower is 0); > 0.
    """

    tolerance: float = 1e-5
    max_steps: int = 30
    regularization: float = 1e-5
    axes: tuple[int, ...] = eqx.field(default=(0, 1), converter=as_axes)
    max_tension: float = 20.0

    def __check_init__(self):
        for name in ("tolerance", "regularization", "max_tension"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    math.isfinite(v) and v > 0):
                raise ValueError(f"PathOptions: {name} must be a finite number > 0, got {v!r}")
        if check_positive_int("PathOptions: max_steps", self.max_steps) < 3:
            raise ValueError(f"PathOptions: max_steps must be >= 3, got {self.max_steps}")
        check_axes("PathOptions", self.axes)


class PathPlan(eqx.Module, StatusMixin):
    """Result of `plan_path` for a target path of K rows on A matched coordinates.

    - `tensions` (K, C) N: the planned tensions (0 <= T <= `max_tension`), applied after
      `start` (C,) N, the tensions the robot rests at before the path.
    - `history`: the `HistorySolution` of the replay of `[start; tensions]` (K + 1 rows,
      row 0 the start) through `solve_statics_history` of the robot, friction included.
    - `tip_position` (K, 3) m: the replayed tip of each row; `target` (K, A) m;
      `tip_error` (K,) m: the distance of the replayed tip from the target on the matched
      axes (`axes`).
    - `planned_error` (K,) m: the same distance in the model the plan was made with (the
      history step for a compensated plan, the frictionless statics for a memoryless one).
    - `jacobian` (K, A, C) m/N: d(matched tip)/d(row tensions) of each row at its planned
      tensions, the previous row's state held (the derivative the planner steps with).
    - `steps` (K,): statics solves of each row.
    - `row_status` (K,): a `RESULTS` code per row: 0 on target, `target_out_of_reach` (the
      closest point found), `max_steps_reached`, `statics_failed` (the replay's or the plan's
      solve did not converge); `status` the first row's that is not 0 (else 0), `success`,
      `result`; `message` names the first row off target and its distance.
    - `compensated`: True for the plan through the history, False for the memoryless one.
    """

    tensions: np.ndarray
    start: np.ndarray
    history: HistorySolution
    tip_position: np.ndarray
    target: np.ndarray
    tip_error: np.ndarray
    planned_error: np.ndarray
    jacobian: np.ndarray
    steps: np.ndarray
    row_status: np.ndarray
    status: int
    message: str = eqx.field(static=True)
    axes: tuple[int, ...] = eqx.field(static=True)
    compensated: bool = eqx.field(static=True)

    @property
    def max_error(self) -> float:
        """The largest `tip_error`, m."""
        return float(np.max(self.tip_error))


def _check_target(robot: Robot, target, axes) -> np.ndarray:
    p = as_float64(target, "target")
    if p.ndim != 2 or p.shape[0] < 1 or p.shape[1] != len(axes):
        raise ValueError(f"target: expected shape (K, {len(axes)}) with K >= 1 (one row per "
                         f"path point, one column per matched axis {axes}), got {p.shape}")
    bad = ~np.all(np.isfinite(p), axis=1)
    if bad.any():
        row = int(np.argmax(bad))
        raise ValueError(f"target: row {row} is not finite: {p[row].tolist()}")
    length = float(np.sum(np.asarray(robot.segment_length)))
    far = np.max(np.abs(p))
    if far > 10 * length:
        raise ValueError(f"target: a coordinate of {far:.3g} m is more than 10 robot lengths "
                         f"({length:.3g} m) from the base: wrong units (mm)?")
    return p


def _start_state(robot: Robot, start: np.ndarray, s0):
    """Row 0 as `solve_statics_history` makes it: (q (N, 3), ζ (N-1, C))."""
    sol = solve_statics(robot, start, friction_bound=s0, throw=False)
    if not bool(np.asarray(sol.success)):
        raise ValueError(f"plan_path: the statics at the start tensions {start.tolist()} N do "
                         "not converge")
    return sol.q, friction_state_from_factor(robot, jnp.asarray(s0), sol.q, jnp.asarray(start))


def _run_chunks(robot: Robot, axes, settings, carry, target: np.ndarray):
    """The kernel over `target` (K, A) chunk by chunk; the outputs as numpy, K rows each."""
    k = target.shape[0]
    pad = -k % CHUNK_ROWS
    padded = np.concatenate([target, np.repeat(target[-1:], pad, axis=0)])
    pieces = []
    for first in range(0, padded.shape[0], CHUNK_ROWS):
        carry, out = plan_chunk(robot, axes, settings, carry,
                                jnp.asarray(padded[first:first + CHUNK_ROWS]))
        pieces.append(out)
    return [np.concatenate([np.asarray(p[i]) for p in pieces])[:k] for i in range(len(pieces[0]))]


def _row_status(plan_ok, replay_ok, error, reasons, tolerance) -> np.ndarray:
    status = np.where(error <= tolerance, CODES["successful"],
                      np.where(reasons == STEP_LIMIT, CODES["max_steps_reached"],
                               CODES["target_out_of_reach"]))
    return np.where(plan_ok & replay_ok, status, CODES["statics_failed"])


def _message(row_status, error, tolerance) -> str:
    bad = np.flatnonzero(row_status != 0)
    if bad.size == 0:
        return (f"every row on target: largest tip error {1e3 * np.max(error):.3g} mm "
                f"(tolerance {1e3 * tolerance:.3g} mm)")
    k = int(bad[0])
    what = {CODES["statics_failed"]: "a statics solve did not converge",
            CODES["max_steps_reached"]: "step limit reached",
            CODES["target_out_of_reach"]: "target out of reach, closest point returned"}
    return (f"{bad.size} of {error.size} rows off target; first row {k}: tip "
            f"{1e3 * error[k]:.3g} mm from its target (tolerance {1e3 * tolerance:.3g} mm), "
            f"{what[int(row_status[k])]}")


def plan_path(robot: Robot, target, *, start=None, initial_friction=None, compensate=True,
              options: PathOptions | None = None) -> PathPlan:
    """Tensions (K, C) N that put the tip on a target path under the statics with friction
    history (`solve_statics_history`), row after row (docs/guide/control.md).

    **Arguments:**
    - `target` (K, A) m, K >= 1: the tip path on the matched coordinates `options.axes`
      (default x, y), in the order it is followed.
    - `start` (C,) N: the tensions the robot rests at before the path (default 0), with the
      friction state `initial_friction` (as in `solve_statics_history`: None or "none" =
      unstressed contacts, "loading", "unloading", a factor or an (N-1, C) array in [-1, 1]).
      Within [0, max_tension].
    - `compensate`: True plans through the history (each row from the previous row's
      equilibrium and friction state); False makes the memoryless plan, inverse statics point
      by point on the frictionless robot (the same objective and bounds), replayed through the
      history like the other (its tip errors are the hysteresis error).
    - `options`: a `PathOptions` (tolerance, step limit, regularization, axes, max_tension).

    **Returns:** a `PathPlan`: the tensions, their replay, the tip errors and a status per
    row (targets out of reach give `target_out_of_reach` with the closest point, not an
    error). Bad input (non-finite or mis-shaped target, start outside the bounds) raises a
    one-line `ValueError`.
    """
    check_robot(robot)
    options = PathOptions() if options is None else options
    if not isinstance(options, PathOptions):
        raise ValueError(f"options must be a cr_jax.PathOptions, got {type(options).__name__}")
    axes = tuple(options.axes)
    p = _check_target(robot, target, axes)
    t0 = np.zeros(robot.n_cables) if start is None else check_tensions(robot, start, "start")
    if np.any(t0 > options.max_tension):
        raise ValueError(f"start tensions {t0.tolist()} N exceed max_tension "
                         f"{options.max_tension} N (infeasible bounds)")
    s0 = np.asarray(friction_sign(robot, "none" if initial_friction is None
                                  else initial_friction))
    model = robot if compensate else eqx.tree_at(lambda r: r.friction_coefficient, robot,
                                                 jnp.zeros_like(robot.friction_coefficient))
    q0, zeta0 = _start_state(model, t0, s0 if compensate else np.zeros_like(s0))
    settings = (jnp.asarray(float(options.tolerance)), jnp.asarray(float(options.regularization)),
                jnp.asarray(float(options.max_tension)), jnp.asarray(int(options.max_steps)))
    c = robot.n_cables
    carry = (q0, zeta0, jnp.asarray(t0), jnp.zeros(c), jnp.zeros(3), jnp.zeros((len(axes), c)),
             jnp.asarray(False))
    tensions, _, jac, planned, ok, steps, reasons = _run_chunks(model, axes, settings, carry, p)
    tensions = np.clip(tensions, 0.0, float(options.max_tension))
    history = solve_statics_history(robot, np.concatenate([t0[None], tensions]),
                                    initial_friction=s0)
    tips = np.asarray(history.tip_position)[1:]
    error = np.linalg.norm(tips[:, list(axes)] - p, axis=1)
    # (A replayed row that did not converge says so in its status; its error is the plan's.)
    error = np.where(np.isfinite(error), error, planned)
    rows = _row_status(ok, np.asarray(history.success)[1:], error, reasons, options.tolerance)
    bad = np.flatnonzero(rows != 0)
    return PathPlan(tensions=tensions, start=t0, history=history, tip_position=tips, target=p,
                    tip_error=error, planned_error=planned, jacobian=jac, steps=steps,
                    row_status=rows, status=int(rows[bad[0]]) if bad.size else 0,
                    message=_message(rows, error, options.tolerance), axes=axes,
                    compensated=bool(compensate))

