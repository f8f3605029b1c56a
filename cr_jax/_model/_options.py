"""`ModelOptions`: which equations of motion Kane's terms describe (friction law, damping,
friction iterations, energy bookkeeping, external load), as one `eqx.Module`. `kane_state`,
`jacobian_blocks` and `observables` take it, and the dynamics (`simulate`,
`tip_trajectory_fn`) pass it through as `model=`."""

from __future__ import annotations

import equinox as eqx
import numpy as np

from .._validation import check_friction_iterations
from ._forces import ExternalLoad
from ._friction import AbstractFrictionLaw, friction_law


def _flag(value):
    # numpy booleans become Python booleans (one compilation for both); the rest is checked
    # in __check_init__.
    return bool(value) if isinstance(value, (bool, np.bool_)) else value


class ModelOptions(eqx.Module):
    """Which equations of motion are integrated (the switches of `kane_state`).

    **Arguments:**
    - `friction`: the friction law, an `AbstractFrictionLaw` or its alias:
      `SaturatedFriction()` "sat" (default) — dynamic belt friction with sat(ḋ_dsk/ḋ_sat)
      (eq. 38); `SmoothFriction()` "smooth" — the same with the C¹ `smooth_saturation`;
      `Stiction()` "stiction" — stick-slip friction: an elasto-plastic presliding state per
      contact (`Robot.presliding_length`, purely elastic below `Robot.stick_fraction` of the
      capstan limit) integrated with the motion, which holds any tension ratio inside the
      capstan band at rest and which the robot's own vibration does not walk across the band
      (needs the exact friction fixed point, `friction_iterations=None`); `NoFriction()`
      "none" — frictionless.
    - `damping`: Kelvin–Voigt damping of the robot (bool).
    - `friction_iterations`: None for the exact friction fixed point, or the paper's number of
      friction rounds (int >= 1).
    - `energy`: integrate the energy bookkeeping alongside the motion (`Energies`);
      `tip_trajectory_fn` always leaves it out.
    - `load`: an optional constant `ExternalLoad`.
    """

    friction: AbstractFrictionLaw = eqx.field(static=True, default="sat", converter=friction_law)
    damping: bool = eqx.field(static=True, default=True, converter=_flag)
    friction_iterations: int | None = eqx.field(static=True, default=None,
                                                converter=check_friction_iterations)
    energy: bool = eqx.field(static=True, default=True, converter=_flag)
    load: ExternalLoad | None = None

    def __check_init__(self):
        for name in ("damping", "energy"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if self.friction.exact_fixed_point and self.friction_iterations is not None:
            raise ValueError(f"the friction law {self.friction!r} uses the exact friction fixed "
                             f"point: friction_iterations must be None")
        if self.load is not None and not isinstance(self.load, ExternalLoad):
            raise ValueError("load must be a cr_jax.ExternalLoad or None")


def model_options(options: ModelOptions | None = None) -> ModelOptions:
    """The `ModelOptions` of a call: `options` as given, `ModelOptions()` for None; anything
    else is a one-line `ValueError`."""
    if options is None:
        return DEFAULT_MODEL
    if not isinstance(options, ModelOptions):
        raise ValueError(f"options must be a cr_jax.ModelOptions, got {type(options).__name__}")
    return options


#: `ModelOptions()`, shared by the calls that give none.
DEFAULT_MODEL = ModelOptions()
