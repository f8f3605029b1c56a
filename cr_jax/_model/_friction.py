"""Dynamic belt friction: the friction laws of the dynamics, which give the friction factor s of
each cable-disk contact from its sliding rate (or from a state of its own).

The statics use the two bounds of friction (s = -1 loading, +1 unloading, 0 none; see
`_cables.friction_sign`). In the dynamics s follows a friction law (`AbstractFrictionLaw`) of
the sliding rate ḋ_dsk (eq. 36, the rate of change of the cable's length distal of the disk)
scaled by ḋ_sat:

- `SaturatedFriction` ("sat"): s = clip(ḋ_dsk/ḋ_sat, -1, 1), the paper's eq. 38;
- `SmoothFriction` ("smooth"): the same with rounded corners (C¹), for implicit solvers and
  smooth derivatives;
- `Stiction` ("stiction", in `_stiction`): s from a presliding state per contact that is part
  of the ODE state (an elasto-plastic law, `AbstractPresliding`): the contacts stick anywhere
  inside the capstan band at rest, slide at its bounds, and a vibration inside its stick
  region does not move the state;
- `NoFriction` ("none"): s = 0.

ḋ_dsk is negative while a cable is pulled in, which gives s < 0: the "loading" sign of the
statics.
"""

from __future__ import annotations

import abc
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp

from ._cables import friction_tensions
from ._robot import Robot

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


class FrictionStateRates(eqx.Module):
    """What a friction law with a state (`AbstractFrictionLaw.state_size` > 0) adds at one
    state: `rate` of its state (the state's shape) 1/s, `stored` energy E_b J and
    `dissipation` D >= 0 W (what friction turns into heat; friction power
    P_fric = -(Ė_b + D))."""

    rate: jax.Array
    stored: jax.Array
    dissipation: jax.Array


class AbstractFrictionLaw(eqx.Module):
    """A friction law of the dynamics: how the friction factors s (N-1, C) of the cable-disk
    contacts follow the motion (`ModelOptions(friction=...)`; docs/model.md, 6.5, "Defining a
    friction law").

    A law is static in the pytree of `ModelOptions` (its fields, if any, are static): laws
    compare and hash by type and fields, and one law is one compiled program. A new law
    subclasses this class (or `AbstractRateLaw`) and says:

    - `factor` (abstract): s from the sliding rates ḋ_dsk, the contact angles, the applied
      tensions and its state;
    - `alias`: the name `ModelOptions(friction=...)` accepts for it (None: the object only);
    - `state_size`: states per contact it adds to the ODE state (0: s follows the rates);
      a law with a state overrides `contact_friction` to return their `FrictionStateRates`
      (rate, stored energy, dissipation) and `coupling` (its part of the Newton matrices);
    - `rate_dependent`: s is a function of the sliding rates, with the slope `factor_slope`
      (the viscous friction band of the Newton matrices, `velocity_damping_matrix`);
    - `frictionless`: s = 0 whatever the motion; `exact_fixed_point`: the law needs the exact
      friction fixed point (`friction_iterations=None`).
    """

    alias: ClassVar[str | None] = None
    state_size: ClassVar[int] = 0
    rate_dependent: ClassVar[bool] = False
    frictionless: ClassVar[bool] = False
    exact_fixed_point: ClassVar[bool] = False

    @abc.abstractmethod
    def factor(self, robot: Robot, slide: jax.Array, eta: jax.Array, applied: jax.Array,
               state: jax.Array | None) -> jax.Array:
        """s (N-1, C) for sliding rates ḋ_dsk `slide` (N-1, C) m/s, contact angles `eta`
        (N-1, C) rad, applied tensions (C,) N and the law's state (None without one); 0 where a
        cable does not rub."""

    def contact_friction(self, robot: Robot, applied: jax.Array, eta: jax.Array,
                         slide: jax.Array, state: jax.Array | None, iterations: int | None):
        """(s (N-1, C), segment tensions (N, C) N, `FrictionStateRates` or None): the friction
        factors, the tensions they give (`friction_tensions` with `iterations`) and, for a law
        with a state, what the state does."""
        s = self.factor(robot, slide, eta, applied, state)
        return s, friction_tensions(robot, applied, eta, s, iterations), None

    def factor_slope(self, robot: Robot, slide: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(s, ∂s/∂ḋ_dsk) (N-1, C each) at the sliding rates `slide`, for a `rate_dependent`
        law."""
        raise NotImplementedError(f"{type(self).__name__} has no rate slope")

    def coupling(self, robot: Robot, kin, qd: jax.Array, applied: jax.Array, state: jax.Array):
        """The linearised coupling of the law's state with the motion for the linearly
        implicit integrators (`newton_blocks`; a `PreslidingCoupling`), None without a
        state."""
        return None

    def state_shape(self, robot: Robot) -> tuple[int, ...]:
        """Shape of the law's state: (N-1, C) for one state per contact, else
        (N-1, C, `state_size`)."""
        contacts = (robot.n_disks - 1, robot.n_cables)
        return contacts if self.state_size == 1 else contacts + (self.state_size,)


class NoFriction(AbstractFrictionLaw):
    """Frictionless cables ("none"): s = 0."""

    alias: ClassVar[str] = "none"
    frictionless: ClassVar[bool] = True

    def factor(self, robot, slide, eta, applied, state):
        return jnp.zeros_like(slide)


class AbstractRateLaw(AbstractFrictionLaw):
    """A law s = sat(ḋ_dsk/ḋ_sat) of a saturation function `saturation` of the sliding rate
    in units of `Robot.saturation_speed` (no state)."""

    rate_dependent: ClassVar[bool] = True

    @abc.abstractmethod
    def saturation(self, x: jax.Array) -> jax.Array:
        """s of the rates x = ḋ_dsk/ḋ_sat, before the contact mask."""

    def factor(self, robot, slide, eta, applied, state):
        return self.saturation(slide / robot.saturation_speed) * robot.contact_mask

    def factor_slope(self, robot, slide):
        x = slide / robot.saturation_speed
        s, dsdx = jax.jvp(self.saturation, (x,), (jnp.ones_like(x),))
        return s * robot.contact_mask, dsdx * robot.contact_mask / robot.saturation_speed


class SaturatedFriction(AbstractRateLaw):
    """Dynamic belt friction of the paper ("sat"): s = sat(ḋ_dsk/ḋ_sat) = clip(x, -1, 1)
    (eq. 38)."""

    alias: ClassVar[str] = "sat"

    def saturation(self, x):
        return saturation(x)


class SmoothFriction(AbstractRateLaw):
    """The paper's law with the C¹ `smooth_saturation` ("smooth"), rounded corners of
    half-width `corner` (in units of ḋ_sat)."""

    alias: ClassVar[str] = "smooth"
    corner: float = eqx.field(static=True, default=SMOOTH_CORNER)

    def saturation(self, x):
        return smooth_saturation(x, self.corner)


def _laws_by_alias() -> dict[str, type[AbstractFrictionLaw]]:
    """Every defined law that names an `alias` of its own, by alias, in definition order."""
    found: dict[str, type[AbstractFrictionLaw]] = {}

    def visit(cls):
        for law in cls.__subclasses__():
            alias = law.__dict__.get("alias")
            if alias is not None and found.setdefault(alias, law) is not law:
                raise ValueError(f"two friction laws are named {alias!r}")
            visit(law)

    visit(AbstractFrictionLaw)
    return found


def friction_aliases() -> tuple[str, ...]:
    """The names `friction_law` accepts ("none", "sat", "smooth", "stiction", ...)."""
    return tuple(_laws_by_alias())


def friction_law(friction) -> AbstractFrictionLaw:
    """The friction law meant by `friction`: an `AbstractFrictionLaw` as is, or one named by
    its alias ("sat", "smooth", "stiction", "none"); anything else is a `ValueError`."""
    if isinstance(friction, AbstractFrictionLaw):
        return friction
    laws = _laws_by_alias()
    if isinstance(friction, str) and friction in laws:
        return laws[friction]()
    names = ", ".join(repr(name) for name in laws)
    raise ValueError(f"friction must be a friction law (cr_jax.AbstractFrictionLaw) or one of "
                     f"{names}, got {friction!r}")


def sliding_rates(robot: Robot, seg_rates: jax.Array) -> jax.Array:
    """ḋ_dsk (N-1, C) m/s: rate of change of each cable's length distal of disk i (eq. 36).

    Row i-1 (disk i) is Σ_{k=i+1}^{tie} ḋ_k; it is 0 at and beyond the tie disk.
    """
    masked = seg_rates * robot.segment_mask
    distal = jnp.cumsum(masked[::-1], axis=0)[::-1]  # row r: Σ_{rows >= r}
    return distal[1:] * robot.contact_mask
