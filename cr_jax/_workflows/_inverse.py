"""Inverse statics: non-negative cable tensions that bring the tip to a target position (and,
optionally, orientation).

Method: projected Levenberg-Marquardt on the box 0 <= T <= T_max. Each iteration solves the
statics and takes the exact tip Jacobian from `tip_jacobian` (implicit differentiation); the
Gauss-Newton step is computed on the free tensions (those not held at a bound by the gradient),
damped by λ diag(JᵀJ), and projected back into the box. The residual is

    r = [p_tip - p*;  w · rotvec(R_tip R*ᵀ);  ρ T]     (m, m, m)

where the orientation rows appear only with a target rotation (weight w in m per rad, default
the robot length), and the small regularisation ρ (m/N) picks the lowest tensions among the many
that reach a position (equal tension in all cables bends nothing: a near null space).

A target the robot cannot reach is not an error: the result has `reached=False` and reports the
remaining distance of the closest point found (a local minimum of |r|).

The iteration is a host loop around the compiled `tip_jacobian` kernel (one compilation, shared
with `tip_jacobian`, for any target). To batch targets, loop over them.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import numpy as np

from .._model import Robot, check_robot, friction_sign
from .._statics import StaticsSolution, StaticsSolver, resolve_solver
from .._status import CODES, StatusMixin
from .._validation import check_friction_iterations, check_positive_int
from ._displacement_jacobian import tip_jacobian


class InverseResult(eqx.Module, StatusMixin):
    """Result of `inverse_statics`.

    - `tensions` (C,) N: the best tensions found (0 <= T <= T_max).
    - `solution`: the `StaticsSolution` at those tensions.
    - `tip_position` (3,) m; `target_position` (3,) m; `position_error` m = |p_tip - p*|.
    - `orientation_error` rad: angle of R_tip R*ᵀ (0 without a target rotation).
    - `reached`: position_error <= tol (and orientation_error <= rotation_tol if given).
    - `num_steps` (Levenberg-Marquardt steps); `status`: a `RESULTS` code, 0 where the target
      is reached, else `statics_failed` (the last statics solve did not converge),
      `max_steps_reached` or `target_out_of_reach`; `success` (status 0), `result`;
      `message` (what happened, with the remaining distance).
    """

    tensions: np.ndarray
    solution: StaticsSolution
    tip_position: np.ndarray
    target_position: np.ndarray
    position_error: float
    orientation_error: float
    reached: bool
    num_steps: int
    status: int
    message: str = eqx.field(static=True)


def rotation_vector(r: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) rad of a rotation matrix (3, 3) (log map; robust near 0 and pi)."""
    r = np.asarray(r, dtype=np.float64)
    cos = np.clip(0.5 * (np.trace(r) - 1.0), -1.0, 1.0)
    angle = math.acos(cos)
    skew = 0.5 * np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if angle < 1e-6:
        return skew  # sin(angle) ~ angle: the skew part is the rotation vector
    if math.pi - angle < 1e-6:
        # Near pi: the axis is the dominant column of (R + I)/2.
        b = 0.5 * (r + np.eye(3))
        k = int(np.argmax(np.diag(b)))
        axis = b[:, k] / math.sqrt(max(b[k, k], 1e-300))
        return angle * axis / np.linalg.norm(axis)
    return angle / math.sin(angle) * skew


def _check_target(robot, position, rotation):
    try:
        p = np.asarray(position, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"target position: expected 3 numbers, got {position!r}") from err
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"target position must be 3 finite numbers (m), got {p}")
    length = float(np.sum(np.asarray(robot.segment_length)))
    if np.linalg.norm(p) > 10 * length:
        raise ValueError(f"target position {p} m is more than 10 robot lengths ({length:.3g} m) "
                         "from the base: wrong units (mm)?")
    if rotation is None:
        return p, None
    r = np.asarray(rotation, dtype=np.float64)
    if r.shape != (3, 3) or not np.all(np.isfinite(r)):
        raise ValueError(f"target rotation must be a finite 3x3 matrix, got shape {r.shape}")
    if np.max(np.abs(r.T @ r - np.eye(3))) > 1e-6 or np.linalg.det(r) < 0:
        raise ValueError("target rotation must be a proper rotation matrix (RᵀR = I, det = +1)")
    return p, r


class InverseOptions(eqx.Module):
    """Settings of `inverse_statics`' projected Levenberg-Marquardt solve.

    **Arguments:**
    - `tol` m, `rotation_tol` rad: the target counts as reached within these (> 0).
    - `rotation_weight` m/rad: weight of orientation errors against position errors (None:
      the robot's length).
    - `regularization` ρ m/N: adds ρ T to the residual (prefers low tensions; at the default a
      10 N solution moves the optimum by ~1e-9 m); >= 0.
    - `max_steps`: Levenberg-Marquardt steps at most (>= 1).
    """

    tol: float = 1e-4
    rotation_tol: float = 1e-2
    rotation_weight: float | None = None
    regularization: float = 1e-6
    max_steps: int = 60

    def __check_init__(self):
        for name, v in (("tol", self.tol), ("rotation_tol", self.rotation_tol)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"InverseOptions: {name} must be > 0, got {v}")
        if not (math.isfinite(self.regularization) and self.regularization >= 0):
            raise ValueError(f"InverseOptions: regularization must be >= 0 m/N, got "
                             f"{self.regularization}")
        check_positive_int("InverseOptions: max_steps", self.max_steps)
        w = self.rotation_weight
        if w is not None and not (math.isfinite(w) and w > 0):
            raise ValueError(f"InverseOptions: rotation_weight must be > 0 m/rad, got {w}")


def _check_options(robot, initial_tensions, max_tension, options: InverseOptions):
    """The checked numeric options; **returns** `(start tensions (C,) N, rotation weight m/rad)`."""
    if not (math.isfinite(max_tension) and max_tension > 0):
        raise ValueError(f"max_tension must be > 0 N, got {max_tension}")
    if not isinstance(options, InverseOptions):
        raise ValueError(f"options must be a cr_jax.InverseOptions, got {type(options).__name__}")
    c = robot.n_cables
    length = float(np.sum(np.asarray(robot.segment_length)))
    w_rot = length if options.rotation_weight is None else float(options.rotation_weight)
    t = np.full(c, 0.5) if initial_tensions is None else np.asarray(initial_tensions, float)
    if t.shape != (c,) or not np.all(np.isfinite(t)) or np.any(t < 0):
        raise ValueError(f"initial_tensions must be {c} finite numbers >= 0 N, got {t}")
    return np.clip(t, 0.0, max_tension), w_rot


@dataclasses.dataclass(frozen=True)
class _Target:
    """The least-squares problem: the statics model and the target with its weights."""

    robot: Robot
    s: np.ndarray  # friction factors (N-1, C)
    iterations: int | None
    solver: StaticsSolver
    position: np.ndarray  # p* (3,) m
    rotation: np.ndarray | None  # R* (3, 3)
    rotation_weight: float  # w m/rad
    regularization: float  # ρ m/N


@dataclasses.dataclass(frozen=True)
class _Point:
    """The residual r (m) and its Jacobian (m/N) at tensions T, with the equilibrium there."""

    tensions: np.ndarray
    ok: bool  # the statics solve converged
    residual: np.ndarray
    jacobian: np.ndarray
    solution: StaticsSolution
    distance: float  # |p_tip - p*| m
    angle: float  # angle of R_tip R*ᵀ, rad (0 without a target rotation)

    @property
    def cost(self) -> float:
        return 0.5 * float(self.residual @ self.residual) if self.ok else math.inf


def _evaluate(target: _Target, tensions: np.ndarray) -> _Point:
    jac = tip_jacobian(target.robot, tensions, friction_bound=target.s,
                       friction_iterations=target.iterations, solver=target.solver, throw=False)
    sol = jac.solution
    p = np.asarray(sol.tip_position)
    res = [p - target.position]
    rows = [np.asarray(jac.position)]
    ang = 0.0
    if target.rotation is not None:
        rv = rotation_vector(np.asarray(sol.tip_rotation) @ target.rotation.T)
        ang = float(np.linalg.norm(rv))
        res.append(target.rotation_weight * rv)
        rows.append(target.rotation_weight * np.asarray(jac.orientation))
    res.append(target.regularization * tensions)
    rows.append(target.regularization * np.eye(tensions.size))
    return _Point(tensions, int(np.asarray(sol.status)) == 0, np.concatenate(res),
                  np.concatenate(rows), sol, float(np.linalg.norm(p - target.position)), ang)


def _damped_step(target, point: _Point, g, free, lam: float, max_tension: float):
    """Trial steps on the free tensions along the gradient g = Jᵀr, damped by λ diag(JᵀJ) with
    λ raised 4x until the cost decreases (20 tries).

    **Returns:** `(the accepted point or None, the new λ)`.
    """
    jf = point.jacobian[:, free]
    jtj = jf.T @ jf
    d = np.maximum(np.diag(jtj), 1e-12 * max(float(np.max(np.diag(jtj))), 1e-300))
    for _ in range(20):
        step = np.zeros(point.tensions.size)
        step[free] = -np.linalg.solve(jtj + lam * np.diag(d), g[free])
        trial = _evaluate(target, np.clip(point.tensions + step, 0.0, max_tension))
        if trial.cost < point.cost:
            return trial, max(lam / 3.0, 1e-9)
        lam *= 4.0
    return None, lam


_NO_DECREASE = "no further decrease (closest point found)"


def _projected_lm(target, point: _Point, max_tension, max_steps, reached):
    """Projected Levenberg-Marquardt from `point`; **returns** `(point, iterations, message)`."""
    lam = 1e-3
    for k in range(1, max_steps + 1):
        if reached(point):
            return point, k - 1, "target reached"
        g = point.jacobian.T @ point.residual
        # Tensions at a bound whose gradient pushes them out of the box stay there.
        held = ((point.tensions <= 0.0) & (g > 0)) | ((point.tensions >= max_tension) & (g < 0))
        if held.all():
            return point, k, "every tension is held at a bound (target out of reach)"
        trial, lam = _damped_step(target, point, g, ~held, lam, max_tension)
        if trial is None:
            return point, k, _NO_DECREASE
        change = point.cost - trial.cost
        point = trial
        if change <= 1e-15 * max(point.cost, 1e-30):
            return point, k, _NO_DECREASE
    return point, max_steps, "step limit reached"


def inverse_statics(
    robot: Robot,
    target_position,
    target_rotation=None,
    *,
    friction_bound="loading",
    friction_iterations: int | None = None,
    solver: StaticsSolver | None = None,
    initial_tensions=None,
    max_tension: float = 20.0,
    options: InverseOptions | None = None,
) -> InverseResult:
    """Tensions (C,) N in [0, max_tension] that bring the tip to `target_position` (3,) m (base
    frame) and, if given, to `target_rotation` (3, 3).

    **Arguments:**
    - `friction_bound`, `friction_iterations`, `solver` (a `StaticsSolver`): the
      statics model and its solver settings, as in `solve_statics`.
    - `initial_tensions` (C,): start (default 0.5 N in every cable); `max_tension` N: the
      upper bound of every tension (the lower is 0).
    - `options`: the Levenberg-Marquardt settings (`InverseOptions`: tolerances, rotation
      weight, regularization, step limit); default `InverseOptions()`.

    **Returns:** an `InverseResult` (`reached=False` with the remaining distance when the target
    is out of reach).
    """
    check_robot(robot)
    p_star, r_star = _check_target(robot, target_position, target_rotation)
    iterations = check_friction_iterations(friction_iterations)
    options = InverseOptions() if options is None else options
    t, w_rot = _check_options(robot, initial_tensions, max_tension, options)
    tol, rotation_tol = options.tol, options.rotation_tol
    s = np.asarray(friction_sign(robot, friction_bound), dtype=np.float64)
    target = _Target(robot, s, iterations, resolve_solver(solver), p_star, r_star, w_rot,
                     options.regularization)

    def reached(point):
        return point.distance <= tol and (r_star is None or point.angle <= rotation_tol)

    start = _evaluate(target, t)
    if not start.ok:
        raise ValueError("inverse statics: the statics solve fails at the initial tensions "
                         f"{t.tolist()}")
    point, k, message = _projected_lm(target, start, max_tension, options.max_steps, reached)
    if reached(point):
        message = "target reached"
    elif "reached" not in message:  # (the iteration limit keeps its own message)
        message = (f"target out of reach: closest tip is {1e3 * point.distance:.3g} mm away "
                   f"(tolerance {1e3 * tol:.3g} mm)") + (
            f", orientation error {math.degrees(point.angle):.3g} deg"
            if r_star is not None else "") + f"; {message}"
    if not point.ok:
        status = CODES["statics_failed"]
    elif reached(point):
        status = CODES["successful"]
    else:
        status = CODES["max_steps_reached" if message == "step limit reached"
                       else "target_out_of_reach"]
    sol = point.solution
    return InverseResult(
        tensions=point.tensions, solution=sol, tip_position=np.asarray(sol.tip_position),
        target_position=p_star, position_error=point.distance, orientation_error=point.angle,
        reached=reached(point), num_steps=k, status=status, message=message,
    )
