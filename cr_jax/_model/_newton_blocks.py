"""The matrices of the linearly implicit integrators (`newton_blocks`, `KaneRosenbrock`): the
mass matrix, the velocity damping matrix and, for a friction law with a state, the law's
linearised coupling of its state with the motion (`AbstractFrictionLaw.coupling`; the
"stiction" law's `PreslidingCoupling`)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._inertia import mass_matrix_composite
from ._kane import check_friction_state
from ._kane_jacobian import velocity_damping_matrix
from ._kinematics import forward_kinematics
from ._options import ModelOptions
from ._robot import Robot


def newton_blocks(robot: Robot, q: jax.Array, qd: jax.Array, tensions: jax.Array,
                  options: ModelOptions, friction_state: jax.Array | None = None):
    """(M(q), C(q, q̇), coupling): the mass matrix and the velocity damping matrix
    C = −∂Q/∂q̇ (`velocity_damping_matrix`), each (3N, 3N), for the linearly implicit
    integrators; `coupling` is the friction law's coupling of its states `friction_state`
    with the motion (the "stiction" law's `PreslidingCoupling` at the presliding states ζ
    (N-1, C); None for the laws without a state).

    With the elastic stiffness K = diag(`Robot.stiffness`) they give the approximation
    ∂q̈/∂q ≈ −M⁻¹K, ∂q̈/∂q̇ ≈ −M⁻¹C of the stiff part of the equations of motion (the
    elastic modes, the Kelvin–Voigt damping and the friction band near rest) at the cost of
    about one vector-field evaluation, without forming M⁻¹. `tensions` (C,) N at the base.
    """
    kin = forward_kinematics(q, robot.segment_length)
    applied = jnp.maximum(jnp.asarray(tensions, dtype=q.dtype), 0.0)
    damp, _ = velocity_damping_matrix(robot, kin, qd, applied, options)
    law = options.friction
    coupling = None
    if law.state_size:
        state = check_friction_state(robot, law, friction_state, q.dtype)
        coupling = law.coupling(robot, kin, qd, applied, state)
    return mass_matrix_composite(robot, kin), damp, coupling
