"""What a statics solve returns: `StaticsSolution`, its status codes, and the one check that
turns a failed solve into `NonConvergenceError` (shared by every entry point with `throw`)."""

from __future__ import annotations

import equinox as eqx
import jax
import numpy as np

from .._status import CODES, status_item, status_message
from .._validation import is_tracer

#: `StaticsSolution.status` codes: those of `RESULTS` (each failure names its cause).
CONVERGED = CODES["successful"]
STEP_LIMIT = CODES["max_steps_reached"]
NON_FINITE = CODES["non_finite"]
INVALID_INPUT = CODES["invalid_input"]
RESTART_LIMIT = CODES["line_search_failed"]
CONTINUATION_FAILED = CODES["continuation_failed"]
IMPLAUSIBLE_SHAPE = CODES["implausible_shape"]


class NonConvergenceError(RuntimeError):
    """Raised when a solver does not reach its tolerance (and `throw=True`)."""


class StaticsSolution(eqx.Module):
    """A static equilibrium (a batch of them, with a leading batch axis on every field, from
    `vmap` or inside a `SweepResult`), for either input kind (`Tensions`, `Displacements`).

    - `q` (N, 3): (β [1/m], γ [1/m], ε [rad]) per subsegment.
    - `disk_positions` (N, 3) m and `disk_rotations` (N, 3, 3) of disks 1..N, base frame.
    - `segment_tensions` (N, C) N: tension in every cable segment (0 past the tie disk).
    - `residual` (): max |Q| scaled to N m per radian of subsegment bend/twist.
    - `num_steps` (): quasi-Newton steps taken (not to be confused with
      `friction_iterations`, the rounds of the friction fixed point).
    - `status` (): 0 converged; 1 step limit (`StaticsSolver.max_steps`) reached; 2 non-finite
      residual; 3 invalid input: non-finite or negative tensions in a traced call with
      `throw=False` (a member of a `vmap` batch; eagerly such tensions are a `ValueError`), not
      solved: `q` is the start, `num_steps` 0, `residual` inf, `segment_tensions` 0; 4 restart
      limit: the line search failed more than 10 times (each failure rebuilds the Jacobian);
      5 continuation failed: neither the quasi-Newton solve nor the load continuation from
      straight reached the full load (`q` is the last equilibrium found, at `load_fraction`);
      (A continuation that runs out of `max_steps` reports 1, with its `load_fraction`.)
      6 implausible shape: converged, but neighbouring disks collide or the backbone passes
      through itself (`StaticsSolver.min_hole_gap`), or the load continuation's path from
      straight reached such a shape at `load_fraction` (`q` is that shape: the rest of the
      path is not physical). Statuses 1, 2 and 4 are the quasi-Newton
      solve's own, reported when `StaticsSolver(continuation=False)`. The codes are those of
      `RESULTS` (the item: `result`; its text: `message`).
    - `load_fraction` (): the fraction of the applied loads (tensions, gravity, external load)
      the solve stopped at: 1, unless the load continuation stopped short (status 1, 5 or 6),
      and then `q` is the equilibrium at that fraction.
    - `tensions` (C,) N: the applied base tension of each cable: the input under `Tensions`;
      under `Displacements` the tension each cable ends up with (>= 0; a slack cable has ~0:
      below 1e-12 N at 1 mm of slack, see `SLACK_SMOOTHING`). The tension solve at these
      tensions gives the same equilibrium.

    Under `Displacements` also (None under `Tensions`), from the joint (q, T) solve, whose
    `residual` is the largest of the equilibrium rows, N m per radian, and of the
    complementarity rows as the moment of their tension error at the hole radius, N m:
    - `slack` (C,) bool: the cable is slack (its spare length, not its tension, is what the
      complementarity leaves positive).
    - `gap` (C,) m: the spare unstretched length of each cable (0 where taut, > 0 where slack).
    - `elongation` (C,) m: the stretch of each cable inside the robot (0 for an inextensible
      one), the sum over its segments of d_i c T_i / (1 + c T_i).
    """

    q: jax.Array
    disk_positions: jax.Array
    disk_rotations: jax.Array
    segment_tensions: jax.Array
    residual: jax.Array
    num_steps: jax.Array
    status: jax.Array
    load_fraction: jax.Array
    tensions: jax.Array
    slack: jax.Array | None = None
    gap: jax.Array | None = None
    elongation: jax.Array | None = None

    @property
    def success(self) -> jax.Array:
        """True where the solve converged (status 0)."""
        return self.status == 0

    @property
    def tip_position(self) -> jax.Array:
        """(3,) m (leading batch axes if batched)."""
        return self.disk_positions[..., -1, :]

    @property
    def tip_rotation(self) -> jax.Array:
        """(3, 3) (leading batch axes if batched)."""
        return self.disk_rotations[..., -1, :, :]

    @property
    def result(self):
        """`status` as a `RESULTS` item (unbatched solutions)."""
        return status_item(self.status)

    @property
    def message(self) -> str:
        """The meaning of `status` (of the highest code in a batch), from `RESULTS`."""
        return status_message(self.status)


def check_converged(result, solution: StaticsSolution, what: str, consequence: str = ""):
    """`result` unchanged if every equilibrium of `solution` converged, else raise
    `NonConvergenceError` naming `what` (and, after it, `consequence`). Under a trace the check
    is attached to `result` with `eqx.error_if` (a runtime error) and the checked `result` is
    returned."""
    status = solution.status
    if is_tracer(status):
        return eqx.error_if(result, status != 0, f"{what}: the statics solve did not converge")
    if int(np.max(np.asarray(status))) != 0:
        worst = int(np.max(np.asarray(status)))
        reached = ""
        fraction = float(np.min(np.asarray(solution.load_fraction)))
        if worst in (CONTINUATION_FAILED, IMPLAUSIBLE_SHAPE) and fraction < 1:
            reached = f"; the load continuation stopped at {fraction:.4g} of the applied load"
        headline = "failed" if worst == IMPLAUSIBLE_SHAPE else "did not converge"
        raise NonConvergenceError(
            f"{what}: the statics solve {headline} ({solution.message} after "
            f"{int(np.max(np.asarray(solution.num_steps)))} steps, residual "
            f"{float(np.max(np.asarray(solution.residual))):.3e} N m{reached}){consequence}")
    return result
