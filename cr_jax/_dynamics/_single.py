"""One run of `simulate` (`simulate_single`), and the checks and start of a run driven by base
displacements (position-controlled motors), shared with the batches and `tip_trajectory_fn`:
there the drive is a `DisplacementDrive` (the profile Δ(t) and the rest lengths Λ of
`cr_jax._statics`) in place of a tension profile, each tendon a massless spring in series with
the robot.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._inputs import Displacements
from .._model import Robot
from .._statics import StaticsSolution, displacement_arguments, rest_lengths, solve_statics
from .._validation import any_tracer
from ._profiles import DISPLACEMENT
from ._results import SimulationResult
from ._run import run_simulation
from ._setup import (
    checked_profile,
    initial_state,
    initial_traceable,
    initial_vector,
    jump_times_between,
)
from ._tendon import DisplacementDrive, tendon_state

ENTRY = "simulate"


def check_extensible(robot: Robot, entry: str = ENTRY) -> None:
    """A one-line `ValueError` if a cable is inextensible (compliance 0): under position
    control it is a kinematic constraint, not an ODE (`entry`: the caller, for the message)."""
    if any_tracer(robot.tendon_compliance):
        return
    rigid = np.flatnonzero(np.asarray(robot.tendon_compliance) == 0)
    if rigid.size:
        cables = ", ".join(str(j + 1) for j in rigid)
        raise ValueError(f"{entry}: cable(s) {cables} are inextensible (tendon_stiffness = "
                         "inf); a displacement-driven inextensible cable is a kinematic "
                         "constraint, not an ODE: give Robot(tendon_stiffness=E_t A_t) in N")


def check_below_rest(values, times, rest, name: str = "displacements") -> None:
    """Every displacement `values` (B, T, C) m at the output times (T,) s leaves some cable
    inside the robot (Δ < Λ, the rest lengths (C,) m); `name` labels the member (B = 1: the
    argument itself, else `name[k]`); None or traced values are not checked."""
    if values is None or any_tracer(values, rest):
        return
    over = np.asarray(values) >= np.asarray(rest)
    if np.any(over):
        k, i, j = np.argwhere(over)[0]
        label = name if over.shape[0] == 1 else f"{name}[{k}]"
        raise ValueError(f"{label}: cable {j + 1} at t = {float(times[i]):g} s is pulled "
                         f"in by its whole rest length ({float(rest[j]):g} m)")


def start_state(robot, initial, pretension):
    """(q0, q̇0, base tensions (C,) N, or None where they follow from the drive at the start):
    "equilibrium" is the frictionless displacement equilibrium at zero input with the
    pre-tension (the tension run's zero-tension equilibrium has slack or stretched cables
    here), at rest."""
    if isinstance(initial, str) and initial == "equilibrium":
        initial = solve_statics(robot, Displacements(jnp.zeros(robot.n_cables), pretension),
                                friction_bound="none")
    if isinstance(initial, StaticsSolution) and initial.slack is not None:  # of displacements
        return initial.q, jnp.zeros_like(initial.q), initial.tensions
    q0, qd0 = initial_state(robot, initial)
    return q0, qd0, None


def tendon_rest_lengths(robot, pretension) -> jax.Array:
    """The tendons' rest lengths Λ (C,) m that the pre-tension (None = 0, a scalar or (C,) N
    >= 0, checked) sets (`rest_lengths`)."""
    _, pretension, *_ = displacement_arguments(robot, np.zeros(robot.n_cables), "none", None,
                                               pretension, None)
    return rest_lengths(robot, pretension)


def simulate_single(robot: Robot, kind, values, pretension, prep, initial, initial_friction,
                    progress: bool) -> SimulationResult:
    """One run of `simulate` (the arguments as there; `kind` TENSION or DISPLACEMENT, `prep`
    what `prepare` checked)."""
    if kind == DISPLACEMENT:
        check_extensible(robot)
        profile = checked_profile(robot, values, prep.times, "displacements", DISPLACEMENT)
        drive = DisplacementDrive(displacements=profile,
                                  rest_lengths=tendon_rest_lengths(robot, pretension))
        check_below_rest(None if any_tracer(profile) else jax.vmap(profile)(prep.times)[None],
                         prep.times, drive.rest_lengths)
        q0, qd0, tensions0 = start_state(robot, initial, pretension)
        if tensions0 is None:
            tensions0 = tendon_state(robot, drive, prep.model, jnp.asarray(prep.t0), q0, qd0,
                                     None).tensions
    else:
        drive = checked_profile(robot, values, prep.times, "tensions")
        q0, qd0 = initial_traceable(robot, initial)
        tensions0 = drive(prep.t0)
    y0 = initial_vector(robot, q0, qd0, prep.model, tensions0, initial_friction)
    jump_ts = jump_times_between(drive.jump_times, prep.t0, prep.t1)
    return run_simulation(robot, drive, prep.model, y0, prep.times, jump_ts, prep.settings,
                          progress)
