"""The inputs at the cable bases, typed by their kind: `Tensions` (applied base tensions, N) and
`Displacements` (motor displacements, m, with the pre-tension that sets the tendons' rest
lengths).

Every entry point that solves or integrates (`solve_statics`, the callable of
`compile_statics`, `sweep_statics`, `tip_jacobian`, `simulate`, `tip_trajectory_fn`)
dispatches on the kind, the way `diffrax.diffeqsolve` dispatches on its terms: one function
per job, whichever way the robot is driven. A plain array (or a tension profile) means
tensions, the paper's input; a displacement profile of the dynamics means displacements with
no pre-tension.

The values are not checked here (they may be traced, or a profile of the dynamics): each
entry point checks them as its job needs (`check_tensions`, `check_displacements`, ...).
"""

from __future__ import annotations

from typing import Any

import equinox as eqx


class Tensions(eqx.Module):
    """Applied base tensions: `values` (C,) N, >= 0 (cables cannot push); a batch (B, C) for
    `sweep_statics` and `simulate`; or, for `simulate`, any tension profile or `t -> (C,)`
    function of time (see `as_profile`)."""

    values: Any


class Displacements(eqx.Module):
    """Base displacements of the cables, as position-controlled motors set them.

    - `values` (C,) m: how far each cable has been pulled in at the base since the straight
      robot at zero input (negative = paid out; past its slack point a cable goes slack
      instead of pushing); a batch (B, C) for `sweep_statics` and `simulate`; or, for
      `simulate`, a displacement profile (`RampDisplacement`, ...) or a `t -> (C,)` function.
    - `pretension`: None (0), a scalar or (C,) N >= 0: each cable's tension at the straight
      robot at zero displacement (it sets the rest lengths of extensible tendons; an
      inextensible one is just taut there).
    """

    values: Any
    pretension: Any = None


#: The input kinds, for messages and `isinstance` checks.
INPUT_KINDS = (Tensions, Displacements)


def as_inputs(inputs, entry: str) -> Tensions | Displacements:
    """`inputs` as typed inputs: `Tensions` / `Displacements` as given; anything else (an
    array, a list of numbers) is `Tensions(inputs)`. Nested kinds (`Tensions(Displacements(
    ...))`) are a one-line `ValueError` naming `entry`."""
    if not isinstance(inputs, INPUT_KINDS):
        inputs = Tensions(inputs)
    if isinstance(inputs.values, INPUT_KINDS):
        raise ValueError(f"{entry}: {type(inputs).__name__} holds "
                         f"{type(inputs.values).__name__}; give one input kind")
    return inputs
