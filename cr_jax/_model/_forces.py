"""Generalized active forces (paper eq. 51): elastic, gravity, cables and external loads.

Each term is available on its own and has shape (N, 3) in the units of the coordinates' duals:
N m² for the curvatures (β, γ) [1/m] and N m for the twist ε [rad]. Positive Q_k pushes q_k up.

Deviation from the paper (docs/model.md): the elastic term is -∂V/∂q with
V = Σ ½ E Jxx L0 (β² + γ²) + ½ G Jzz ε² / L0. It equals eqs. 24-26 in the plane and for a straight
twisted robot; eq. 25's torsion moments are not the gradient of any potential out of plane.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._cables import cable_state, cable_wrenches, friction_sign
from ._kinematics import Kinematics, forward_kinematics, generalized_forces_from_wrenches
from ._robot import Robot


class ExternalLoad(eqx.Module):
    """Forces (N, 3) N at the disk centres and moments (N, 3) N m, both in the base frame."""

    forces: jax.Array
    moments: jax.Array

    @classmethod
    def zero(cls, robot: Robot) -> ExternalLoad:
        z = jnp.zeros((robot.n_disks, 3))
        return cls(z, z)

    @classmethod
    def at_disk(cls, robot: Robot, disk: int, force=(0.0, 0.0, 0.0), moment=(0.0, 0.0, 0.0)):
        """A force (3,) N and moment (3,) N m (base frame) on disk `disk` (1..N; -1 = tip)."""
        n = robot.n_disks
        index = n if disk == -1 else disk
        if not isinstance(index, (int, np.integer)) or not 1 <= index <= n:
            raise ValueError(f"external load: disk must be in 1..{n} (or -1 for the tip), "
                             f"got {disk}")
        f = jnp.asarray(force, dtype=jnp.float64)
        m = jnp.asarray(moment, dtype=jnp.float64)
        if f.shape != (3,) or m.shape != (3,):
            raise ValueError(f"external load: force and moment must have shape (3,), got "
                             f"{f.shape} and {m.shape}")
        z = jnp.zeros((n, 3))
        return cls(z.at[index - 1].set(f), z.at[index - 1].set(m))

    @classmethod
    def tip(cls, robot: Robot, force=(0.0, 0.0, 0.0), moment=(0.0, 0.0, 0.0)) -> ExternalLoad:
        return cls.at_disk(robot, -1, force, moment)


def elastic_forces(robot: Robot, q: jax.Array) -> jax.Array:
    """-∂V_elastic/∂q = -(E Jxx L0 β, E Jxx L0 γ, G Jzz ε / L0), (N, 3)."""
    return -robot.stiffness * q


def elastic_energy(robot: Robot, q: jax.Array) -> jax.Array:
    """V_elastic = Σ ½ E Jxx L0 (β² + γ²) + ½ G Jzz ε² / L0, J."""
    return 0.5 * jnp.sum(robot.stiffness * q * q)


def gravity_energy(robot: Robot, kin: Kinematics) -> jax.Array:
    """V_gravity = -Σ m_i g·p_i, J (zero for the straight robot when g ⟂ z0)."""
    return -jnp.sum(robot.disk_mass * (kin.positions[1:] @ robot.gravity))


def gravity_wrench(robot: Robot) -> jax.Array:
    """Gravity forces m_i g (N, 3) N at the disk centres (no moments)."""
    return robot.disk_mass[:, None] * robot.gravity[None, :]


def gravity_forces(robot: Robot, kin: Kinematics) -> jax.Array:
    """Generalized gravity forces (eq. 27: m g at every disk centre), (N, 3)."""
    forces = gravity_wrench(robot)
    return generalized_forces_from_wrenches(kin, forces, jnp.zeros_like(forces))


def disk_wrenches(robot: Robot, cable_forces: jax.Array, cable_moments: jax.Array,
                  load: ExternalLoad | None = None, inertial=None) -> tuple[jax.Array, jax.Array]:
    """Total force (N, 3) N and moment (N, 3) N m on every disk: the inertial wrench (a pair of
    (N, 3) arrays, Kane's dynamics only) + gravity + the cables' wrench + the external load.

    This is the one place where the loads on the disks are put together: statics, Kane's
    equations, their Jacobian blocks and the modal stiffness all call it.
    """
    forces = gravity_wrench(robot)
    moments = cable_moments
    if inertial is not None:
        forces = inertial[0] + forces
        moments = inertial[1] + moments
    forces = forces + cable_forces
    if load is not None:
        forces = forces + load.forces
        moments = moments + load.moments
    return forces, moments


def static_forces(robot: Robot, q: jax.Array, tensions: jax.Array, s: jax.Array,
                  iterations: int | None = None, load: ExternalLoad | None = None):
    """Total generalized static force Q(q) (N, 3) and the segment tensions (N, C) N.

    Q = −K q + the generalized forces of gravity, cables (friction factors s (N-1, C) held
    fixed) and the external load; statics solves Q = 0 and modal analysis linearises it.
    """
    kin = forward_kinematics(q, robot.segment_length)
    f, _, seg = cable_state(robot, kin, tensions, s, iterations)
    forces, moments = disk_wrenches(robot, *cable_wrenches(robot, kin, f, seg), load)
    return elastic_forces(robot, q) + generalized_forces_from_wrenches(kin, forces, moments), seg


def cable_forces(
    robot: Robot, kin: Kinematics, tensions: jax.Array, friction="loading",
    iterations: int | None = None,
) -> jax.Array:
    """Generalized cable forces (N, 3) for applied base tensions (C,) N, with belt friction.

    `friction`: "none" | "loading" | "unloading", or the factor s (scalar or (N-1, C) in [-1, 1]).
    `iterations`: None for the exact friction limit, else the paper's iteration count.
    """
    f, _, seg = cable_state(robot, kin, tensions, friction_sign(robot, friction), iterations)
    return generalized_forces_from_wrenches(kin, *cable_wrenches(robot, kin, f, seg))


def external_forces(robot: Robot, kin: Kinematics, load: ExternalLoad) -> jax.Array:
    """Generalized forces (N, 3) of an `ExternalLoad`."""
    return generalized_forces_from_wrenches(kin, load.forces, load.moments)


class ForceTerms(eqx.Module):
    """The generalized active forces, each (N, 3), and the cable segment tensions (N, C) N."""

    elastic: jax.Array
    gravity: jax.Array
    cables: jax.Array
    external: jax.Array
    segment_tensions: jax.Array

    @property
    def total(self) -> jax.Array:
        return self.elastic + self.gravity + self.cables + self.external


def force_terms(
    robot: Robot, q: jax.Array, tensions: jax.Array, friction="loading",
    iterations: int | None = None, load: ExternalLoad | None = None,
) -> ForceTerms:
    """Every generalized active force at configuration q (N, 3), separately (for inspection)."""
    kin = forward_kinematics(q, robot.segment_length)
    f, _, seg = cable_state(robot, kin, tensions, friction_sign(robot, friction), iterations)
    ext = jnp.zeros_like(q) if load is None else external_forces(robot, kin, load)
    return ForceTerms(
        elastic=elastic_forces(robot, q),
        gravity=gravity_forces(robot, kin),
        cables=generalized_forces_from_wrenches(kin, *cable_wrenches(robot, kin, f, seg)),
        external=ext,
        segment_tensions=seg,
    )


def generalized_forces(
    robot: Robot, q: jax.Array, tensions: jax.Array, friction="loading",
    iterations: int | None = None, load: ExternalLoad | None = None,
) -> jax.Array:
    """Total generalized active force Q(q) (N, 3); statics solves Q = 0 (eq. 51)."""
    return static_forces(robot, q, tensions, friction_sign(robot, friction), iterations, load)[0]
