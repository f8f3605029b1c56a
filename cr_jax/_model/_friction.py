"""Dynamic belt friction: the friction factor s of each cable-disk contact from its sliding rate.

The statics use the two bounds of friction (s = -1 loading, +1 unloading, 0 none; see
`_cables.friction_sign`). In the dynamics s follows a friction law of the sliding rate ḋ_dsk
(eq. 36, the rate of change of the cable's length distal of the disk) scaled by ḋ_sat:

- "sat": s = clip(ḋ_dsk/ḋ_sat, -1, 1), the paper's eq. 38;
- "smooth": the same with rounded corners (C¹), for implicit solvers and smooth derivatives;
- "stiction": s from a presliding state per contact that is part of the ODE state
  (`_stiction`): the contacts stick anywhere inside the capstan band at rest and slide at its
  bounds;
- "none": s = 0.

ḋ_dsk is negative while a cable is pulled in, which gives s < 0: the "loading" sign of the
statics.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import jax
import jax.numpy as jnp

from ._robot import Robot

#: The friction laws of the dynamics (`kane_state`): "sat" — dynamic belt friction with the
#: saturation sat(ḋ_dsk/ḋ_sat) of the paper (eq. 38); "smooth" — the same with the C¹
#: `smooth_saturation`; "stiction" — stick-slip friction with a presliding state per contact
#: (`_stiction`); "none" — frictionless cables.
FrictionLaw = Literal["sat", "smooth", "stiction", "none"]
FRICTION_LAWS: tuple[str, ...] = ("sat", "smooth", "stiction", "none")
#: The laws whose friction factor is a function of the sliding rates (no state of their own).
RATE_LAWS: tuple[str, ...] = ("sat", "smooth")


def friction_law(friction) -> str:
    """The `FrictionLaw` meant by `friction`: True -> "sat", False or None -> "none", or one of
    `FRICTION_LAWS` as is; anything else is a `ValueError`."""
    if friction is True:
        return "sat"
    if friction is False or friction is None:
        return "none"
    if isinstance(friction, str) and friction in FRICTION_LAWS:
        return friction
    raise ValueError(f"friction must be True, False, 'sat', 'smooth', 'stiction' or 'none', "
                     f"got {friction!r}")


# Half-width of the rounded corner of the "smooth" saturation, in units of ḋ_sat.
SMOOTH_CORNER = 0.1


def saturation(x: jax.Array) -> jax.Array:
    """sat(x) = clip(x, -1, 1) (eq. 38 with x = ḋ/ḋ_sat); 0 at rest, slope 1 inside the band."""
    return jnp.clip(x, -1.0, 1.0)


def smooth_saturation(x: jax.Array, corner: float = SMOOTH_CORNER) -> jax.Array:
    """C¹ version of `saturation`: identical except on 1 - c < |x| < 1 + c, where a parabola
    joins slope 1 to slope 0 (max deviation c/4 at |x| = 1). The kink of clip makes implicit
    solvers' Newton iterations and error estimates stumble every time a contact enters or
    leaves the saturated range."""
    ax = jnp.abs(x)
    lo, hi = 1.0 - corner, 1.0 + corner
    sign = jnp.sign(x)
    mid = sign * (ax - (ax - lo) ** 2 / (4.0 * corner))
    # The linear branch is x itself (not sign·|x|), so the slope at rest is 1, not 0.
    return jnp.where(ax <= lo, x, jnp.where(ax >= hi, sign, mid))



def saturation_function(law: str) -> Callable[[jax.Array], jax.Array]:
    """The saturation of a friction law in `RATE_LAWS` ("none" has none: s = 0; "stiction"
    has a state instead)."""
    if law not in RATE_LAWS:
        raise ValueError(f"friction law must be one of {RATE_LAWS}, got {law!r}")
    return smooth_saturation if law == "smooth" else saturation


def sliding_rates(robot: Robot, seg_rates: jax.Array) -> jax.Array:
    """ḋ_dsk (N-1, C) m/s: rate of change of each cable's length distal of disk i (eq. 36).

    Row i-1 (disk i) is Σ_{k=i+1}^{tie} ḋ_k; it is 0 at and beyond the tie disk.
    """
    masked = seg_rates * robot.segment_mask
    distal = jnp.cumsum(masked[::-1], axis=0)[::-1]  # row r: Σ_{rows >= r}
    return distal[1:] * robot.contact_mask



def friction_factor(robot: Robot, slide: jax.Array, law: str) -> jax.Array:
    """s (N-1, C) of the law `law` for sliding rates ḋ_dsk `slide` (N-1, C) m/s, 0 where a
    cable does not rub."""
    if law == "none":
        return jnp.zeros_like(slide)
    return saturation_function(law)(slide / robot.saturation_speed) * robot.contact_mask
