"""The tip Jacobian of displacement-controlled statics: with respect to the cable displacements
and the tendon stiffnesses, from the implicit derivatives of `solve_statics_displacement`
(forward mode through `tip_derivatives`, the machinery of the tension Jacobian)."""

from __future__ import annotations

from typing import final

import equinox as eqx
import jax
import jax.numpy as jnp

from .._model import ExternalLoad, Robot
from .._statics import (
    DisplacementSolution,
    StaticsSolver,
    check_converged,
    displacement_arguments,
    resolve_solver,
    solve_statics_displacement,
)
from ._derivatives import AT_NON_EQUILIBRIUM, tip_derivatives


@final
class DisplacementJacobian(eqx.Module):
    """Tip Jacobians at a displacement-controlled equilibrium (leading batch axes under
    `vmap`).

    - `position` (3, C) m/m and `orientation` (3, C) rad/m: ∂p_tip/∂Δ and the spatial
      angular-velocity Jacobian (dR_tip = hat(orientation dΔ) R_tip) with respect to the base
      displacements; `rotation` (3, 3, C) 1/m: ∂R_tip/∂Δ.
    - `stiffness_position` (3, C) m/N and `stiffness_orientation` (3, C) rad/N: the same with
      respect to each cable's axial stiffness E_t A_t (0 for an inextensible cable: the limit
      of the derivative as the stiffness grows without bound).
    - `solution`: the `DisplacementSolution`.
    """

    position: jax.Array
    orientation: jax.Array
    rotation: jax.Array
    stiffness_position: jax.Array
    stiffness_orientation: jax.Array
    solution: DisplacementSolution

    @property
    def full(self) -> jax.Array:
        """(6, C): the displacement Jacobian's position rows on top of its orientation rows."""
        return jnp.concatenate([self.position, self.orientation], axis=-2)


@eqx.filter_jit
def _displacement_jacobian(robot, displacements, settings):
    c = robot.n_cables

    def solve(z):
        # z = (Δ (C,), tendon compliance (C,)): one forward pass for both Jacobians.
        r = eqx.tree_at(lambda x: x.tendon_compliance, robot, z[c:])
        return solve_statics_displacement(r, z[:c], **settings, throw=False)

    tip = tip_derivatives(solve, jnp.concatenate([displacements, robot.tendon_compliance]))
    # d/d(E_t A_t) = d/dc · dc/d(E_t A_t) = −c² d/dc (0 for c = 0: no inf reaches the chain).
    chain = -robot.tendon_compliance**2
    return DisplacementJacobian(
        position=tip.position[:, :c], orientation=tip.orientation[:, :c],
        rotation=tip.rotation[..., :c], stiffness_position=tip.position[:, c:] * chain,
        stiffness_orientation=tip.orientation[:, c:] * chain, solution=tip.solution)


def displacement_tip_jacobian(
    robot: Robot, displacements, *, friction="loading", friction_iterations: int | None = None,
    pretension=None, load: ExternalLoad | None = None, q0=None,
    solver: StaticsSolver | None = None, throw: bool = True,
) -> DisplacementJacobian:
    """Jacobians of the tip position and orientation with respect to the base displacements
    (C,) m and the tendon stiffnesses E_t A_t (C,) N at the equilibrium
    `solve_statics_displacement` finds (implicit differentiation; arguments as there).

    With `throw=True` a failed solve raises `NonConvergenceError`; with `throw=False` read
    `result.solution.status`. Pure: usable under `jit`, `vmap` (use `throw=False`).
    """
    # Checked here, before anything is traced: bad input is a one-line ValueError.
    displacements = displacement_arguments(robot, displacements, friction, friction_iterations,
                                           pretension, q0, throw)[0]
    settings = dict(friction=friction, friction_iterations=friction_iterations,
                    pretension=pretension, load=load, q0=q0, solver=resolve_solver(solver))
    out = _displacement_jacobian(robot, jnp.asarray(displacements), settings)
    if throw:
        return check_converged(out, out.solution.statics, "displacement_tip_jacobian",
                               AT_NON_EQUILIBRIUM)
    return out
