"""The integrated state and its vector field.

The state is scaled to radians, y = (L0 β, L0 γ, ε, L0 β̇, L0 γ̇, ε̇, ζ, energy accumulators), so
that `rtol`/`atol` mean the same thing for bending and twist (atol in rad and rad/s). ζ
((N-1)·C, dimensionless) is the presliding state of the "stiction" friction law, absent for the
other laws. The energy accumulators (`ModelOptions.energy`) are the cable (or, driven by
displacements, the motor) work, the friction
and damping losses and, with a load, the external work (see `Energies`); the friction loss
is the heat only, so with the "stiction" law it leaves out the presliding energy stored in ζ.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .._model import ModelOptions, Robot, jacobian_blocks, kane_state
from ._tendon import DisplacementDrive, applied_tensions, motor_power

#: Energy accumulators without a load: cable work, friction loss, damping loss (a load adds
#: the external work).
N_ENERGY = 3


def energy_size(model: ModelOptions) -> int:
    """Number of energy accumulators at the end of the state (0 if `model.energy` is off)."""
    return (N_ENERGY + (model.load is not None)) if model.energy else 0


def friction_state_size(robot: Robot, model: ModelOptions) -> int:
    """Number of friction states in y: `state_size` per contact ((N-1)·C presliding states ζ
    for the "stiction" law, 0 for the laws without a state)."""
    return model.friction.state_size * (robot.n_disks - 1) * robot.n_cables


def split_extras(robot: Robot, model: ModelOptions, extra):
    """(the friction law's state or None, energy accumulators) from the entries of y after
    q, q̇; the state has the law's `state_shape` (ζ (N-1, C) for "stiction")."""
    size = friction_state_size(robot, model)
    if not size:
        return None, extra
    zeta = extra[..., :size].reshape(extra.shape[:-1] + model.friction.state_shape(robot))
    return zeta, extra[..., size:]


def state_scale(robot: Robot) -> jax.Array:
    """(N, 3) factors q -> radians: (L0, L0, 1)."""
    length = robot.segment_length
    return jnp.stack([length, length, jnp.ones_like(length)], -1)


def pack_state(robot: Robot, q, qd, extra) -> jax.Array:
    """The scaled state y (6N + len(extra),) from q, q̇ (N, 3) and the accumulators `extra`."""
    sc = state_scale(robot)
    return jnp.concatenate([(q * sc).reshape(-1), (qd * sc).reshape(-1), extra])


def unpack_state(robot: Robot, y):
    """(q, q̇, accumulators) from the scaled state y: q, q̇ (N, 3)."""
    n = robot.n_disks
    sc = state_scale(robot)
    q = y[: 3 * n].reshape(n, 3) / sc
    qd = y[3 * n : 6 * n].reshape(n, 3) / sc
    return q, qd, y[6 * n :]


@eqx.filter_jit
def vector_field(t, y, args):
    """dy/dt of the scaled state; `args` = (robot, drive, model): the drive is a
    `TensionProfile` or a `DisplacementDrive` (`_tendon`), the model a `ModelOptions`.

    A compiled function, so that inside a traced program (a solver's stages, an adjoint's
    recomputation, its linearisation and transpose) it is one call whose jaxpr JAX traces
    and transforms once and then takes from its caches: the lowering of the Tsit5 gradient
    of `tip_trajectory_fn` fell from 24.6 to 9.2 s with it.

    For a displacement run the first accumulator is the motor's work and the second adds the
    power the tendons take in and do not pass on (the samples subtract their stored energy
    from it, see `_tendon`)."""
    robot, drive, model = args
    q, qd, extra = unpack_state(robot, y)
    zeta, _ = split_extras(robot, model, extra)
    tensions = applied_tensions(robot, drive, model, t, q, qd, zeta)
    st = kane_state(robot, q, qd, tensions, model, friction_state=zeta)
    sc = state_scale(robot)
    qdd = st.accelerations()
    parts = [(qd * sc).reshape(-1), (qdd * sc).reshape(-1)]
    if zeta is not None:
        parts.append(st.friction_state_rate.reshape(-1))
    if model.energy:
        if isinstance(drive, DisplacementDrive):  # motor work; the tendons' books (`_tendon`)
            p_motor = motor_power(robot, drive, t, tensions)
            passed = st.power_dissipation + (p_motor - st.power_cable)
            parts.append(jnp.stack([p_motor, passed, -st.power_damping]))
        else:
            parts.append(jnp.stack([st.power_cable, st.power_dissipation, -st.power_damping]))
        if model.load is not None:
            parts.append(st.power_external[None])
    return jnp.concatenate(parts)


@eqx.filter_jit
def approximate_jacobian(t, y, args):
    """Approximate ∂f/∂y (len(y), len(y)) of `vector_field` in the scaled state (see
    `jacobian_blocks`): [[0, I, 0], [S A_q S⁻¹, S A_q̇ S⁻¹, 0], [0, 0, 0]] (the presliding
    states and the accumulators get zero rows and columns)."""
    robot, drive, model = args
    q, qd, extra = unpack_state(robot, y)
    zeta, _ = split_extras(robot, model, extra)
    tensions = applied_tensions(robot, drive, model, t, q, qd, zeta)
    a_q, a_qd = jacobian_blocks(robot, q, qd, tensions, model, friction_state=zeta)
    n3 = a_q.shape[0]
    sc = state_scale(robot).reshape(n3)
    a_q = sc[:, None] * a_q / sc[None, :]
    a_qd = sc[:, None] * a_qd / sc[None, :]
    size = y.shape[0]
    jac = jnp.zeros((size, size), y.dtype)
    jac = jac.at[:n3, n3 : 2 * n3].set(jnp.eye(n3))
    jac = jac.at[n3 : 2 * n3, :n3].set(a_q)
    return jac.at[n3 : 2 * n3, n3 : 2 * n3].set(a_qd)
