"""Trajectory optimisation through the dynamics (`optimise_trajectory`): the knot values of a
piecewise-linear tension profile that bring the simulated tip onto a target trajectory, with
bounds on the tensions and a penalty on their rate.

The profile is a `SampledTension` with K knots evenly spaced over [0, horizon]; knot 0 is the
start (the tensions the robot rests at) and the other K-1 rows z (K-1, C) are optimised within
0 <= z <= T_max (by projection: the optimisers clip; no reparametrisation, so a tension can
rest exactly on a bound, e.g. a slack cable at 0). After the horizon the input holds its last
knot. The cost is the weighted mean squared tip error plus the rate penalty,

    |r|² = Σ_i w_i |P p(t_i) - p*_i|² / Σ_i w_i + λ Σ_{k,c} ((z_{k,c} - z_{k-1,c}) / Δt)² / n,

with p the tip of the dynamics (`tip_trajectory_fn`, the integrator of the options), P the
matched coordinates, λ the `rate_penalty` and n = (K-1) C. `_optimisers` has the projected
Levenberg-Marquardt (forward-mode Jacobian) and projected Adam (reverse-mode gradient).
docs/guide/control.md has the equations and the measured numbers.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._dynamics import Integrator, SampledTension, tip_trajectory_fn
from .._model import ModelOptions, Robot, check_robot
from .._statics import solve_statics
from .._status import StatusMixin
from .._validation import as_float64, check_positive_int, check_tensions
from ._optimisers import adam, levenberg_marquardt
from ._path import PathOptions, as_axes, check_axes, plan_path

METHODS = ("levenberg-marquardt", "adam")

#: The integrator inside the optimisation: ROS34PW2 at a fixed 0.5 ms step (linearly implicit,
#: not limited by the friction band's stiffness; a fixed step needs no step limit for its
#: derivatives, and they are exactly those of the discrete solution).
TRAJECTORY_INTEGRATOR = Integrator(solver="ros34pw2", dt0=5e-4,
                                   stepsize_controller=diffrax.ConstantStepSize())


class TrajectoryOptions(eqx.Module):
    """Settings of `optimise_trajectory`.

    **Arguments:**
    - `knots`: K, knots of the piecewise-linear profile evenly spaced over [0, horizon]
      (knot 0 is the start; K-1 rows are optimised); >= 2.
    - `max_tension` N: the upper bound of every tension (the lower is 0); > 0.
    - `rate_penalty` λ m²s²/N²: weight of the mean squared tension rate (ΔT/Δt)² against the
      mean squared tip error (m²); >= 0.
    - `axes`: the tip coordinates matched (indices into x, y, z); None: all three for a
      (T, 3) target, x and y for a (T, 2) one.
    - `method`: "levenberg-marquardt" (projected, forward-mode Jacobian) or "adam" (projected,
      reverse-mode gradient).
    - `max_steps`: Jacobians (Levenberg-Marquardt) or gradients (Adam) at most; >= 1.
    - `tolerance`: stop when the cost falls by less than this fraction in a step
      (Levenberg-Marquardt) or over 10 steps (Adam); > 0.
    - `learning_rate` N: Adam's step; > 0.
    - `integrator`: the `Integrator` of the dynamics inside the optimisation (default
      `TRAJECTORY_INTEGRATOR`: ROS34PW2, fixed 0.5 ms); its adjoint is set by the method.
    """

    knots: int = 11
    max_tension: float = 20.0
    rate_penalty: float = 1e-12
    axes: tuple[int, ...] | None = eqx.field(default=None, converter=as_axes)
    method: str = eqx.field(static=True, default="levenberg-marquardt")
    max_steps: int = 30
    tolerance: float = 1e-3
    learning_rate: float = 0.05
    integrator: Integrator = TRAJECTORY_INTEGRATOR

    def __check_init__(self):
        for name in ("max_tension", "tolerance", "learning_rate", "rate_penalty"):
            v = getattr(self, name)
            low_ok = v >= 0 if name == "rate_penalty" else v > 0
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    math.isfinite(v) and low_ok):
                bound = ">= 0" if name == "rate_penalty" else "> 0"
                raise ValueError(f"TrajectoryOptions: {name} must be a finite number {bound}, "
                                 f"got {v!r}")
        if check_positive_int("TrajectoryOptions: knots", self.knots) < 2:
            raise ValueError(f"TrajectoryOptions: knots must be >= 2, got {self.knots}")
        check_positive_int("TrajectoryOptions: max_steps", self.max_steps)
        if self.method not in METHODS:
            raise ValueError(f"TrajectoryOptions: method must be one of {METHODS}, got "
                             f"{self.method!r}")
        if self.axes is not None:
            check_axes("TrajectoryOptions", self.axes)
        if not isinstance(self.integrator, Integrator):
            raise ValueError("TrajectoryOptions: integrator must be a cr_jax.Integrator")


class TrajectoryObjective(NamedTuple):
    """The compiled objective of `optimise_trajectory` (`trajectory_objective`), of the knots
    1..K-1 `z` (K-1, C) N:

    - `residual(z) -> (r (M,), tip (T, 3))`: the stacked residual (weighted tip errors, rate
      penalty; the cost is |r|², m²) and the tip at the target times;
    - `jacobian(z) -> (r, dr/dz (M, K-1, C))` by forward mode ("levenberg-marquardt"; else
      None);
    - `value_and_grad(z) -> ((cost, tip), dcost/dz (K-1, C))` by reverse mode ("adam"; else
      None);
    - `guess` (K-1, C) N: the starting knots.
    """

    residual: Callable
    jacobian: Callable | None
    value_and_grad: Callable | None
    guess: np.ndarray


class TrajectoryPlan(eqx.Module, StatusMixin):
    """Result of `optimise_trajectory` for T target samples on A matched coordinates.

    - `profile`: the optimised `SampledTension` (K knots over [0, horizon], knot 0 the start,
      0 <= values <= max_tension); simulate it with `cr.simulate(robot, plan.profile, ...)`.
    - `times` (T,) s, `target` (T, A) m, `weights` (T,): the target as given.
    - `tip_position` (T, 3) m: the tip of the optimised profile at `times` (the dynamics of the
      optimisation: its integrator and model); `tip_error` (T,) m its distance from the
      target on the matched axes.
    - `cost_history` (S+1,): the cost |r|² (m²) of the guess and after each step;
      `cost_time` (S+1,) s: when each was known, from the call (the first includes the
      compilation); `num_steps` S; `solve_time` s (the whole call, compilation included);
      `guess` (K, C) N: the knots the optimiser started from, `guess_tip` (T, 3) m their tip;
      `objective`: the compiled `TrajectoryObjective` it minimised (to evaluate other knots).
    - `status` (a `RESULTS` code: 0 converged, `max_steps_reached`, `integration_failed`),
      `success`, `result`; `message` says why it stopped.
    """

    profile: SampledTension
    times: np.ndarray
    target: np.ndarray
    weights: np.ndarray
    tip_position: np.ndarray
    tip_error: np.ndarray
    guess_tip: np.ndarray
    objective: TrajectoryObjective
    cost_history: np.ndarray
    cost_time: np.ndarray
    guess: np.ndarray
    num_steps: int
    solve_time: float
    status: int
    message: str = eqx.field(static=True)
    axes: tuple[int, ...] = eqx.field(static=True)
    method: str = eqx.field(static=True)

    @property
    def cost(self) -> float:
        """The final cost |r|², m² (plus the rate penalty)."""
        return float(self.cost_history[-1])

    @property
    def rms_error(self) -> float:
        """The weighted root-mean-square tip error, m."""
        w = self.weights / np.sum(self.weights)
        return float(np.sqrt(np.sum(w * self.tip_error**2)))


def _check_times(target_times, horizon) -> tuple[np.ndarray, float]:
    t = as_float64(target_times, "target_times")
    if t.ndim != 1 or t.size < 1 or not np.all(np.isfinite(t)) or np.any(t < 0) or np.any(
            np.diff(t) <= 0):
        raise ValueError(f"target_times: expected a finite, strictly increasing 1-D array of "
                         f"times >= 0 s, got shape {t.shape}")
    if isinstance(horizon, bool) or not isinstance(horizon, (int, float, np.floating)) or not (
            math.isfinite(horizon) and horizon > 0):
        raise ValueError(f"horizon must be a finite number of seconds > 0, got {horizon!r}")
    return t, float(horizon)


def _check_target(target_tip, weights, n_times: int, axes):
    p = as_float64(target_tip, "target_tip")
    if p.ndim != 2 or p.shape[0] != n_times or p.shape[1] not in (1, 2, 3):
        raise ValueError(f"target_tip: expected shape ({n_times}, A), one row per target time "
                         f"and A <= 3 matched coordinates, got {p.shape}")
    if axes is None:
        axes = (0, 1, 2)[:p.shape[1]]
    if len(axes) != p.shape[1]:
        raise ValueError(f"target_tip: {p.shape[1]} columns for the {len(axes)} axes {axes}")
    bad = ~np.all(np.isfinite(p), axis=1)
    if bad.any():
        row = int(np.argmax(bad))
        raise ValueError(f"target_tip: row {row} is not finite: {p[row].tolist()}")
    w = np.ones(n_times) if weights is None else as_float64(weights, "weights")
    if w.shape != (n_times,) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise ValueError(f"weights: expected ({n_times},) finite values >= 0, not all 0, got "
                         f"shape {np.shape(w)}")
    return p, w, tuple(axes)


def _guess(robot, guess, knot_times, times, target, axes, start, options) -> np.ndarray:
    """The knots (K, C) to start from: the given ones (knot 0 replaced by the start), else
    the quasi-static feedforward (the memoryless `plan_path`) of the target at the knots."""
    k, c = knot_times.size, robot.n_cables
    if guess is None:
        at = np.stack([np.interp(knot_times[1:], times, col) for col in target.T], axis=1)
        plan = plan_path(robot, at, start=start, compensate=False,
                         options=PathOptions(axes=axes, max_tension=options.max_tension))
        rows = plan.tensions
    else:
        rows = as_float64(guess, "guess")
        if rows.shape != (k - 1, c):
            raise ValueError(f"guess: expected shape ({k - 1}, {c}) (knots 1..K-1, one column "
                             f"per cable), got {rows.shape}")
        if not np.all(np.isfinite(rows)):
            raise ValueError("guess: tensions must be finite")
    return np.concatenate([start[None], np.clip(rows, 0.0, options.max_tension)])


def _residual_fn(robot, knot_values, knot_times, times, target, weights, axes, model, options):
    """(residual, sample) for an adjoint: `residual[adjoint](z) -> (r, tip (T, 3))`."""
    start = jnp.asarray(knot_values[0])
    prepend = times[0] > 0
    out = np.concatenate([[0.0], times]) if prepend else times
    if out.size < 2:
        out = np.array([0.0, max(float(knot_times[-1]), 1e-3)])
    initial = "equilibrium" if not np.any(knot_values[0]) else solve_statics(
        robot, knot_values[0], friction_bound="none")
    sqrt_w = jnp.asarray(np.sqrt(weights / weights.sum()))
    dt = jnp.asarray(np.diff(knot_times))
    scale = math.sqrt(options.rate_penalty / knot_values[1:].size)
    template = SampledTension(knot_times, knot_values)

    def build(adjoint):
        integrator = dataclasses.replace(options.integrator, adjoint=adjoint)
        fn, _ = tip_trajectory_fn(robot, template, out, initial=initial, model=model,
                                  integrator=integrator)

        def residual(z):
            values = jnp.concatenate([start[None], z])
            tip = fn({"values": values})[1 if prepend else 0:]
            if out.size > times.size + prepend:
                tip = tip[:times.size]
            err = (tip[:, list(axes)] - target) * sqrt_w[:, None]
            rate = jnp.diff(values, axis=0) / dt[:, None] * scale
            return jnp.concatenate([err.ravel(), rate.ravel()]), tip

        return residual

    return build


def _programs(build, method, guess) -> TrajectoryObjective:
    if method == "levenberg-marquardt":
        residual = build(diffrax.ForwardMode())

        def with_value(z):
            r = residual(z)[0]
            return r, r

        jac = jax.jit(jax.jacfwd(with_value, has_aux=True))
        return TrajectoryObjective(jax.jit(residual), lambda z: jac(jnp.asarray(z))[::-1],
                                   None, guess)
    residual = build(diffrax.RecursiveCheckpointAdjoint())

    def cost(z):
        r, tip = residual(z)
        c = jnp.sum(r**2)
        return jnp.where(jnp.isfinite(c), c, jnp.inf), tip

    return TrajectoryObjective(jax.jit(residual), None,
                               jax.jit(jax.value_and_grad(cost, has_aux=True)), guess)


def _optimise(obj: TrajectoryObjective, options):
    """The optimiser of `options.method` from the guess: its `Outcome` and the tips (T, 3) of
    the guess and of the end."""
    upper, steps, tol = float(options.max_tension), int(options.max_steps), options.tolerance
    z0 = obj.guess
    if obj.jacobian is not None:
        out = levenberg_marquardt(obj.jacobian, lambda z: obj.residual(jnp.asarray(z))[0], z0,
                                  upper, steps, tol)
        return out, [np.asarray(obj.residual(jnp.asarray(z))[1]) for z in (z0, out.z)]

    def value_and_grad(z):
        (c, _), g = obj.value_and_grad(jnp.asarray(z))
        return c, g

    out = adam(value_and_grad, z0, upper, steps, tol, options.learning_rate)
    return out, [np.asarray(obj.value_and_grad(jnp.asarray(z))[0][1]) for z in (z0, out.z)]


def _prepare(robot, target_times, target_tip, horizon, weights, start, guess, model, options):
    """The checks, the guess (K, C) and `build(adjoint) -> residual` of both entry points."""
    check_robot(robot)
    options = TrajectoryOptions() if options is None else options
    if not isinstance(options, TrajectoryOptions):
        raise ValueError(f"options must be a cr_jax.TrajectoryOptions, got "
                         f"{type(options).__name__}")
    model = ModelOptions(friction="smooth") if model is None else model
    if not isinstance(model, ModelOptions):
        raise ValueError(f"model must be a cr_jax.ModelOptions, got {type(model).__name__}")
    times, horizon = _check_times(target_times, horizon)
    target, w, axes = _check_target(target_tip, weights, times.size, options.axes)
    t0 = np.zeros(robot.n_cables) if start is None else check_tensions(robot, start, "start")
    if np.any(t0 > options.max_tension):
        raise ValueError(f"start tensions {t0.tolist()} N exceed max_tension "
                         f"{options.max_tension} N")
    knot_times = np.linspace(0.0, horizon, options.knots)
    values = _guess(robot, guess, knot_times, times, target, axes, t0, options)
    build = _residual_fn(robot, values, knot_times, times, target, w, axes, model, options)
    return options, build, values, (knot_times, times, target, w, axes)


def trajectory_objective(robot: Robot, target_times, target_tip, *, horizon, weights=None,
                         start=None, guess=None, model: ModelOptions | None = None,
                         options: TrajectoryOptions | None = None) -> TrajectoryObjective:
    """The objective `optimise_trajectory` minimises, compiled as it uses it: a
    `TrajectoryObjective` (residual, its forward-mode Jacobian for "levenberg-marquardt" or
    the reverse-mode gradient of the cost for "adam", the guess), for checks and other
    optimisers. The arguments are those of `optimise_trajectory`."""
    options, build, values, _ = _prepare(robot, target_times, target_tip, horizon, weights,
                                         start, guess, model, options)
    return _programs(build, options.method, values[1:])


def optimise_trajectory(robot: Robot, target_times, target_tip, *, horizon, weights=None,
                        start=None, guess=None, model: ModelOptions | None = None,
                        options: TrajectoryOptions | None = None) -> TrajectoryPlan:
    """The piecewise-linear tension profile over [0, horizon] whose dynamics put the tip on
    the target trajectory (docs/guide/control.md).

    **Arguments:**
    - `target_times` (T,) s (increasing, >= 0; may run past the horizon: the input then holds
      its last knot) and `target_tip` (T, A) m: the tip target on the matched coordinates
      (`options.axes`; default x, y, z for A = 3, x, y for A = 2); `weights` (T,) >= 0
      (default 1): e.g. 0 during a point-to-point move, 1 after it.
    - `horizon` s > 0: the span of the K knots.
    - `start` (C,) N: the tensions the robot rests at (its frictionless equilibrium) at t = 0,
      knot 0 of the profile (default 0).
    - `guess` (K-1, C) N: the knots 1..K-1 to start from; default the quasi-static feedforward
      of the target (memoryless `plan_path` at the knot times).
    - `model`: the `ModelOptions` of the dynamics; default `ModelOptions(friction="smooth")`
      (the C¹ friction law, whose derivatives are smooth).
    - `options`: a `TrajectoryOptions` (knots, bounds, rate penalty, method, step limit).

    **Returns:** a `TrajectoryPlan` (the profile, its tip, the cost history and a status). Bad
    input raises a one-line `ValueError`; an integration that fails at the guess gives the
    status `integration_failed`.
    """
    began = time.perf_counter()
    options, build, values, (knot_times, times, target, w, axes) = _prepare(
        robot, target_times, target_tip, horizon, weights, start, guess, model, options)
    objective = _programs(build, options.method, values[1:])
    out, (guess_tip, tip) = _optimise(objective, options)
    knots = np.concatenate([values[:1], np.clip(out.z, 0.0, options.max_tension)])
    error = np.linalg.norm(tip[:, list(axes)] - target, axis=1)
    message = (f"{options.method}: {out.reason} after {out.steps} steps; cost "
               f"{out.history[0]:.3g} -> {out.history[-1]:.3g} m², weighted RMS tip error "
               f"{1e3 * math.sqrt(np.sum(w * error**2) / w.sum()):.3g} mm")
    return TrajectoryPlan(
        profile=SampledTension(knot_times, knots), times=times, target=target, weights=w,
        tip_position=tip, tip_error=error, guess_tip=guess_tip, objective=objective,
        cost_history=np.asarray(out.history), cost_time=np.asarray(out.clock) - began,
        guess=values, num_steps=int(out.steps),
        solve_time=time.perf_counter() - began,
        status=int(out.status), message=message, axes=axes, method=options.method)
