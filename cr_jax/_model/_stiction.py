"""Stick-slip belt friction ("stiction" law): a Dahl-type presliding state per cable-disk contact.

The paper's law s = sat(ḋ_dsk/ḋ_sat) has no memory: at rest s = 0, so every dynamic run relaxes
to the frictionless equilibrium. Here each contact (N-1, C) carries a dimensionless bristle
deflection ζ in the ODE state, and

    s  = clip(ζ/β, -1, 1),                      β = sqrt(1 + 2 t T_app / F_0),
    ΔT = T_{i+1} - T_i = s F_c,                 F_c = t (T_i + T_{i+1}),   t = tanh(μη/2),
    δ F_0 ζ̇ = (F_c/β) (ḋ_dsk - |ḋ_dsk| ζ/β).

`presliding_length` δ (m, a `Robot` field) is how far a cable slides over a contact before the
friction reaches ~63 % of the capstan limit F_c; F_0 (`PRESLIDING_REFERENCE_LOAD`, N) is a small
load below which the presliding length grows (δ (1 + F_0/(2 t T_app)) instead of δ), which keeps
every term smooth at the straight, unloaded robot (t = 0 or T_app = 0: F_c = 0 and ζ̇ = 0).

Why this form (docs/model.md, "Stick-slip friction"):
- steady sliding drives ζ/β to sign(ḋ_dsk): s = ±1, the capstan bounds of the statics exactly
  (T_{i+1} = T_i (1 ± t)/(1 ∓ t) = T_i e^{±μη});
- at rest ζ̇ = 0: any s in [-1, 1] holds (the contact sticks anywhere inside the band);
- the stored presliding energy E_b = ½ δ F_0 Σ ζ² depends on the state alone, and the
  dissipation D = -P_fric - Ė_b = Σ F_c (s ḋ - (ζ/β) ḋ + |ḋ| ζ²/β²) is >= 0 for every state,
  also where the clip is active (after the load dropped below the held friction): friction
  never generates energy, whatever the tensions and the shape do. A bristle force proportional
  to the load at fixed ζ (the plain normalized Dahl model, dz/dt = (ḋ - |ḋ| z)/δ) is not
  passive: deflect at a low load, raise the load while stuck, release, and friction returns
  more work than it took;
- μ = 0 gives t = 0, F_c = 0: frictionless dynamics exactly, whatever ζ is.
The law is Dahl's (P. R. Dahl, "Solid friction damping of mechanical vibrations", AIAA J. 14,
1976) in the rate-independent form, with the load scaling chosen for passivity.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ._cables import cable_segments, contact_angles, tension_ratio
from ._kinematics import forward_kinematics
from ._robot import Robot

#: F_0 (N): the contact load below which the presliding length of the "stiction" law grows
#: beyond `Robot.presliding_length` (see the module docstring). 1 mN, ~1/40 of the capstan
#: limit of a paper-robot contact at 5 N.
PRESLIDING_REFERENCE_LOAD = 1e-3


def presliding_scale(robot: Robot, eta: jax.Array, applied: jax.Array) -> jax.Array:
    """β = sqrt(1 + 2 t T_app / F_0) (N-1, C) for contact angles η (N-1, C) rad and applied
    tensions (C,) N: s = ζ/β inside the band."""
    t = tension_ratio(robot, eta)
    return jnp.sqrt(1.0 + 2.0 * t * applied[None, :] / PRESLIDING_REFERENCE_LOAD)


def stiction_factor(robot: Robot, zeta: jax.Array, beta: jax.Array) -> jax.Array:
    """The friction factor s = clip(ζ/β, -1, 1) (N-1, C), 0 where a cable does not rub."""
    return jnp.clip(zeta / beta, -1.0, 1.0) * robot.contact_mask


class StictionRates(eqx.Module):
    """The "stiction" law at one state: `rate` ζ̇ (N-1, C) 1/s, `stored` E_b J, `dissipation`
    D >= 0 W (what friction turns into heat; friction power P_fric = -(Ė_b + D))."""

    rate: jax.Array
    stored: jax.Array
    dissipation: jax.Array


def stiction_rates(robot: Robot, zeta: jax.Array, beta: jax.Array, eta: jax.Array,
                   tensions: jax.Array, slide: jax.Array) -> StictionRates:
    """ζ̇, E_b and D of the "stiction" law (module docstring).

    `zeta`, `beta`, `eta` (N-1, C); `tensions` (N, C) N, the segment tensions made with
    `stiction_factor`; `slide` ḋ_dsk (N-1, C) m/s."""
    limit = tension_ratio(robot, eta) * (tensions[:-1] + tensions[1:])  # F_c, 0 where no contact
    ratio = zeta / beta
    s = stiction_factor(robot, zeta, beta)
    speed = jnp.abs(slide)
    scale = robot.presliding_length * PRESLIDING_REFERENCE_LOAD
    rate = limit / (scale * beta) * (slide - speed * ratio)
    stored = presliding_energy(robot, zeta)
    dissipation = jnp.sum(limit * ((s - ratio) * slide + speed * ratio * ratio))
    return StictionRates(rate=rate, stored=stored, dissipation=dissipation)


def presliding_energy(robot: Robot, zeta: jax.Array) -> jax.Array:
    """Stored presliding energy E_b = ½ δ F_0 Σ ζ² (J) of friction states ζ (..., N-1, C)."""
    scale = robot.presliding_length * PRESLIDING_REFERENCE_LOAD
    return 0.5 * scale * jnp.sum(zeta * zeta * robot.contact_mask, axis=(-2, -1))


def contact_angles_at(robot: Robot, q: jax.Array) -> jax.Array:
    """The contact angles η (N-1, C) rad at coordinates q (N, 3)."""
    f, _ = cable_segments(robot, forward_kinematics(q, robot.segment_length))
    return contact_angles(f)


def friction_state_from_factor(robot: Robot, s: jax.Array, q: jax.Array,
                               applied: jax.Array) -> jax.Array:
    """ζ = s β (N-1, C): the friction state that holds the friction factors s (N-1, C) in
    [-1, 1] (e.g. the statics' -1 loading / +1 unloading) at coordinates q (N, 3) and applied
    tensions (C,) N."""
    return s * presliding_scale(robot, contact_angles_at(robot, q), applied) * robot.contact_mask
