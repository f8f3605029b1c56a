"""Displacement-driven (motor) dynamics: the tendon as a massless spring in series with the
robot (`simulate` of `Displacements`). The equations of the stretch are those of the displacement
statics (`cr_jax._statics._stretch`); here the base tension is a function of the state.

Cable j has the rest length Λ_j (unstretched, inside the robot, at zero input) and the base
displacement Δ_j(t) (m, positive = pulled in), so Λ_j − Δ_j of unstretched cable lies between
the base hole and the tie disk. Its segments i have the stretched lengths d_ij(q) and the
tensions T_ij = T_j φ_ij (the friction law's segment tensions, `dynamic_tensions`), and need
λ_j(q, T) = Σ_i d_ij / (1 + c_j T_ij) of unstretched cable (Hooke: stretched = unstretched ·
(1 + cT), c = 1/(E_t A_t)). With the gap g_j = Λ_j − Δ_j − λ_j, measured as the force

    b_j(T) = g_j (1 + c_j T) / (c_j (Λ_j − Δ_j))      (N; = T − x_j without friction),

the base tension solves the smoothed complementarity of the statics, ψ_μ(T_j, b_j(T_j)) = 0,
i.e. T b = μ² with T, b > 0 (μ = `SLACK_SMOOTHING`): a taut cable has b ≈ 0, a slack one
T ≈ 0, and the transition is smooth (T = μ at x = 0, the straight robot at zero input).
Without friction b = T − x exactly, with the taut tension x_j = (ℓ_j − Λ_j + Δ_j) /
(c_j (Λ_j − Δ_j)) = E_t A_t (ℓ − Λ + Δ)/(Λ − Δ), so T = (x + √(x² + 4μ²))/2. With friction
`NEWTON_ITERATIONS` fixed iterations linearise b about the current T (b ≈ αT − x', α = ∂b/∂T,
per cable by one forward-mode pass) and solve ψ_μ(T, αT − x') = 0 exactly; b is increasing in
T (more tension, more stretch), so they converge from the frictionless value like Newton's
method and every iterate stays > 0. With the "stiction" law the segment tensions depend on T
also through β = √(1 + 2tT/F_0); the same iteration handles it.

Energy (`motor_power`, `TendonState.energy`): a segment of unstretched length u at tension T stores
∫ T de = ½ c T² u (e = c T u), so U_tendon = Σ_ij ½ c_j T_ij² d_ij/(1 + c_j T_ij). The motor
takes in unstretched cable at the rate Δ̇ against the base tension: it does the work
T(1 + cT)Δ̇ on the cable and the cable it takes in carries ½cT²Δ̇ of elastic energy out of the
robot, so the energy it puts into the robot's cable is P_motor = Σ_j Δ̇_j (T_j + ½ c_j T_j²)
(= ∂U_tendon/∂Δ at fixed q). The robot receives P_cable = −Σ_j T_j ℓ̇_j, and what the tendons
neither store nor pass on is the heat of the friction at the contacts: its integral is
∫ (P_motor − P_cable) dt − (U_tendon(t) − U_tendon(t0)), plus the law's own dissipation. So
the integrator accumulates ∫ (P_motor − P_cable + dissipation) dt (no derivative of the
tension solve in the vector field) and the samples subtract the change of U_tendon. Without
friction this heat is 0 and K + V + U_tendon − W_motor is constant (a test of U_tendon and
P_motor against the integrated motion), with friction it must not decrease.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .._model import (
    ModelOptions,
    Robot,
    cable_lengths,
    cable_segments,
    dynamic_tensions,
    forward_kinematics,
)
from .._statics import SLACK_SMOOTHING, stretch
from ._profiles import DisplacementProfile

#: Fixed iterations of the base-tension equation with friction, from the frictionless value
#: (b is nearly linear in T: on a bent, moving 4-disk robot the second iterate agrees with the
#: 16th to 1e-13 N for "sat", "smooth" and "stiction").
NEWTON_ITERATIONS = 3


class DisplacementDrive(eqx.Module):
    """What drives a displacement run (the second of the vector field's args, in place of a
    `TensionProfile`): the displacement profile Δ(t) (C,) m and the rest lengths Λ (C,) m."""

    displacements: DisplacementProfile
    rest_lengths: jax.Array

    @property
    def jump_times(self) -> tuple[float, ...]:
        return self.displacements.jump_times


class TendonState(NamedTuple):
    """The cables of a displacement run at one state: `tensions` (C,) N at the base,
    `segment_tensions` (N, C) N, `energy` U_tendon J, `elongation` (C,) m, `slack` (C,) bool
    (the gap side of the complementarity is the larger), `displacements` Δ(t) (C,) m."""

    tensions: jax.Array
    segment_tensions: jax.Array
    energy: jax.Array
    elongation: jax.Array
    slack: jax.Array
    displacements: jax.Array


def _smooth_root(x, slope):
    """T > 0 with T (slope T − x) = μ², the root of ψ_μ(T, slope T − x) (slope > 0)."""
    return (x + jnp.sqrt(x * x + 4.0 * slope * SLACK_SMOOTHING**2)) / (2.0 * slope)


def tendon_state(robot: Robot, drive: DisplacementDrive, model: ModelOptions, t, q, qd,
                 zeta) -> TendonState:
    """The base tensions and the tendons' state at time `t` (s) and (q, q̇) (N, 3), ζ
    (N-1, C) or None (the module docstring)."""
    delta = drive.displacements(t)
    c = robot.tendon_compliance
    free = drive.rest_lengths - delta  # unstretched cable inside the robot, m

    def geometry(x):
        return cable_segments(robot, forward_kinematics(x, robot.segment_length))

    if model.friction.rate_dependent:  # the friction factors follow the sliding rates
        (f, d), (_, d_rate) = jax.jvp(geometry, (q,), (qd,))
    else:
        f, d = geometry(q)
        d_rate = jnp.zeros_like(d)

    def segment_tensions(tensions):
        return dynamic_tensions(robot, tensions, f, d_rate, model, zeta)[2]

    def gap_force(tensions):
        elongation, needed = stretch(robot, d, segment_tensions(tensions))
        return (free - needed) * (1.0 + c * tensions) / (c * free), elongation

    taut = (jnp.sum(d * robot.segment_mask, axis=0) - free) / (c * free)
    tensions = _smooth_root(taut, 1.0)

    def iterate(_, tensions):
        (b, _), (slope, _) = jax.jvp(gap_force, (tensions,), (jnp.ones_like(tensions),))
        slope = jnp.maximum(slope, 1e-3)  # b rises with T; a floor keeps a slack cable finite
        return _smooth_root(slope * tensions - b, slope)

    if not model.friction.frictionless:  # one loop body in the program, not one per iteration
        tensions = jax.lax.fori_loop(0, NEWTON_ITERATIONS, iterate, tensions)
    seg = segment_tensions(tensions)
    b, elongation = gap_force(tensions)
    strain = jnp.maximum(c * seg, 0.0)
    energy = 0.5 * jnp.sum(c * seg * seg * d / (1.0 + strain) * robot.segment_mask)
    return TendonState(tensions=tensions, segment_tensions=seg, energy=energy,
                       elongation=elongation, slack=b > tensions, displacements=delta)


def applied_tensions(robot: Robot, drive, model: ModelOptions, t, q, qd, zeta) -> jax.Array:
    """The base tensions (C,) N at time `t`: `drive(t)` for a `TensionProfile`, from the stretch
    for a `DisplacementDrive`."""
    if isinstance(drive, DisplacementDrive):
        return tendon_state(robot, drive, model, t, q, qd, zeta).tensions
    return drive(t)


def motor_power(robot: Robot, drive: DisplacementDrive, t, tensions) -> jax.Array:
    """P_motor = Σ_j Δ̇_j (T_j + ½ c_j T_j²) (W) at time `t` for the base tensions (C,) N (the
    module docstring)."""
    rate = jax.jvp(drive.displacements, (t,), (jnp.ones_like(t),))[1]
    return jnp.sum(rate * (tensions + 0.5 * robot.tendon_compliance * tensions * tensions))


def tendon_matrices(robot: Robot, drive: DisplacementDrive, model: ModelOptions, t, q, qd,
                    zeta) -> tuple[jax.Array, jax.Array | None]:
    """(K_t, C_t), each (3N, 3N): the stiffness and the velocity damping the tendons add to
    the equations of motion, for `KaneRosenbrock`'s matrix (the stiff part it must hold).

    The tendon force is Q_t ≈ −Σ_j T_j ∇ℓ_j (its direction taken without friction), so
    K_t = Σ_j ∇ℓ_j (∂T_j/∂q)ᵀ and C_t = Σ_j ∇ℓ_j (∂T_j/∂q̇)ᵀ with the exact derivatives of the
    base tensions (forward mode): with a rate friction law the base tension follows the
    friction factors, and so the sliding rates with the slope 1/ḋ_sat (C_t is None for the
    other laws). Without friction K_t = Σ_j σ_j/(c_j(Λ_j − Δ_j)) ∇ℓ_j ∇ℓ_jᵀ (σ the slope of
    the smooth slack root), the Gauss–Newton part of the tendons' stiffness.
    """
    n3 = 3 * robot.n_disks
    grad = jax.jacfwd(lambda x: cable_lengths(robot, x))(q).reshape(robot.n_cables, n3)

    def tensions(x, xd):
        return tendon_state(robot, drive, model, t, x, xd, zeta).tensions

    if not model.friction.rate_dependent:
        by_q = jax.jacfwd(tensions, argnums=0)(q, qd).reshape(robot.n_cables, n3)
        return grad.T @ by_q, None
    by_q, by_qd = jax.jacfwd(tensions, argnums=(0, 1))(q, qd)  # one pass of 6N tangents
    return (grad.T @ by_q.reshape(robot.n_cables, n3),
            grad.T @ by_qd.reshape(robot.n_cables, n3))
