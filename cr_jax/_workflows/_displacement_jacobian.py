"""`tip_jacobian`, for either input kind: under `Displacements` with respect to the cable
displacements and the tendon stiffnesses, from the implicit derivatives of the displacement
solve (forward mode through `tip_derivatives`, the machinery of the tension Jacobian); and the
identification's kernel: every disk position and tension with respect to the robot's parameters
at a batch of displacement-controlled equilibria (`displacement_derivative_kernel`)."""

from __future__ import annotations

from typing import final

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._batching import chunked_map
from .._inputs import Displacements, as_inputs
from .._model import ExternalLoad, Robot, check_robot
from .._statics import (
    StaticsSolution,
    StaticsSolver,
    check_converged,
    displacement_arguments,
    resolve_solver,
    solve_displaced,
    statics_arguments,
)
from .._validation import any_tracer, check_friction_iterations
from ._derivatives import (
    AT_NON_EQUILIBRIUM,
    KERNEL_CHUNK,
    PARAMETER_LEAVES,
    TipJacobian,
    tip_derivatives,
    tip_jacobian_tensioned,
)


@eqx.filter_jit
def _displacement_jacobian(robot, displacements, pretension, s, load, q0, iterations, solver):
    c = robot.n_cables

    def solve(z):
        # z = (Δ (C,), tendon compliance (C,)): one forward pass for both Jacobians.
        r = eqx.tree_at(lambda x: x.tendon_compliance, robot, z[c:])
        return solve_displaced(r, z[:c], pretension, s, iterations, load, q0, solver, False)

    tip = tip_derivatives(solve, jnp.concatenate([displacements, robot.tendon_compliance]))
    # d/d(E_t A_t) = d/dc · dc/d(E_t A_t) = −c² d/dc (0 for c = 0: no inf reaches the chain).
    chain = -robot.tendon_compliance**2
    return TipJacobian(
        position=tip.position[:, :c], orientation=tip.orientation[:, :c],
        rotation=tip.rotation[..., :c], solution=tip.solution,
        stiffness_position=tip.position[:, c:] * chain,
        stiffness_orientation=tip.orientation[:, c:] * chain)


def tip_jacobian(
    robot: Robot, inputs, *, friction_bound="loading", friction_iterations: int | None = None,
    load: ExternalLoad | None = None, q0=None, solver: StaticsSolver | None = None,
    throw: bool = True,
) -> TipJacobian:
    """Jacobians of the tip position (3, C) and orientation (3, C) with respect to the inputs
    at the equilibrium `solve_statics` finds (implicit differentiation): m/N and rad/N under
    `Tensions` (a plain array means tensions); m/m and rad/m under `Displacements`, with the
    Jacobians with respect to the tendon stiffnesses E_t A_t (C,) N too.

    Arguments as in `solve_statics` (`solver` a `StaticsSolver`). With `throw=True` a failed
    solve raises `NonConvergenceError`; with `throw=False` read `result.solution.status`.
    Pure: usable under `jit`, `vmap` (use `throw=False`) and differentiable again.
    """
    inputs = as_inputs(inputs, "tip_jacobian")
    solver = resolve_solver(solver)
    if isinstance(inputs, Displacements):
        # Checked here, before anything is traced: bad input is a one-line ValueError.
        d, pre, s, iterations, *_ = displacement_arguments(
            robot, inputs.values, friction_bound, friction_iterations, inputs.pretension, q0,
            throw)
        out = _displacement_jacobian(robot, d, pre, s, load, q0, iterations, solver)
    else:
        tensions, s, iterations, q0 = statics_arguments(robot, inputs.values, friction_bound,
                                                        friction_iterations, q0, throw)
        out = tip_jacobian_tensioned(robot, tensions, s, load, q0, iterations, solver)
    return check_converged(out, out.solution, "tip_jacobian", AT_NON_EQUILIBRIUM) if throw \
        else out


# -- the parameter-derivative kernel of displacement control -------------------------------------
#: The robot leaves `displacement_derivative_kernel` differentiates: `PARAMETER_LEAVES` and the
#: tendon compliance (C,) 1/N.
DISPLACEMENT_LEAVES = (*PARAMETER_LEAVES, "tendon_compliance")


@final
class DisplacementParameterJacobian(eqx.Module):
    """Derivatives of every disk position and of the applied tensions at displacement-controlled
    equilibria (a leading batch axis everywhere).

    - `solution`: the `StaticsSolution`s.
    - `positions[name]` (B, N, 3, *shape) and `tensions[name]` (B, C, *shape): derivatives of
      the disk positions (m per unit) and of the base tensions (N per unit) with respect to
      `name`, a leaf of `DISPLACEMENT_LEAVES` (its own shape and unit) or "pretension" ((C,), N).
    """

    solution: StaticsSolution
    positions: dict
    tensions: dict


def _leaves(robot):
    return [getattr(robot, name) for name in DISPLACEMENT_LEAVES]


def _displacement_derivatives(robot, displacements, pretension, s, iterations, solver):
    def f(z):
        leaves, pre = z
        r = eqx.tree_at(_leaves, robot, list(leaves))
        sol = solve_displaced(r, displacements, pre, s, iterations, None, None, solver, False)
        return (sol.disk_positions, sol.tensions), sol

    names = (*DISPLACEMENT_LEAVES, "pretension")
    (d_pos, d_ten), sol = jax.jacfwd(f, has_aux=True)((tuple(_leaves(robot)), pretension))
    return DisplacementParameterJacobian(
        solution=sol, positions=dict(zip(names, (*d_pos[0], d_pos[1]))),
        tensions=dict(zip(names, (*d_ten[0], d_ten[1]))))


@eqx.filter_jit
def _displacement_kernel(robot, displacements, pretension, s, iterations, solver):
    return jax.vmap(lambda d, f: _displacement_derivatives(robot, d, pretension, f, iterations,
                                                           solver))(displacements, s)


def displacement_derivative_kernel(robot: Robot, displacements, s, pretension=None,
                                   friction_iterations=None,
                                   solver: StaticsSolver | None = None
                                   ) -> DisplacementParameterJacobian:
    """`DisplacementParameterJacobian` for a batch (B, C) m of base displacements with
    per-sample friction factors s (B, N-1, C) and one pre-tension (C,) N (None: 0), in chunks
    of `KERNEL_CHUNK` (one compilation for any batch; numpy results), as `derivative_kernel` is
    for the tension solve. Runs eagerly."""
    if any_tracer(robot, displacements, s, pretension, solver):
        raise ValueError("the displacement derivative kernel runs eagerly; under jit/vmap use "
                         "jax.jacfwd(solve_statics) directly")
    check_robot(robot)
    iterations = check_friction_iterations(friction_iterations)
    solver = resolve_solver(solver)
    c = robot.n_cables
    pre = jnp.zeros(c) if pretension is None else jnp.asarray(pretension, dtype=jnp.float64)
    d = np.asarray(displacements, dtype=np.float64)
    both = np.concatenate([d, np.asarray(s, dtype=np.float64).reshape(d.shape[0], -1)], axis=1)
    shape = (robot.n_disks - 1, c)

    def run(chunk):
        return _displacement_kernel(robot, chunk[:, :c], pre, chunk[:, c:].reshape(-1, *shape),
                                    iterations, solver)

    return chunked_map(run, both, KERNEL_CHUNK, None, "derivatives")
