"""A cheap check that a converged equilibrium is a shape a real robot can take.

The model knows no contact between disks: Q(q) = 0 has solutions in which neighbouring disks
overlap or the backbone passes through itself (e.g. 132° of bend in one 30 mm subsegment at
1e6 N). Two tests, O(N C + N²) on the disk poses:

- *neighbouring disks collide*: on the inside of a bend the holes of consecutive disks close in;
  a cable segment shorter than `min_hole_gap` · L0 means the disks (which extend beyond their
  holes and have a thickness) would touch there. For the paper's robot the default 0.1 is passed
  at about 120° of bend in one subsegment.
- *the backbone passes through itself*: two disk centres (the base included) that are not
  neighbours closer than half the shortest subsegment length.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._model import Kinematics, Robot, cable_segments
from ._solution import CONVERGED, IMPLAUSIBLE_SHAPE


def implausible_shape(robot: Robot, kin: Kinematics, min_hole_gap) -> jax.Array:
    """True (a traced bool ()) if the shape `kin` fails one of the tests of the module
    docstring; `min_hole_gap` is a fraction of the subsegment length (dimensionless)."""
    _, d = cable_segments(robot, kin)
    length = robot.segment_length
    collide = jnp.any(robot.segment_mask & (d < min_hole_gap * length[:, None]))
    centres = kin.positions  # (N+1, 3), the base first
    gap2 = jnp.sum((centres[:, None, :] - centres[None, :, :]) ** 2, axis=-1)
    index = np.arange(robot.n_disks + 1)
    apart = np.abs(index[:, None] - index[None, :]) >= 2  # static: non-neighbours
    crossed = jnp.any(apart & (gap2 < (0.5 * jnp.min(length)) ** 2))
    return collide | crossed


def flag_implausible(robot: Robot, kin: Kinematics, solver, status) -> jax.Array:
    """`status`, with a converged shape that fails `implausible_shape` (at
    `solver.min_hole_gap`) turned into `IMPLAUSIBLE_SHAPE`."""
    implausible = implausible_shape(robot, kin, solver.min_hole_gap)
    return jnp.where((status == CONVERGED) & implausible, IMPLAUSIBLE_SHAPE, status)
