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

import math

import equinox as eqx
import numpy as np

from .._model import Robot, friction_sign
from .._statics import StaticsSolution
from .._validation import check_friction_iterations
from ._derivatives import tip_jacobian


class InverseResult(eqx.Module):
    """Result of `inverse_statics`.

    - `tensions` (C,) N: the best tensions found (0 <= T <= T_max).
    - `solution`: the `StaticsSolution` at those tensions.
    - `tip_position` (3,) m; `target_position` (3,) m; `position_error` m = |p_tip - p*|.
    - `orientation_error` rad: angle of R_tip R*ᵀ (0 without a target rotation).
    - `reached`: position_error <= tol (and orientation_error <= rotation_tol if given).
    - `iterations`, `converged` (the last statics solve converged), `message`.
    """

    tensions: np.ndarray
    solution: StaticsSolution
    tip_position: np.ndarray
    target_position: np.ndarray
    position_error: float
    orientation_error: float
    reached: bool
    iterations: int
    converged: bool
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


def inverse_statics(
    robot: Robot,
    target_position,
    target_rotation=None,
    *,
    friction="loading",
    friction_iterations: int | None = None,
    initial_tensions=None,
    max_tension: float = 20.0,
    tol: float = 1e-4,
    rotation_tol: float = 1e-2,
    rotation_weight: float | None = None,
    regularization: float = 1e-6,
    max_iterations: int = 60,
) -> InverseResult:
    """Tensions (C,) N in [0, max_tension] that bring the tip to `target_position` (3,) m (base
    frame) and, if given, to `target_rotation` (3, 3).

    **Arguments:**
    - `friction`, `friction_iterations`: the friction model of the statics (as in
      `solve_statics`).
    - `initial_tensions` (C,): start (default 0.5 N in every cable).
    - `tol` m, `rotation_tol` rad: the target counts as reached within these.
    - `rotation_weight` m/rad: weight of orientation errors against position errors (default:
      the robot length).
    - `regularization` ρ m/N: adds ρ T to the residual (prefers low tensions; at the default a
      10 N solution moves the optimum by ~1e-9 m).

    **Returns:** an `InverseResult` (`reached=False` with the remaining distance when the target
    is out of reach).
    """
    p_star, r_star = _check_target(robot, target_position, target_rotation)
    iterations = check_friction_iterations(friction_iterations)
    if not (math.isfinite(max_tension) and max_tension > 0):
        raise ValueError(f"max_tension must be > 0 N, got {max_tension}")
    for name, v in (("tol", tol), ("rotation_tol", rotation_tol)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be > 0, got {v}")
    if not (math.isfinite(regularization) and regularization >= 0):
        raise ValueError(f"regularization must be >= 0 m/N, got {regularization}")
    if isinstance(max_iterations, bool) or int(max_iterations) < 1:
        raise ValueError(f"max_iterations must be >= 1, got {max_iterations}")
    c = robot.n_cables
    length = float(np.sum(np.asarray(robot.segment_length)))
    w_rot = length if rotation_weight is None else float(rotation_weight)
    if not (math.isfinite(w_rot) and w_rot > 0):
        raise ValueError(f"rotation_weight must be > 0 m/rad, got {rotation_weight}")
    s = np.asarray(friction_sign(robot, friction), dtype=np.float64)
    t = np.full(c, 0.5) if initial_tensions is None else np.asarray(initial_tensions, float)
    if t.shape != (c,) or not np.all(np.isfinite(t)) or np.any(t < 0):
        raise ValueError(f"initial_tensions must be {c} finite numbers >= 0 N, got {t}")
    t = np.clip(t, 0.0, max_tension)

    def evaluate(tensions):
        jac = tip_jacobian(robot, tensions, friction=s, friction_iterations=iterations,
                           throw=False)
        sol = jac.solution
        ok = int(np.asarray(sol.status)) == 0
        p = np.asarray(sol.tip_position)
        res = [p - p_star]
        rows = [np.asarray(jac.position)]
        ang = 0.0
        if r_star is not None:
            rv = rotation_vector(np.asarray(sol.tip_rotation) @ r_star.T)
            ang = float(np.linalg.norm(rv))
            res.append(w_rot * rv)
            rows.append(w_rot * np.asarray(jac.orientation))
        res.append(regularization * tensions)
        rows.append(regularization * np.eye(c))
        r = np.concatenate(res)
        return ok, r, np.concatenate(rows), sol, float(np.linalg.norm(p - p_star)), ang

    def is_reached(dist, ang):
        return dist <= tol and (r_star is None or ang <= rotation_tol)

    ok, r, jm, sol, dist, ang = evaluate(t)
    if not ok:
        raise ValueError("inverse statics: the statics solve fails at the initial tensions "
                         f"{t.tolist()}")
    cost = 0.5 * float(r @ r)
    lam = 1e-3
    message = "iteration limit reached"
    k = 0
    for k in range(1, max_iterations + 1):
        if is_reached(dist, ang):
            message = "target reached"
            k -= 1
            break
        g = jm.T @ r
        # Tensions at a bound whose gradient pushes them out of the box stay there.
        held = ((t <= 0.0) & (g > 0)) | ((t >= max_tension) & (g < 0))
        free = ~held
        if not free.any():
            message = "every tension is held at a bound (target out of reach)"
            break
        jf = jm[:, free]
        jtj = jf.T @ jf
        d = np.maximum(np.diag(jtj), 1e-12 * max(float(np.max(np.diag(jtj))), 1e-300))
        accepted = False
        for _ in range(20):
            step = np.zeros(c)
            step[free] = -np.linalg.solve(jtj + lam * np.diag(d), g[free])
            t_new = np.clip(t + step, 0.0, max_tension)
            ok_n, r_n, jm_n, sol_n, dist_n, ang_n = evaluate(t_new)
            cost_n = 0.5 * float(r_n @ r_n) if ok_n else math.inf
            if cost_n < cost:
                accepted = True
                lam = max(lam / 3.0, 1e-9)
                break
            lam *= 4.0
        if not accepted:
            message = "no further decrease (closest point found)"
            break
        change = cost - cost_n
        t, r, jm, sol, dist, ang, cost = t_new, r_n, jm_n, sol_n, dist_n, ang_n, cost_n
        if change <= 1e-15 * max(cost, 1e-30):
            message = "no further decrease (closest point found)"
            break
    reached = is_reached(dist, ang)
    if reached:
        message = "target reached"
    elif "reached" not in message:
        message = (f"target out of reach: closest tip is {1e3 * dist:.3g} mm away "
                   f"(tolerance {1e3 * tol:.3g} mm)") + (
            f", orientation error {math.degrees(ang):.3g} deg" if r_star is not None else "") + (
            f"; {message}")
    return InverseResult(
        tensions=t, solution=sol, tip_position=np.asarray(sol.tip_position),
        target_position=p_star, position_error=dist, orientation_error=ang, reached=reached,
        iterations=k, converged=int(np.asarray(sol.status)) == 0, message=message,
    )
