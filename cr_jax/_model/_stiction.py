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

import abc
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp

from ._cables import cable_segments, contact_angles, friction_tensions, tension_ratio
from ._friction import AbstractFrictionLaw, FrictionStateRates, sliding_rates
from ._kane_jacobian import distal_sum, segment_length_jacobian, tension_sensitivity
from ._kinematics import Kinematics, forward_kinematics, partial_velocities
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


def dahl_hardening(ratio: jax.Array, slide: jax.Array) -> jax.Array:
    """w = sign(ḋ_dsk) ζ/β of the Dahl law, ζ̇ ∝ ḋ_dsk (1 - w): `ratio` ζ/β and `slide` ḋ_dsk
    (N-1, C each)."""
    return jnp.sign(slide) * ratio


def stiction_rates(robot: Robot, zeta: jax.Array, beta: jax.Array, eta: jax.Array,
                   tensions: jax.Array, slide: jax.Array,
                   hardening=dahl_hardening) -> FrictionStateRates:
    """ζ̇ (N-1, C) 1/s, E_b and D of a presliding law δ F_0 ζ̇ = (F_c/β) ḋ_dsk (1 - w) (module
    docstring; w = `hardening`(ζ/β, ḋ_dsk), the Dahl law's by default).

    `zeta`, `beta`, `eta` (N-1, C); `tensions` (N, C) N, the segment tensions made with
    `stiction_factor`; `slide` ḋ_dsk (N-1, C) m/s. D = Σ F_c ((s - ζ/β) ḋ + (ζ/β) ḋ w) >= 0
    under the conditions of `AbstractPresliding`."""
    limit = tension_ratio(robot, eta) * (tensions[:-1] + tensions[1:])  # F_c, 0 where no contact
    ratio = zeta / beta
    s = stiction_factor(robot, zeta, beta)
    # slide·w is |ḋ| ζ/β for the Dahl law, bit for bit (a product with ±1 rounds symmetrically).
    held = slide * hardening(ratio, slide)
    scale = robot.presliding_length * PRESLIDING_REFERENCE_LOAD
    rate = limit / (scale * beta) * (slide - held)
    stored = presliding_energy(robot, zeta)
    dissipation = jnp.sum(limit * ((s - ratio) * slide + held * ratio))
    return FrictionStateRates(rate=rate, stored=stored, dissipation=dissipation)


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


class AbstractPresliding(AbstractFrictionLaw):
    """A presliding law: a state ζ per contact in the ODE state (module docstring),
    s = clip(ζ/β, -1, 1), δ F_0 ζ̇ = (F_c/β) ḋ_dsk (1 - w) with the law's `hardening` w; with the
    exact friction fixed point only.

    Passive (D >= 0, `stiction_rates`) when w ḋ ζ >= 0 everywhere and w >= 1 - β/|ζ| where
    the state lies beyond the band (|ζ| > β) and moves outward (ḋ ζ > 0): inside the band
    D = Σ F_c (ζ/β) ḋ w, beyond it F_c ((1 - |r|) |ḋ| + |r| |ḋ| w) outward and
    F_c ((|r| - 1) |ḋ| + r ḋ w) inward (r = ζ/β), each >= 0. Steady sliding drives
    sign(ḋ) ζ/β to 1 (s = ±1, the capstan bounds) when w < 1 below it and w = 1 at it."""

    state_size: ClassVar[int] = 1
    exact_fixed_point: ClassVar[bool] = True

    @abc.abstractmethod
    def hardening(self, ratio: jax.Array, slide: jax.Array) -> jax.Array:
        """w (N-1, C) at the ratios ζ/β and sliding rates ḋ_dsk (N-1, C each): the fraction of
        the sliding that does not deflect the state."""

    def factor(self, robot, slide, eta, applied, state):
        return stiction_factor(robot, state, presliding_scale(robot, eta, applied))

    def contact_friction(self, robot, applied, eta, slide, state, iterations):
        beta = presliding_scale(robot, eta, applied)
        s = stiction_factor(robot, state, beta)
        seg = friction_tensions(robot, applied, eta, s, None)
        return s, seg, stiction_rates(robot, state, beta, eta, seg, slide, self.hardening)

    def coupling(self, robot, kin, qd, applied, state):
        return presliding_coupling(robot, kin, qd, applied, state, self.hardening)


class Stiction(AbstractPresliding):
    """Stick-slip belt friction of the Dahl type ("stiction"): w = sign(ḋ) ζ/β (module
    docstring). Every sliding displacement moves the state, also inside the band: under a
    vibration the state ratchets toward the middle of the band (`ElastoPlastic` does not)."""

    alias: ClassVar[str] = "stiction"

    def hardening(self, ratio, slide):
        return dahl_hardening(ratio, slide)


class PreslidingCoupling(eqx.Module):
    """The linearised coupling of the presliding states ζ with the motion, for the linearly
    implicit integrators (`newton_blocks`, `KaneRosenbrock`).

    A contact that sticks is a spring: ζ follows the sliding rate, ζ̇ ≈ A q̇, and the tensions
    follow ζ, ∂Q_cable/∂ζ = B. Left out of the integrator's matrix, this spring (stiffness
    F_c/δ per contact, as stiff as the robot's own bending seen from the cable) bounds the step
    like an explicit method; inside it the stage systems keep their size 3N:

        (M/(hγ) + C + hγ (K + K_p)) u_v = M r_v − hγ K r_q + hγ B r_ζ,   u_ζ = hγ (r_ζ + A u_v),

    with K_p = −B A, the presliding stiffness in the coordinates. A and B at one state, in
    factored form: `dmat` (N, C, 3N) ∂d/∂q; `sensitivity` (N, N-1, C) ∂T/∂s; `gain` (N-1, C)
    ∂ζ̇/∂ḋ_dsk (1/m); `dsdz` (N-1, C) ∂s/∂ζ (1/β inside the band, 0 where the clip holds s at
    ±1); `distal` (N-1, N, C) ∂ḋ_dsk/∂ḋ.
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
                        zeta: jax.Array, hardening=dahl_hardening) -> PreslidingCoupling:
    """`PreslidingCoupling` at the pose `kin`, rates q̇ (N, 3), applied tensions (C,) N >= 0 and
    presliding states ζ (N-1, C) of a law with the `hardening` w (`stiction_rates`; w is
    constant along a ray of ḋ_dsk, so ∂ζ̇/∂ḋ_dsk = (F_c/(δ F_0 β)) (1 - w))."""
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
    gain = limit / (scale * beta) * (1.0 - hardening(zeta / beta, slide))
    inside = jnp.abs(zeta) < beta
    dsdz = jnp.where(inside, 1.0 / beta, 0.0) * robot.contact_mask
    return PreslidingCoupling(dmat=dmat, sensitivity=tension_sensitivity(robot, seg, eta, s),
                              gain=gain, dsdz=dsdz, distal=distal_sum(robot))
