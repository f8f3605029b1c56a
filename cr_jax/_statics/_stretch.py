"""The equations of displacement-controlled statics: the stretch of each cable and the smooth
complementarity that lets a cable go slack (shared by the solve in `_displacement.py` and its
implicit derivatives).

Unknowns: the coordinates q (N, 3) and the applied base tensions T (C,) N. Inputs: the base
displacement Δ_j (m, positive = pulled in) of each cable, an optional pre-tension T_p,j >= 0 N,
the tendon compliance c_j = 1/(E_t A_t)_j (1/N; 0 = inextensible, `Robot.tendon_compliance`).

- Rest length (the unstretched cable inside the robot at zero input):
  Λ_j = ℓ_j(0) / (1 + c_j T_p,j), with ℓ_j(0) the path length at the straight robot (there
  the contact angles are 0, so a pre-tension is the same in every segment). Pulling in Δ_j
  leaves Λ_j − Δ_j of unstretched cable between the base hole and the tie disk.
- Stretch (Hooke, per segment i with stretched length d_i(q) and tension T_ij = T_j φ_ij(q) from
  the capstan factors of `friction_tensions`): its unstretched length is d_i / (1 + c_j T_ij),
  so the cable needs λ_j(q, T) = Σ_i d_i (1 − ε_ij) of unstretched cable, with the strain
  measure ε = cT/(1 + cT) (for T < 0, reached only during iterations, ε = cT, its C¹
  continuation). The elongation is e_j = ℓ_j(q) − λ_j = Σ_i d_i ε_ij ≈ Σ_i T_ij d_i / (E_t A_t)
  to first order.
- Gap: g_j = Λ_j − Δ_j − λ_j(q, T), m: the spare unstretched length. A taut cable has g_j = 0
  and T_j >= 0, a slack one g_j > 0 and T_j = 0: the complementarity T_j >= 0, g_j >= 0,
  T_j g_j = 0. Without friction and taut: T_j = E_t A_t (ℓ_j(q) − Λ_j + Δ_j) / (Λ_j − Δ_j).
  For c_j = 0 the gap is the kinematic condition ℓ_j(q) <= Λ_j − Δ_j and T_j its multiplier.
- Complementarity, smoothed Fischer–Burmeister: with a = T_j (N) and b = k g_j (N),
  k = `GAP_STIFFNESS`, ψ_μ(a, b) = a + b − sqrt(a² + b² + 2μ²) = 0 ⟺ a > 0, b > 0, a b = μ²,
  μ = `SLACK_SMOOTHING`. ψ_μ is smooth everywhere (also at the corner a = b = 0, the
  straight robot at zero input), so the Jacobians of the solve and of the implicit
  derivatives exist. Its effect: a slack cable with gap g carries T = μ²/(k g) (1e-12 N at
  1 mm of slack); a cable exactly at the transition (g = 0, e.g. zero input without gravity)
  carries T = μ = 1e-6 N; a taut cable's gap is μ²/(k T) (1e-15 m at 1 N). A cable counts as
  slack when k g_j > T_j (the gap side of the complementarity is the larger). A fixed k,
  softer than the cables' own E_t A_t / Λ, keeps the iterations short (most of all for
  inextensible cables, where k = E_t A_t / Λ would be infinite); the price is that the
  tensions are resolved to ~1e-8 relative at the default tolerance, their row being ~k c ℓ
  times less sensitive to T than to the gap.

The equilibrium rows are the tension solve's Q(q, T) = 0 with the same T, so a displacement
equilibrium is exactly the tension equilibrium at the tensions it reports.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .._model import (
    cable_lengths,
    cable_segments,
    forward_kinematics,
    static_forces,
)
from ._residual import angle_scale

#: μ of the smoothed Fischer–Burmeister function, N: the tension of a cable exactly at the
#: slack/taut transition (T g k = μ² elsewhere).
SLACK_SMOOTHING = 1e-6
#: k, N/m: the gap g (m) enters the complementarity as the force k g (1 N per mm of slack).
GAP_STIFFNESS = 1e3


def rest_lengths(robot, pretension) -> jax.Array:
    """Λ (C,) m: the unstretched length of each cable inside the robot at zero input, for the
    pre-tension (C,) N at the straight robot."""
    straight = cable_lengths(robot, jnp.zeros((robot.n_disks, 3)))
    return straight / (1.0 + robot.tendon_compliance * pretension)


def stretch(robot, d, segment_tensions) -> tuple[jax.Array, jax.Array]:
    """The cable's elongation e (C,) m and the unstretched length λ (C,) m it needs, from the
    segment lengths d (N, C) m and tensions (N, C) N (masked past the tie disks)."""
    ct = robot.tendon_compliance * segment_tensions
    taut = jnp.maximum(ct, 0.0)
    strain = jnp.where(ct >= 0, taut / (1.0 + taut), ct)
    mask = robot.segment_mask
    elongation = jnp.sum(d * strain * mask, axis=0)
    return elongation, jnp.sum(d * mask, axis=0) - elongation


def slack_complementarity(tensions, gap) -> jax.Array:
    """ψ_μ(T, k g) (C,) N, zero where T >= 0, g >= 0 and T k g = μ² (module docstring)."""
    a, b = tensions, GAP_STIFFNESS * gap
    return a + b - jnp.sqrt(a * a + b * b + 2.0 * SLACK_SMOOTHING**2)


def displacement_equations(q, tensions, params, iterations):
    """The residual of displacement statics at (q (N, 3), T (C,)).

    **Arguments:** `params = (robot, displacements (C,) m, pretension (C,) N, s (N-1, C),
    load)`; `iterations` (static) as in the tension solve.

    **Returns:** `(Q (N, 3), ψ (C,) N, segment tensions (N, C) N, gap (C,) m, elongation (C,)
    m)`.
    """
    robot, displacements, pretension, s, load = params
    residual, seg, elongation, needed = equilibrium_and_stretch(q, tensions, robot, s, load,
                                                                iterations)
    gap = rest_lengths(robot, pretension) - displacements - needed
    return residual, slack_complementarity(tensions, gap), seg, gap, elongation


def equilibrium_and_stretch(q, tensions, robot, s, load, iterations):
    """The parts of the residual that do not depend on the displacements or the pre-tension
    (smooth in (q, T): the complementarity, which bends sharply, is applied to them after).

    **Returns:** `(Q (N, 3), segment tensions (N, C) N, elongation (C,) m, unstretched length
    needed λ (C,) m)`.
    """
    residual, seg = static_forces(robot, q, tensions, s, iterations, load)
    _, d = cable_segments(robot, forward_kinematics(q, robot.segment_length))
    elongation, needed = stretch(robot, d, seg)
    return residual, seg, elongation, needed


def smooth_residual(x, robot, s, load, iterations):
    """(Q.ravel(), λ) (3N + C,) at the joint unknowns x = (q.ravel(), T): what the joint
    residual is made of before the complementarity (`equilibrium_and_stretch`)."""
    n = robot.n_coordinates
    residual, _, _, needed = equilibrium_and_stretch(x[:n].reshape(robot.n_disks, 3), x[n:],
                                                     robot, s, load, iterations)
    return jnp.concatenate([residual.reshape(-1), needed])


def joint_scale(robot) -> jax.Array:
    """(3N + C,) factors turning the joint residual into N m: Q per radian of bend or twist
    (as the tension solve measures it), and ψ times the cable's hole radius (the moment of a
    tension error of ψ)."""
    return jnp.concatenate([(1.0 / angle_scale(robot)).reshape(-1), robot.hole_radius])


def joint_residual(x, params, iterations):
    """The residual (3N + C,) of the joint unknowns x = (q.ravel(), T) (unscaled)."""
    robot = params[0]
    n = robot.n_coordinates
    residual, psi, *_ = displacement_equations(x[:n].reshape(robot.n_disks, 3), x[n:], params,
                                               iterations)
    return jnp.concatenate([residual.reshape(-1), psi])


def complementarity_slopes(tensions, gap) -> tuple[jax.Array, jax.Array]:
    """∂ψ/∂T (C,) and ∂ψ/∂g (C,) N/m of `slack_complementarity` at (T, g): what turns the
    Jacobian of `smooth_residual` into that of the joint residual."""
    a, b = tensions, GAP_STIFFNESS * gap
    root = jnp.sqrt(a * a + b * b + 2.0 * SLACK_SMOOTHING**2)
    return 1.0 - a / root, GAP_STIFFNESS * (1.0 - b / root)
