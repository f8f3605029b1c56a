"""What a displacement-controlled statics solve returns: `DisplacementSolution`."""

from __future__ import annotations

from typing import final

import equinox as eqx
import jax

from ._solution import StaticsSolution


@final
class DisplacementSolution(eqx.Module):
    """A static equilibrium for given cable displacements (a batch of them under `vmap`, with a
    leading batch axis on every field).

    - `statics`: the equilibrium as a `StaticsSolution` (q, disk poses, segment tensions, and
      `residual`, `num_steps`, `status`, `load_fraction` of the joint (q, T) solve: `residual`
      is the largest of the equilibrium rows, N m per radian, and of the complementarity rows
      as the moment of their tension error at the hole radius, N m). The tension solve at
      `tensions` gives the same equilibrium.
    - `tensions` (C,) N: the applied base tension each cable ends up with (>= 0; a slack cable
      has ~0: below 1e-12 N at 1 mm of slack, see `SLACK_SMOOTHING`).
    - `slack` (C,) bool: the cable is slack (its spare length, not its tension, is what the
      complementarity leaves positive).
    - `gap` (C,) m: the spare unstretched length of each cable (0 where taut, > 0 where slack).
    - `elongation` (C,) m: the stretch of each cable inside the robot (0 for an inextensible
      one), Σ_i d_i c T_i / (1 + c T_i) over its segments.

    The properties `q`, `disk_positions`, `disk_rotations`, `segment_tensions`, `tip_position`,
    `tip_rotation`, `residual`, `num_steps`, `status`, `converged`, `load_fraction` and
    `message` are those of `statics`.
    """

    statics: StaticsSolution
    tensions: jax.Array
    slack: jax.Array
    gap: jax.Array
    elongation: jax.Array

    @property
    def q(self) -> jax.Array:
        return self.statics.q

    @property
    def disk_positions(self) -> jax.Array:
        return self.statics.disk_positions

    @property
    def disk_rotations(self) -> jax.Array:
        return self.statics.disk_rotations

    @property
    def segment_tensions(self) -> jax.Array:
        return self.statics.segment_tensions

    @property
    def tip_position(self) -> jax.Array:
        return self.statics.tip_position

    @property
    def tip_rotation(self) -> jax.Array:
        return self.statics.tip_rotation

    @property
    def residual(self) -> jax.Array:
        return self.statics.residual

    @property
    def num_steps(self) -> jax.Array:
        return self.statics.num_steps

    @property
    def status(self) -> jax.Array:
        return self.statics.status

    @property
    def load_fraction(self) -> jax.Array:
        return self.statics.load_fraction

    @property
    def converged(self) -> jax.Array:
        return self.statics.converged

    @property
    def message(self) -> str:
        return self.statics.message
