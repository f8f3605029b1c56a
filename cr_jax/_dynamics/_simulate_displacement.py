"""`simulate_displacement`: the dynamics driven by base displacements of the cables
(position-controlled motors), each tendon a massless spring in series with the robot; the
base tensions follow from the stretch at every evaluation of the vector field (`_tendon`).

The integration, the outputs and the options are those of `simulate` (`prepare`,
`initial_vector`, `run_simulation`); only the drive differs: a `DisplacementDrive` (the
profile Δ(t) and the rest lengths Λ of `cr_jax._statics`) in place of a tension profile.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._model import ModelOptions, Robot
from .._statics import (
    DisplacementSolution,
    displacement_arguments,
    rest_lengths,
    solve_statics_displacement,
)
from .._validation import any_tracer
from ._options import Integrator
from ._profiles import DISPLACEMENT
from ._results import SimulationResult
from ._setup import checked_profile, initial_state, initial_vector, jump_times_between, prepare
from ._simulate import raise_if_failed, run_simulation
from ._tendon import DisplacementDrive, tendon_state

ENTRY = "simulate_displacement"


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
        initial = solve_statics_displacement(robot, jnp.zeros(robot.n_cables),
                                             friction="none", pretension=pretension)
    if isinstance(initial, DisplacementSolution):
        return initial.statics.q, jnp.zeros_like(initial.statics.q), initial.tensions
    q0, qd0 = initial_state(robot, initial)
    return q0, qd0, None


def tendon_rest_lengths(robot, pretension) -> jax.Array:
    """The tendons' rest lengths Λ (C,) m that the pre-tension (None = 0, a scalar or (C,) N
    >= 0, checked) sets (`rest_lengths`)."""
    _, pretension, *_ = displacement_arguments(robot, np.zeros(robot.n_cables), "none", None,
                                               pretension, None)
    return rest_lengths(robot, pretension)


def simulate_displacement(
    robot: Robot,
    displacements,
    duration: float | None = None,
    *,
    ts=None,
    sample_rate: float = 1000.0,
    initial="equilibrium",
    pretension=None,
    initial_friction=None,
    model: ModelOptions | None = None,
    integrator: Integrator | None = None,
    progress: bool = False,
    throw: bool = False,
) -> SimulationResult:
    """Simulate the robot's motion under base displacements of its cables (motors), each
    tendon a spring of axial stiffness `robot.tendon_stiffness` E_t A_t in series with the
    robot (the dynamic counterpart of `solve_statics_displacement`).

    **Arguments:**
    - `displacements`: a `DisplacementProfile` (`StepDisplacement`, `RampDisplacement`, ...),
      a JAX-traceable `t -> (C,)` function or constant (C,) m: how far each cable is pulled in
      at the base since the straight robot at zero input (negative = paid out; a cable paid
      out past its slack point goes slack and carries no tension). Finite, checked at the
      output times.
    - `duration`, `ts`, `sample_rate`, `model`, `integrator`, `progress`, `throw`: as in
      `simulate` (with ROS34PW2 the tendons' stiffness is part of the solver's matrix, so
      stiff tendons do not limit its step).
    - `initial`: "equilibrium" (default: the frictionless displacement equilibrium at zero
      input with the pre-tension, at rest), "straight", a `DisplacementSolution`, a
      `StaticsSolution`, q (N, 3) or (q, q̇) (see `initial_state`).
    - `pretension`: None (0), a scalar or (C,) N >= 0: the tension at the straight robot at
      zero displacement, which sets the rest lengths Λ (as in `solve_statics_displacement`).
    - `initial_friction`: as in `simulate` ("stiction" law only), at the start's tensions.

    **Returns:** a `SimulationResult` whose `applied_tensions` (T, C) N are the base tensions
    the tendons carry, with `displacements` (T, C) m, `slack` (T, C) and `elongation` (T, C)
    m; in `energies`, `tendon` is the tendons' elastic energy and `cable_work` the motors'
    work ∫ Σ Δ̇ (T + ½ c T²) dt, so that the balance closes. Inextensible cables (the default
    robot) raise a `ValueError`: give `Robot(tendon_stiffness=...)`. A jump of Δ inside the run
    (a `StepDisplacement` at t > t0) is an instantaneous motor stroke whose work is not
    integrated: the balance shows it as a jump; use a ramp for the books.
    """
    prep = prepare(ENTRY, robot, duration, ts, sample_rate, model, integrator, {})
    check_extensible(robot)
    profile = checked_profile(robot, displacements, prep.times, "displacements", DISPLACEMENT)
    drive = DisplacementDrive(displacements=profile,
                              rest_lengths=tendon_rest_lengths(robot, pretension))
    check_below_rest(None if any_tracer(profile) else jax.vmap(profile)(prep.times)[None],
                     prep.times, drive.rest_lengths)
    q0, qd0, tensions0 = start_state(robot, initial, pretension)
    if tensions0 is None:
        tensions0 = tendon_state(robot, drive, prep.model, jnp.asarray(prep.t0), q0, qd0,
                                 None).tensions
    y0 = initial_vector(robot, q0, qd0, prep.model, tensions0, initial_friction)
    jump_ts = jump_times_between(drive.jump_times, prep.t0, prep.t1)
    result = run_simulation(robot, drive, prep.model, y0, prep.times, jump_ts, prep.settings,
                            bool(progress))
    return raise_if_failed(ENTRY, result, throw)
