"""The matrices of the linearly implicit integrators (`newton_blocks`), with the linearised
coupling of the "stiction" law's presliding states ζ with the motion, for the
linearly implicit integrators (`KaneRosenbrock`).

A contact that sticks is a spring: ζ follows the sliding rate, ζ̇ ≈ A q̇, and the tensions
follow ζ, ∂Q_cable/∂ζ = B. Left out of the integrator's matrix, this spring (stiffness
F_c/δ per contact, as stiff as the robot's own bending seen from the cable) bounds the step
like an explicit method; inside it the stage systems keep their size 3N:

    (M/(hγ) + C + hγ (K + K_p)) u_v = M r_v − hγ K r_q + hγ B r_ζ,   u_ζ = hγ (r_ζ + A u_v),

with K_p = −B A, the presliding stiffness in the coordinates.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ._cables import cable_segments, contact_angles, friction_tensions, tension_ratio
from ._friction import sliding_rates
from ._inertia import mass_matrix_composite
from ._kane import check_friction_state
from ._kane_jacobian import (
    distal_sum,
    segment_length_jacobian,
    tension_sensitivity,
    velocity_damping_matrix,
)
from ._kinematics import Kinematics, forward_kinematics, partial_velocities
from ._options import ModelOptions
from ._robot import Robot
from ._stiction import PRESLIDING_REFERENCE_LOAD, presliding_scale, stiction_factor


class PreslidingCoupling(eqx.Module):
    """A and B of the module docstring at one state, in factored form.

    `dmat` (N, C, 3N) ∂d/∂q; `sensitivity` (N, N-1, C) ∂T/∂s; `gain` (N-1, C) ∂ζ̇/∂ḋ_dsk
    (1/m); `dsdz` (N-1, C) ∂s/∂ζ (1/β inside the band, 0 where the clip holds s at ±1);
    `distal` (N-1, N, C) ∂ḋ_dsk/∂ḋ.
    """

    dmat: jax.Array
    sensitivity: jax.Array
    gain: jax.Array
    dsdz: jax.Array
    distal: jax.Array

    def rate(self, qd: jax.Array) -> jax.Array:
        """A q̇ (N-1, C) for q̇ (3N,)."""
        seg_rate = jnp.einsum("ijk,k->ij", self.dmat, qd)
        return self.gain * jnp.einsum("inc,nc->ic", self.distal, seg_rate)

    def force(self, zeta: jax.Array) -> jax.Array:
        """B ζ (3N,) for ζ (N-1, C): the generalized cable force of a change of the states."""
        dt = jnp.einsum("kic,ic->kc", self.sensitivity, self.dsdz * zeta)
        return -jnp.einsum("kca,kc->a", self.dmat, dt)

    def stiffness(self) -> jax.Array:
        """K_p = −B A (3N, 3N)."""
        w = jnp.einsum("kic,ic,ilc->ckl", self.sensitivity, self.dsdz * self.gain, self.distal)
        return jnp.einsum("kca,ckl,lcb->ab", self.dmat, w, self.dmat)


def presliding_coupling(robot: Robot, kin: Kinematics, qd: jax.Array, applied: jax.Array,
                        zeta: jax.Array) -> PreslidingCoupling:
    """`PreslidingCoupling` at the pose `kin`, rates q̇ (N, 3), applied tensions (C,) N >= 0 and
    presliding states ζ (N-1, C)."""
    n3 = 3 * robot.n_disks
    v, w = partial_velocities(kin)
    f, _ = cable_segments(robot, kin)
    eta = contact_angles(f)
    dmat = segment_length_jacobian(robot, kin, v, w, f)
    slide = sliding_rates(robot, jnp.einsum("ijk,k->ij", dmat, qd.reshape(n3)))
    beta = presliding_scale(robot, eta, applied)
    s = stiction_factor(robot, zeta, beta)
    seg = friction_tensions(robot, applied, eta, s, None)
    limit = tension_ratio(robot, eta) * (seg[:-1] + seg[1:])
    scale = robot.presliding_length * PRESLIDING_REFERENCE_LOAD
    gain = limit / (scale * beta) * (1.0 - jnp.sign(slide) * zeta / beta)
    inside = jnp.abs(zeta) < beta
    dsdz = jnp.where(inside, 1.0 / beta, 0.0) * robot.contact_mask
    return PreslidingCoupling(dmat=dmat, sensitivity=tension_sensitivity(robot, seg, eta, s),
                              gain=gain, dsdz=dsdz, distal=distal_sum(robot))


def newton_blocks(robot: Robot, q: jax.Array, qd: jax.Array, tensions: jax.Array,
                  options: ModelOptions, friction_state: jax.Array | None = None):
    """(M(q), C(q, q̇), coupling): the mass matrix and the velocity damping matrix
    C = −∂Q/∂q̇ (`velocity_damping_matrix`), each (3N, 3N), for the linearly implicit
    integrators; `coupling` is the `PreslidingCoupling` of the "stiction" law at the presliding
    states `friction_state` ζ (N-1, C) (None for the other laws).

    With the elastic stiffness K = diag(`Robot.stiffness`) they give the approximation
    ∂q̈/∂q ≈ −M⁻¹K, ∂q̈/∂q̇ ≈ −M⁻¹C of the stiff part of the equations of motion (the
    elastic modes, the Kelvin–Voigt damping and the friction band near rest) at the cost of
    about one vector-field evaluation, without forming M⁻¹. `tensions` (C,) N at the base.
    """
    kin = forward_kinematics(q, robot.segment_length)
    applied = jnp.maximum(jnp.asarray(tensions, dtype=q.dtype), 0.0)
    damp, _ = velocity_damping_matrix(robot, kin, qd, applied, options)
    coupling = None
    if options.friction == "stiction":
        zeta = check_friction_state(robot, friction_state, q.dtype)
        coupling = presliding_coupling(robot, kin, qd, applied, zeta)
    return mass_matrix_composite(robot, kin), damp, coupling
