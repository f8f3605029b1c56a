"""Derivatives of the equilibrium from the implicit function theorem, never from unrolling the
solver: dq* = −J⁻¹ ∂Q/∂θ dθ at Q(q*, θ) = 0, with θ the robot, the tensions, the friction
factors and the load. Attached as a `custom_jvp`, so `jacfwd`, `jacrev`, `grad` and `vmap` all
work through `solve_statics` (reverse mode transposes the linear JVP).
"""

from __future__ import annotations

from functools import partial

import jax

from .._model import lu_factor, lu_solve
from ._residual import angle_scale, forward_difference_jacobian, statics_residual

#: Iterative-refinement steps of the implicit derivative (see `implicit_solution_jvp`).
IMPLICIT_REFINEMENTS = 1


@partial(jax.custom_jvp, nondiff_argnums=(2,))
def implicit_solution(q_star, params, iterations):
    """Identity on q*, with the implicit-function-theorem derivative attached."""
    return q_star


@implicit_solution.defjvp
def implicit_solution_jvp(iterations, primals, tangents):
    # dq = −J⁻¹ ∂Q/∂p·dp with J = ∂Q/∂q at q*. J is factorised from forward differences
    # (24 batched residuals, ~4x cheaper than an exact 24-tangent jacfwd), and the solve is made
    # exact by iterative refinement with the exact product J·dq (one forward-mode tangent per
    # direction): dq ← dq − J_fd⁻¹ (rhs + J dq). The difference J − J_fd is ~1e-8 relative,
    # so each refinement gains ~8 digits; one reaches ~1e-15 here.
    q_star, params = primals
    _, dparams = tangents
    shape = q_star.shape
    robot = params[0]
    h = (1e-7 / angle_scale(robot)).reshape(-1)

    def residual(x):
        return statics_residual(x.reshape(shape), params, iterations).reshape(-1)

    x_star = q_star.reshape(-1)
    jac_fd = forward_difference_jacobian(residual, x_star, residual(x_star), h)
    factor = lu_factor(jax.lax.stop_gradient(jac_fd))
    _, rhs = jax.jvp(lambda p: statics_residual(q_star, p, iterations), (params,), (dparams,))
    rhs = rhs.reshape(-1)
    dq = -lu_solve(factor, rhs)
    for _ in range(IMPLICIT_REFINEMENTS):
        _, j_dq = jax.jvp(residual, (x_star,), (dq,))
        dq = dq - lu_solve(factor, rhs + j_dq)
    return q_star, dq.reshape(shape)
