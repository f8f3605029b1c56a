"""Stick-slip belt friction ("stiction" law): an elasto-plastic presliding state per cable-disk
contact, with a true stick region.

The paper's law s = sat(ḋ_dsk/ḋ_sat) has no memory: at rest s = 0, so every dynamic run relaxes
to the frictionless equilibrium. Here each contact (N-1, C) carries a dimensionless presliding
state ζ in the ODE state, and with r = ζ/β

    s  = clip(r, -1, 1),                      β = sqrt(1 + 2 t T_app / F_0),
    ΔT = T_{i+1} - T_i = s F_c,               F_c = t (T_i + T_{i+1}),   t = tanh(μη/2),
    δ F_0 ζ̇ = (F_c/β) ḋ_dsk (1 - w),           w = α(|r|) max(sign(ḋ_dsk) r, 0),
    α(a) = 0 for a <= r_ba,  ½ - ½ cos(π (a - r_ba)/(1 - r_ba)) between,  1 for a >= 1:

the elasto-plastic law of Dupont, Hayward, Armstrong & Altpeter ("Single state elastoplastic
friction models", IEEE TAC 47, 2002) on the capstan.

`presliding_length` δ (m, a `Robot` field) is the elastic presliding length: inside the stick
region |r| <= r_ba the contact is a spring of stiffness F_c/δ at loads above F_0 (ζ follows the
sliding exactly, s = Δd/δ), so δ is the slide at which that spring would carry the whole
capstan limit. `stick_fraction` r_ba (dimensionless, a `Robot` field, default 0.97) is the
fraction of the limit up to which the contact is purely elastic (Dupont's z_ba/z_ss, the
breakaway fraction): where the reversal of a slow tension-displacement loop leaves its
straight line. F_0 (`PRESLIDING_REFERENCE_LOAD`, N) is a small load below which the presliding
length grows (δ (1 + F_0/(2 t T_app)) instead of δ), which keeps every term smooth at the
straight, unloaded robot (t = 0 or T_app = 0: F_c = 0 and ζ̇ = 0).

Why this form (docs/model.md, "Stick-slip friction"):
- steady sliding drives r to sign(ḋ_dsk) (w -> 1 at |r| = 1): s = ±1, the capstan bounds of
  the statics exactly (T_{i+1} = T_i (1 ± t)/(1 ∓ t) = T_i e^{±μη});
- at rest ζ̇ = 0: any s in [-1, 1] holds (the contact sticks anywhere inside the band);
- inside the stick region, and wherever the contact slides back toward the middle of the band,
  w = 0: any motion of the state is elastic and undone by the reverse motion, so a vibration
  about a held state does not move it. (A Dahl-type law, w = sign(ḋ) r, moves the state toward
  r = 0 by ~2 |r| a/δ per cycle of sliding amplitude a, however small: it creeps under the
  robot's own ringing.) Near a bound a vibration ratchets the state inward only until the
  outward peaks of its cycles stay at |r| <= r_ba;
- the stored presliding energy E_b = ½ δ F_0 Σ ζ² depends on the state alone, and the
  dissipation D = -P_fric - Ė_b = Σ F_c ((s - r) ḋ + r ḋ w) is >= 0 for every state, also
  where the clip is active (after the load dropped below the held friction): friction never
  generates energy, whatever the tensions and the shape do (`AbstractPresliding`). A bristle
  force proportional to the load at fixed ζ (the plain normalized Dahl model) is not passive;
- α is C¹ (its slope is 0 at both ends of the transition) and 0 near r = 0, so w is smooth at
  the unstressed state;
- μ = 0 gives t = 0, F_c = 0: frictionless dynamics exactly, whatever ζ is.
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


def plastic_fraction(magnitude: jax.Array, stick: jax.Array) -> jax.Array:
    """α(|r|) (same shape as `magnitude` |r| >= 0) of the elasto-plastic law: 0 up to `stick`
    r_ba (dimensionless, in [0, 1)), 1 from 1 on, a half cosine between (C¹)."""
    u = jnp.clip((magnitude - stick) / (1.0 - stick), 0.0, 1.0)
    return 0.5 - 0.5 * jnp.cos(jnp.pi * u)


def stiction_rates(robot: Robot, zeta: jax.Array, beta: jax.Array, eta: jax.Array,
                   tensions: jax.Array, slide: jax.Array, hardening) -> FrictionStateRates:
    """ζ̇ (N-1, C) 1/s, E_b and D of a presliding law δ F_0 ζ̇ = (F_c/β) ḋ_dsk (1 - w) (module
    docstring; w = `hardening`(robot, ζ/β, ḋ_dsk), `AbstractPresliding.hardening`).

    `zeta`, `beta`, `eta` (N-1, C); `tensions` (N, C) N, the segment tensions made with
    `stiction_factor`; `slide` ḋ_dsk (N-1, C) m/s. D = Σ F_c ((s - ζ/β) ḋ + (ζ/β) ḋ w) >= 0
    under the conditions of `AbstractPresliding`. The rate is homogeneous of degree 1 in
    `slide` (w depends on its sign only): for an increment Δd of the distal lengths it gives
    the increment of ζ (`solve_statics_history`)."""
    limit = tension_ratio(robot, eta) * (tensions[:-1] + tensions[1:])  # F_c, 0 where no contact
    ratio = zeta / beta
    s = stiction_factor(robot, zeta, beta)
    held = slide * hardening(robot, ratio, slide)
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
    exact friction fixed point only. The base of `Stiction` and of a user's own presliding
    law (docs/model.md, "Defining a friction law"), which gives `hardening` only.

    Passive (D >= 0, `stiction_rates`) when w ḋ ζ >= 0 everywhere and w >= 1 - β/|ζ| where
    the state lies beyond the band (|ζ| > β) and moves outward (ḋ ζ > 0): inside the band
    D = Σ F_c (ζ/β) ḋ w, beyond it F_c ((1 - |r|) |ḋ| + |r| |ḋ| w) outward and
    F_c ((|r| - 1) |ḋ| + r ḋ w) inward (r = ζ/β), each >= 0. Steady sliding drives
    sign(ḋ) ζ/β to 1 (s = ±1, the capstan bounds) when w < 1 below it and w = 1 at it."""

    state_size: ClassVar[int] = 1
    exact_fixed_point: ClassVar[bool] = True

    @abc.abstractmethod
    def hardening(self, robot: Robot, ratio: jax.Array, slide: jax.Array) -> jax.Array:
        """w (N-1, C) at the ratios ζ/β and sliding rates ḋ_dsk (N-1, C each) of `robot`'s
        contacts: the fraction of the sliding that does not deflect the state. It may depend
        on the sign of ḋ_dsk only (`stiction_rates`)."""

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
    """Stick-slip belt friction with a true stick region ("stiction", the elasto-plastic law
    of the module docstring): w = α(|r|) max(sign(ḋ) r, 0), purely elastic presliding below
    `Robot.stick_fraction` r_ba of the capstan limit, the presliding length
    `Robot.presliding_length` δ (m). A vibration about a held state does not move it."""

    alias: ClassVar[str] = "stiction"

    def hardening(self, robot, ratio, slide):
        outward = jnp.maximum(jnp.sign(slide) * ratio, 0.0)
        return plastic_fraction(jnp.abs(ratio), robot.stick_fraction) * outward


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
                        zeta: jax.Array, hardening) -> PreslidingCoupling:
    """`PreslidingCoupling` at the pose `kin`, rates q̇ (N, 3), applied tensions (C,) N >= 0 and
    presliding states ζ (N-1, C) of a law with the `hardening` w(robot, ζ/β, ḋ_dsk)
    (`stiction_rates`; w is constant along a ray of ḋ_dsk, so ∂ζ̇/∂ḋ_dsk =
    (F_c/(δ F_0 β)) (1 - w))."""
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
    gain = limit / (scale * beta) * (1.0 - hardening(robot, zeta / beta, slide))
    inside = jnp.abs(zeta) < beta
    dsdz = jnp.where(inside, 1.0 / beta, 0.0) * robot.contact_mask
    return PreslidingCoupling(dmat=dmat, sensitivity=tension_sensitivity(robot, seg, eta, s),
                              gain=gain, dsdz=dsdz, distal=distal_sum(robot))
