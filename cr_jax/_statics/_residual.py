"""The residual that statics drives to zero, its scale, and its forward-difference Jacobian:
shared by the quasi-Newton solve (`_broyden.py`) and the implicit derivative (`_implicit.py`).

The problem data travel as one tuple `params = (robot, tensions, s, load)`: robot, applied
tensions (C,) N, friction factors s (N-1, C) (the friction bound) and an optional
`ExternalLoad`; `iterations` (static) is None for the exact friction limit or the paper's count.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .._model import Robot, static_forces


def angle_scale(robot: Robot) -> jax.Array:
    """(N, 3) factors turning coordinate increments into radians: (L0, L0, 1)."""
    length = robot.segment_length
    return jnp.stack([length, length, jnp.ones_like(length)], -1)


def statics_residual(q, params, iterations):
    """The generalized static force Q(q) (N, 3) (N m per unit of each coordinate)."""
    robot, tensions, s, load = params
    return static_forces(robot, q, tensions, s, iterations, load)[0]


def forward_difference_jacobian(fn, q, r, h):
    """∂fn/∂q (n, n) by forward differences with steps h (n,), from r = fn(q) (n,)."""
    cols = jax.vmap(lambda e: fn(q + e) - r)(jnp.diag(h)) / h[:, None]
    return cols.T
