"""Cables: routing through the disk holes, contact angles, tensions with belt friction, and the
forces and moments the cables put on the disks (paper eqs. 28-40, corrected; see docs/model.md).

Shapes: N disks, C cables. Segment i (row i-1, i = 1..N) runs from the hole in disk i-1 to the hole
in disk i; contact i (row i-1, i = 1..N-1) is where the cable bends through disk i. Rows past a
cable's tie disk carry no tension.

Friction sign: tension changes across disk i as T_{i+1} = T_i + s |F_fr,i| with
|F_fr| = (T_i + T_{i+1}) tanh(μη/2). s = -1 while loading (tension falls toward the tip), +1 while
unloading, 0 without friction, and sat(ḋ/ḋ_sat) in dynamics. The paper's eq. 37 prints the
opposite sign, which would make friction generate energy.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from . import _vec3 as v3
from ._kinematics import Kinematics, forward_kinematics
from ._robot import Robot

FRICTION_MODES = {"none": 0.0, "loading": -1.0, "unloading": 1.0}


def safe_norm(x: jax.Array, axis: int = -1) -> jax.Array:
    """Euclidean norm whose gradient is 0 (not NaN) at x = 0."""
    sq = jnp.sum(x * x, axis=axis) if axis != -1 else v3.dot(x, x)
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def hole_positions(robot: Robot, kin: Kinematics) -> jax.Array:
    """Hole positions in the base frame, (N+1, C, 3) m, including the base disk 0."""
    r = robot.hole_vectors  # (C, 3)
    return kin.positions[:, None, :] + v3.matvec(kin.rotations[:, None], r[None])


def cable_segments(robot: Robot, kin: Kinematics) -> tuple[jax.Array, jax.Array]:
    """Straight cable segments between holes (eqs. 29-30).

    **Returns:** `(f, d)`: unit directions f (N, C, 3) from hole i-1 to hole i, and lengths
    d (N, C) m. Both are geometric and defined for every row, also past the tie disk.
    """
    h = hole_positions(robot, kin)
    seg = h[1:] - h[:-1]
    d = safe_norm(seg)
    # Holes never coincide for a physical shape (d ~ L0); the guard only keeps gradients finite.
    f = seg / jnp.where(d > 0, d, 1.0)[..., None]
    return f, d


def cable_lengths(robot: Robot, q_or_kin) -> jax.Array:
    """Path length of each cable from the base hole to its tie disk, (C,) m."""
    kin = q_or_kin if isinstance(q_or_kin, Kinematics) else forward_kinematics(
        q_or_kin, robot.segment_length
    )
    _, d = cable_segments(robot, kin)
    return jnp.sum(d * robot.segment_mask, axis=0)


def contact_angles(f: jax.Array) -> jax.Array:
    """Angle η (N-1, C) rad between consecutive segments, η = 2 asin(|f_{i+1} - f_i| / 2).

    Equal to arccos(f_i·f_{i+1}) (eq. 32) but with a finite derivative at η = 0 (straight robot),
    where arccos has an infinite one.
    """
    chord = safe_norm(f[1:] - f[:-1])
    return 2.0 * jnp.arcsin(jnp.minimum(0.5 * chord, 1.0))


def friction_sign(robot: Robot, friction) -> jax.Array:
    """The friction factor s as a (N-1, C) array: a mode name, a scalar or an array in [-1, 1]."""
    shape = (robot.n_disks - 1, robot.n_cables)
    if isinstance(friction, str):
        if friction not in FRICTION_MODES:
            raise ValueError(
                f"friction must be one of {sorted(FRICTION_MODES)} or a number in [-1, 1], "
                f"got {friction!r}"
            )
        return np.full(shape, FRICTION_MODES[friction])  # numpy: no device op per call
    if not isinstance(friction, jax.core.Tracer):
        v = np.asarray(friction, dtype=np.float64)
        if not np.all(np.isfinite(v)) or np.any(np.abs(v) > 1.0):
            raise ValueError(
                f"friction factor s must be finite and in [-1, 1] (-1 loading, +1 unloading), "
                f"got {v}"
            )
    s = jnp.asarray(friction, dtype=jnp.float64)
    if s.ndim == 1 and s.shape == (robot.n_cables,):
        s = s[None, :]
    try:
        return jnp.broadcast_to(s, shape)
    except ValueError as err:
        raise ValueError(
            f"friction array must broadcast to (N-1, C) = {shape}, got shape {s.shape}"
        ) from err


def tension_ratio(robot: Robot, eta: jax.Array) -> jax.Array:
    """Per-contact factor t = tanh(μη/2) (N-1, C), masked to 0 where the cable does not rub."""
    return jnp.tanh(0.5 * robot.friction_coefficient * eta) * robot.contact_mask * 1.0


def segment_tensions_exact(
    robot: Robot, applied: jax.Array, eta: jax.Array, s: jax.Array
) -> jax.Array:
    """Limit of the friction fixed point for fixed geometry: T_{i+1} = T_i (1 + s t)/(1 - s t).

    **Arguments:** `applied` (C,) N at the base; `eta` (N-1, C) rad; `s` (N-1, C) in [-1, 1].
    **Returns:** segment tensions (N, C) N, zero past each tie disk. For s = -1 this is the capstan
    law T_{i+1} = T_i e^{-μη}.
    """
    t = tension_ratio(robot, eta)
    st = s * t
    ratio = (1.0 + st) / (1.0 - st)
    ones = jnp.ones((1, robot.n_cables), dtype=ratio.dtype)
    factor = jnp.cumprod(jnp.concatenate([ones, ratio], axis=0), axis=0)
    return applied[None, :] * factor * robot.segment_mask


def segment_tensions_iterated(
    robot: Robot, applied: jax.Array, eta: jax.Array, s: jax.Array, iterations: int
) -> jax.Array:
    """The paper's fixed-point iteration for the segment tensions (N, C) N (Section IV-D).

    Iteration 1 is constant tension T_app (as in Table II); each further iteration evaluates every
    friction magnitude (T_i + T_{i+1}) tanh(μη/2) from the previous tensions and re-accumulates the
    tensions from the base. `iterations` >= 1 is static; it converges geometrically to
    `segment_tensions_exact`.
    """
    if iterations < 1:
        raise ValueError(f"friction iterations must be >= 1, got {iterations}")
    t = tension_ratio(robot, eta)
    mask = robot.segment_mask * 1.0
    tensions0 = applied[None, :] * mask

    def update(_, tensions):
        friction = s * (tensions[:-1] + tensions[1:]) * t
        zeros = jnp.zeros((1, robot.n_cables), dtype=tensions.dtype)
        steps = jnp.concatenate([zeros, friction], axis=0)
        return (applied[None, :] + jnp.cumsum(steps, axis=0)) * mask

    return jax.lax.fori_loop(0, iterations - 1, update, tensions0)


def friction_tensions(
    robot: Robot, applied: jax.Array, eta: jax.Array, s: jax.Array, iterations: int | None
) -> jax.Array:
    """Segment tensions (N, C) N for applied base tensions (C,) N, contact angles `eta` and
    friction factors `s` (N-1, C): the exact limit of the friction fixed point
    (`iterations=None`) or the paper's estimate after `iterations` rounds."""
    if iterations is None:
        return segment_tensions_exact(robot, applied, eta, s)
    return segment_tensions_iterated(robot, applied, eta, s, iterations)


def cable_state(
    robot: Robot, kin: Kinematics, applied: jax.Array, s: jax.Array, iterations: int | None
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Segment directions f (N, C, 3), contact angles η (N-1, C) rad and segment tensions
    (N, C) N at the pose `kin`, for applied tensions (C,) N and friction factors s (N-1, C)."""
    f, _ = cable_segments(robot, kin)
    eta = contact_angles(f)
    return f, eta, friction_tensions(robot, applied, eta, s, iterations)


def segment_tensions(
    robot: Robot,
    kin: Kinematics,
    applied: jax.Array,
    friction="loading",
    iterations: int | None = None,
) -> jax.Array:
    """Tension (N, C) N in every cable segment at the pose `kin`.

    `iterations=None` gives the exact limit of the friction iteration; an int gives the paper's
    fixed-point estimate after that many iterations (iteration 1 = constant tension).
    """
    return cable_state(robot, kin, applied, friction_sign(robot, friction), iterations)[2]


def cable_wrenches(
    robot: Robot, kin: Kinematics, f: jax.Array, tensions: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Contact forces (N, 3) N at the disk centres and their moments (N, 3) N m (eqs. 39-40).

    Disk i gets T_{i+1} f_{i+1} - T_i f_i from each cable (just -T_i f_i at the tie disk), acting at
    the hole, hence a moment (R_i r_j) × F about the disk centre.
    """
    pull = tensions[..., None] * f  # (N, C, 3), force of segment i on disk i is -pull
    distal = jnp.concatenate([pull[1:], jnp.zeros_like(pull[:1])], axis=0)
    per_cable = distal - pull  # (N, C, 3)
    arms = v3.matvec(kin.rotations[1:, None], robot.hole_vectors[None])
    forces = jnp.sum(per_cable, axis=1)
    moments = jnp.sum(v3.cross(arms, per_cable), axis=1)
    return forces, moments
