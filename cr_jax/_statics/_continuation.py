"""The fallback of the statics solve: load continuation from the straight robot, each step
corrected by a Levenberg–Marquardt (trust-region) Newton iteration with the exact Jacobian.

The applied loads (cable tensions, gravity and the external load) are scaled by a load
fraction α ∈ [0, 1]. Every load term of Q is linear in its magnitude (the capstan factors
multiply the tensions), so

    Q_α(q) = −K q + α (Q(q) + K q),

and at α = 0 the straight robot is the exact equilibrium. The path α: 0 → 1 is followed with
adaptive steps: the first try is the whole step (a plain trust-region Newton solve from straight,
which is all most problems need), a corrector that converges doubles the step, one that fails
halves it. The predictor is the secant through the last two equilibria. A step below
`MIN_LOAD_STEP` means the path has a fold there (the Jacobian turns singular: beyond it no
equilibrium is connected to the straight robot) or the correction keeps failing; the solve then
reports the load fraction it reached. So does a path that reaches a shape no robot can take
(`_plausibility.py`): what lies beyond it is not physical.

Every iteration costs one exact Jacobian (`jax.jacfwd`, 3N tangents in one vectorised pass) and
one dense (3N, 3N) solve, against one residual for a Broyden step: hence a fallback, run only
when the quasi-Newton solve failed (under `vmap`, only while some member of the batch needs it).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .._model import elastic_forces, forward_kinematics
from ._options import StaticsSolver
from ._plausibility import implausible_shape
from ._residual import angle_scale, statics_residual
from ._solution import CONTINUATION_FAILED, CONVERGED, IMPLAUSIBLE_SHAPE, STEP_LIMIT

#: Smallest load-fraction step of the continuation before it gives up.
MIN_LOAD_STEP = 2.0**-10
#: Levenberg–Marquardt iterations one corrector may take before its load step is halved.
MAX_CORRECTOR_STEPS = 12
#: Damping beyond which a corrector counts as failed (the merit has a minimum with Q != 0).
MAX_DAMPING = 1e8


class _Path(NamedTuple):
    """The state of the continuation (coordinates y in radians, (n,); Q scaled to N m per
    radian): the current corrector iterate `y` with its residual `r`, exact Jacobian `jac` and
    load part `loads`; the trial point `y_try` towards load fraction `target` (`fresh`: the
    first point of a corrector); the last equilibrium `y_acc` at fraction `alpha_acc` with its
    load part and secant slope; the load step; the Levenberg–Marquardt damping and its growth
    `nu`; iteration counts and the flags that end the loop."""

    y: jax.Array
    r: jax.Array
    jac: jax.Array
    loads: jax.Array
    y_try: jax.Array
    target: jax.Array
    fresh: jax.Array
    y_acc: jax.Array
    alpha_acc: jax.Array
    loads_acc: jax.Array
    slope_acc: jax.Array
    step: jax.Array
    damping: jax.Array
    nu: jax.Array
    inner: jax.Array
    steps: jax.Array
    done: jax.Array
    gave_up: jax.Array
    folded: jax.Array

    @classmethod
    def straight(cls, n: int) -> _Path:
        """At the straight robot (the equilibrium of load fraction 0), aiming at the full load."""
        zero = jnp.zeros(n)
        false = jnp.asarray(False)
        return cls(y=zero, r=zero, jac=jnp.zeros((n, n)), loads=zero, y_try=zero,
                   target=jnp.asarray(1.0), fresh=jnp.asarray(True), y_acc=zero,
                   alpha_acc=jnp.asarray(0.0), loads_acc=zero, slope_acc=zero,
                   step=jnp.asarray(1.0), damping=jnp.asarray(1e-3), nu=jnp.asarray(2.0),
                   inner=jnp.asarray(0), steps=jnp.asarray(0), done=false, gave_up=false,
                   folded=false)

    def start(self, target, y_start) -> _Path:
        """Begin a corrector towards load fraction `target` from `y_start`."""
        return self._replace(target=target, y_try=y_start, fresh=jnp.asarray(True),
                             damping=jnp.asarray(1e-3), nu=jnp.asarray(2.0),
                             inner=jnp.asarray(0))


def load_continuation(params, iterations, solver: StaticsSolver, active, max_steps):
    """Solve Q(q) = 0 by load continuation from straight (see the module docstring).

    **Arguments:** `params = (robot, tensions, s, load)`, `iterations` (static), `solver`
    (tolerances and `max_step` as in the quasi-Newton solve), `active` (a traced bool: False
    takes no step, for members of a batch that need no fallback), `max_steps` (the iterations
    left of `solver.max_steps`, which bounds the whole solve).

    **Returns:** `(q (N, 3), residual (), steps (), status (), fraction ())`: `status`
    `CONVERGED` with the equilibrium at the full load; `IMPLAUSIBLE_SHAPE` with the first
    equilibrium on the path that fails `implausible_shape` (the path stops there, at load
    fraction `fraction`, possibly 1); `CONTINUATION_FAILED` (the load step fell below
    `MIN_LOAD_STEP`) or `STEP_LIMIT` (`max_steps` iterations) with the last equilibrium
    found, at `fraction` < 1. `residual` is max |Q| of the full problem at `q`, N m per radian.
    """
    path = _LoadPath(params, iterations, solver)
    out = jax.lax.while_loop(
        lambda p: active & ~p.done & ~p.gave_up & (p.steps < max_steps), path.iterate,
        _Path.straight(path.n))
    q = path.coordinates(out.y_acc)
    # Q of the full load at the last equilibrium: its elastic part plus its load part.
    r_full = path.elastic(out.y_acc) + out.loads_acc
    status = jnp.select([out.folded, out.done, out.gave_up],
                        [IMPLAUSIBLE_SHAPE, CONVERGED, CONTINUATION_FAILED], STEP_LIMIT)
    return q, jnp.max(jnp.abs(r_full)), out.steps, status, out.alpha_acc


@functools.cache
def _gated(iterations):
    # The custom_vmap of `gated_load_continuation` for one static `iterations`.
    def plain(params, solver, active, max_steps):
        return load_continuation(params, iterations, solver, active, max_steps)

    def skipped(run):
        # What a skipped continuation returns (never used: the caller keeps its first result).
        return jax.tree_util.tree_map(lambda x: jnp.zeros(x.shape, x.dtype), jax.eval_shape(run))

    @jax.custom_batching.custom_vmap
    def gated(params, solver, active, max_steps):
        run = lambda: plain(params, solver, active, max_steps)  # noqa: E731
        return jax.lax.cond(active, run, lambda: skipped(run))

    @gated.def_vmap
    def _batched(axis_size, in_batched, params, solver, active, max_steps):
        axes = jax.tree_util.tree_map(lambda b: 0 if b else None, tuple(in_batched))
        run = lambda: jax.vmap(plain, in_axes=axes, axis_size=axis_size)(  # noqa: E731
            params, solver, active, max_steps)
        needed = jnp.any(active) if in_batched[2] else active
        out = jax.lax.cond(needed, run, lambda: skipped(run))
        return out, jax.tree_util.tree_map(lambda _: True, out)

    return gated


def gated_load_continuation(params, iterations, solver: StaticsSolver, active, max_steps):
    """`load_continuation`, run only if `active`: under `vmap` only if some member of the batch
    is (one `lax.cond` on the whole batch, through `custom_vmap`; a plain `cond` would become a
    select that runs it always). Members that are not active get zeros, which the caller
    discards. Saves the continuation's setup and its state's copies where no member needs it:
    ~10 % of a batch of 1,000 easy solves."""
    return _gated(iterations)(params, solver, active, max_steps)


class _LoadPath:
    """The scaled problem of one continuation: coordinates y in radians (n,) and Q in N m per
    radian, its linearisation, the corrector and one iteration of the loop (`iterate`)."""

    def __init__(self, params, iterations, solver: StaticsSolver):
        self.params, self.iterations, self.solver = params, iterations, solver
        self.robot = robot = params[0]
        self.n = robot.n_coordinates
        self.scale = (1.0 / angle_scale(robot)).reshape(self.n)  # per coordinate -> per radian
        self.stiff = robot.stiffness.reshape(self.n)

    def coordinates(self, y):
        return (y * self.scale).reshape(self.robot.n_disks, 3)

    def elastic(self, y):
        return elastic_forces(self.robot, self.coordinates(y)).reshape(self.n) * self.scale

    def linearise(self, y, alpha):
        """Q at load fraction alpha (n,), its exact Jacobian (n, n), and its load part (n,),
        the part that alpha scales."""

        def f(x):
            elastic = self.elastic(x)
            q = self.coordinates(x)
            full = statics_residual(q, self.params, self.iterations).reshape(self.n) * self.scale
            r = elastic + alpha * (full - elastic)
            return r, (r, full - elastic)

        jac, (r, loads) = jax.jacfwd(f, has_aux=True)(y)
        return r, jac, loads

    def met(self, y, r):
        # The stopping test of the quasi-Newton solve, in the same units.
        solver = self.solver
        return jnp.max(jnp.abs(r)) <= solver.atol + solver.rtol * jnp.max(jnp.abs(self.stiff * y))

    def implausible(self, y):
        kin = forward_kinematics(self.coordinates(y), self.robot.segment_length)
        return implausible_shape(self.robot, kin, self.solver.min_hole_gap)

    def lm_step(self, r, jac, damping):
        """The Levenberg–Marquardt step (JᵀJ + damping · diag(JᵀJ)) dy = −Jᵀr, capped at
        `max_step` rad."""
        normal = jac.T @ jac
        diag = jnp.diag(normal)
        lhs = normal + damping * jnp.diag(diag + 1e-12 * jnp.max(diag))
        dy = -jnp.linalg.solve(lhs, jac.T @ r)
        dy = jnp.where(jnp.isfinite(dy), dy, 0.0)
        biggest = jnp.max(jnp.abs(dy))
        return dy * jnp.minimum(1.0, self.solver.max_step / jnp.maximum(biggest, 1e-300))

    def take_trial(self, p: _Path) -> tuple[_Path, jax.Array, jax.Array]:
        # Linearise at the trial point; a corrector's first point is taken as it is, a
        # Levenberg–Marquardt trial if its gain ratio (actual / predicted decrease of ½‖Q‖²)
        # is positive, and the damping follows Nielsen's rule.
        r_try, jac_try, loads_try = self.linearise(p.y_try, p.target)
        finite = jnp.all(jnp.isfinite(r_try)) & jnp.all(jnp.isfinite(jac_try))
        merit = 0.5 * jnp.sum(p.r * p.r)
        model = p.r + p.jac @ (p.y_try - p.y)
        predicted = merit - 0.5 * jnp.sum(model * model)
        rho = (merit - 0.5 * jnp.sum(r_try * r_try)) / jnp.maximum(predicted, 1e-300)
        take = finite & (p.fresh | (rho > 1e-4))
        keep = lambda new, old: jnp.where(take, new, old)  # noqa: E731
        damping = jnp.where(p.fresh, p.damping, keep(
            p.damping * jnp.maximum(1 / 3, 1 - (2 * rho - 1) ** 3), p.damping * p.nu))
        p = p._replace(
            y=keep(p.y_try, p.y), r=keep(r_try, p.r), jac=keep(jac_try, p.jac),
            loads=keep(loads_try, p.loads), damping=damping,
            nu=jnp.where(take | p.fresh, 2.0, 2.0 * p.nu), inner=p.inner + 1, steps=p.steps + 1,
            # The load part at the start (the first trial is the straight robot, y_acc = 0).
            loads_acc=jnp.where(p.steps == 0, loads_try, p.loads_acc))
        return p, take, finite

    def iterate(self, p: _Path) -> _Path:
        """One iteration: take or reject the trial point, then pick the next one."""
        fresh = p.fresh
        p, take, finite = self.take_trial(p)
        solved = take & self.met(p.y, p.r)
        # An equilibrium on the path that no robot can take ends the continuation there.
        folded = solved & self.implausible(p.y)
        failed = ~solved & ((fresh & ~finite) | (p.inner >= MAX_CORRECTOR_STEPS)
                            | (p.damping > MAX_DAMPING))
        # Solved: accept the equilibrium, double the load step, predict along the secant.
        slope = (p.y - p.y_acc) / jnp.maximum(p.target - p.alpha_acc, 1e-300)
        up = jnp.minimum(2.0 * p.step, 1.0 - p.target)
        on_success = p._replace(
            y_acc=p.y, loads_acc=p.loads, alpha_acc=p.target, slope_acc=slope, step=up,
            done=(p.target >= 1.0) | folded, folded=folded
        ).start(jnp.minimum(p.target + up, 1.0), p.y + slope * up)
        # Failed: halve the load step and restart from the last equilibrium.
        down = 0.5 * p.step
        on_failure = p._replace(step=down, gave_up=down < MIN_LOAD_STEP).start(
            p.alpha_acc + down, p.y_acc + p.slope_acc * down)
        # Otherwise: the next Levenberg–Marquardt trial.
        on_going = p._replace(fresh=jnp.asarray(False),
                              y_try=p.y + self.lm_step(p.r, p.jac, p.damping))
        pick = jnp.where(solved, 0, jnp.where(failed, 1, 2))
        return jax.tree_util.tree_map(
            lambda a, b, c: jnp.select([pick == 0, pick == 1], [a, b], c),
            on_success, on_failure, on_going)
