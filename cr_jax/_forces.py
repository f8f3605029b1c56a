"""Generalized active forces (paper eq. 51): elastic, gravity, cables and external loads.

Each term is available on its own and has shape (N, 3) in the units of the coordinates' duals:
N m² for the curvatures (β, γ) [1/m] and N m for the twist ε [rad]. Positive Q_k pushes q_k up.

Deviation from the paper (MODEL_NOTES §3): the elastic term is -∂V/∂q with
V = Σ ½ E Jxx L0 (β² + γ²) + ½ G Jzz ε² / L0. It equals eqs. 24-26 in the plane and for a straight
twisted robot; eq. 25's torsion moments are not the gradient of any potential out of plane.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._cables import cable_segments, cable_wrenches, contact_angles, friction_sign
from ._cables import segment_tensions_exact, segment_tensions_iterated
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
            raise ValueError(f"external load: disk must be in 1..{n} (or -1 for the tip), got {disk}")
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


def _gravity_wrench(robot: Robot, kin: Kinematics):
    forces = robot.disk_mass[:, None] * robot.gravity[None, :]
    return forces, jnp.zeros_like(forces)


def gravity_forces(robot: Robot, kin: Kinematics) -> jax.Array:
    """Generalized gravity forces (eq. 27: m g at every disk centre), (N, 3)."""
    return generalized_forces_from_wrenches(kin, *_gravity_wrench(robot, kin))


def _cable_state(robot, kin, tensions, friction, iterations):
    f, _ = cable_segments(robot, kin)
    eta = contact_angles(f)
    s = friction_sign(robot, friction)
    if iterations is None:
        seg = segment_tensions_exact(robot, tensions, eta, s)
    else:
        seg = segment_tensions_iterated(robot, tensions, eta, s, iterations)
    return f, seg


def cable_forces(
    robot: Robot, kin: Kinematics, tensions: jax.Array, friction="loading",
    iterations: int | None = None,
) -> jax.Array:
    """Generalized cable forces (N, 3) for applied base tensions (C,) N, with belt friction.

    `friction`: "none" | "loading" | "unloading", or the factor s (scalar or (N-1, C) in [-1, 1]).
    `iterations`: None for the exact friction limit, else the paper's iteration count.
    """
    f, seg = _cable_state(robot, kin, tensions, friction, iterations)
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
    f, seg = _cable_state(robot, kin, tensions, friction, iterations)
    ext = jnp.zeros_like(q) if load is None else external_forces(robot, kin, load)
    return ForceTerms(
        elastic=elastic_forces(robot, q),
        gravity=gravity_forces(robot, kin),
        cables=generalized_forces_from_wrenches(kin, *cable_wrenches(robot, kin, f, seg)),
        external=ext,
        segment_tensions=seg,
    )


def active_wrenches(robot, kin, tensions, s, iterations, load):
    """Sum of gravity, cable and external wrenches at the disk centres, and segment tensions."""
    f, seg = _cable_state(robot, kin, tensions, s, iterations)
    fc, mc = cable_wrenches(robot, kin, f, seg)
    fg, _ = _gravity_wrench(robot, kin)
    forces = fc + fg
    moments = mc
    if load is not None:
        forces = forces + load.forces
        moments = moments + load.moments
    return forces, moments, seg


def generalized_forces(
    robot: Robot, q: jax.Array, tensions: jax.Array, friction="loading",
    iterations: int | None = None, load: ExternalLoad | None = None,
) -> jax.Array:
    """Total generalized active force Q(q) (N, 3); statics solves Q = 0 (eq. 51)."""
    kin = forward_kinematics(q, robot.segment_length)
    forces, moments, _ = active_wrenches(robot, kin, tensions, friction, iterations, load)
    return elastic_forces(robot, q) + generalized_forces_from_wrenches(kin, forces, moments)
