"""Stick-slip belt friction with a true stick region ("elastoplastic"): the elasto-plastic law
of Dupont, Hayward, Armstrong & Altpeter ("Single state elastoplastic friction models", IEEE
TAC 47, 2002) on the capstan, in the form of the Dahl-type law of `_stiction`.

Each contact (N-1, C) carries a presliding state ζ in the ODE state, and with r = ζ/β

    s  = clip(r, -1, 1),                      β = sqrt(1 + 2 t T_app / F_0),
    δ F_0 ζ̇ = (F_c/β) ḋ_dsk (1 - w),           w = α(|r|) max(sign(ḋ_dsk) r, 0),
    α(a) = 0 for a <= r_ba,  ½ - ½ cos(π (a - r_ba)/(1 - r_ba)) between,  1 for a >= 1.

`presliding_length` δ (m, a `Robot` field) is the elastic presliding length: inside the stick
region |r| <= r_ba (`stick_fraction`) the contact is a spring of stiffness F_c/δ at loads
above F_0 (ζ follows the sliding exactly, s = Δd/δ), so δ is the slide at which that spring
would carry the whole capstan limit. r_ba (`stick_fraction`, default `STICK_FRACTION`) is the
fraction of the limit up to which the contact is purely elastic (Dupont's z_ba/z_ss, the
breakaway fraction): where the reversal of a slow tension-displacement loop leaves its
straight line. r_ba -> 1 is an elastic-perfectly plastic (Jenkins) contact; below 1 the
transition is smooth, and a vibration near a bound ratchets the state inward only until the
outward peaks of its cycles stay at |r| <= r_ba; from there on every cycle is elastic.

Why this form (docs/model.md, "Stick-slip friction"):
- inside the stick region w = 0: any motion of the state is elastic and undone by the reverse
  motion, so a vibration about a held state does not move it (the Dahl law, w = sign(ḋ) r,
  moves the state toward r = 0 by ~2 |r| a/δ per cycle of sliding amplitude a, however small);
- sliding toward the middle of the band (sign(ḋ) r < 0) is elastic too, w = 0;
- steady sliding drives r to sign(ḋ) (w -> 1 at |r| = 1): s = ±1, the capstan bounds;
- passivity: w ḋ ζ >= 0 and w = |r| >= 1 - 1/|r| beyond the band, the conditions of
  `AbstractPresliding`; the stored energy is the Dahl law's, E_b = ½ δ F_0 Σ ζ²;
- α is C¹ (its slope is 0 at both ends of the transition) and 0 near r = 0, so w is smooth
  at the unstressed state; at the straight, unloaded robot F_c = 0 and ζ̇ = 0.
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp

from ._stiction import AbstractPresliding

#: Default stick-region fraction r_ba of `ElastoPlastic`: elastic up to this fraction of the
#: capstan limit. On the paper robot 0.9 lets a held rest keep drifting (0.35 % of the band
#: over 5 s, failing tests/test_elastoplastic.py); 0.97 and 0.99 pass it with the same number
#: of steps (docs/model.md, "Stick-slip friction that holds").
STICK_FRACTION = 0.97


def plastic_fraction(magnitude: jax.Array, stick: float) -> jax.Array:
    """α(|r|) (same shape as `magnitude` |r| >= 0) of the elasto-plastic law: 0 up to `stick`,
    1 from 1 on, a half cosine between (C¹)."""
    u = jnp.clip((magnitude - stick) / (1.0 - stick), 0.0, 1.0)
    return 0.5 - 0.5 * jnp.cos(jnp.pi * u)


class ElastoPlastic(AbstractPresliding):
    """Stick-slip belt friction with a true stick region ("elastoplastic", module docstring):
    purely elastic presliding below `stick_fraction` (r_ba in [0, 1), dimensionless) of the
    capstan limit, the presliding length `Robot.presliding_length` δ (m)."""

    alias: ClassVar[str] = "elastoplastic"
    stick_fraction: float = eqx.field(static=True, default=STICK_FRACTION)

    def __check_init__(self):
        if not 0.0 <= self.stick_fraction < 1.0:
            raise ValueError(f"ElastoPlastic: stick_fraction must lie in [0, 1), got "
                             f"{self.stick_fraction!r}")

    def hardening(self, ratio, slide):
        outward = jnp.maximum(jnp.sign(slide) * ratio, 0.0)
        return plastic_fraction(jnp.abs(ratio), self.stick_fraction) * outward
