"""`KaneRosenbrock`: a linearly implicit Rosenbrock-W solver for Kane's equations, as a diffrax
solver.

Why. The stiffness of the equations of motion is in a few places that a cheap matrix captures:
the elastic modes (−M⁻¹K, up to ~600 Hz for the paper's robot), the Kelvin–Voigt damping and,
near rest, the friction band, a viscous damper of slope 1/ḋ_sat (−M⁻¹C with C = C_damp + C_fric,
strongly negative real eigenvalues). Explicit Runge–Kutta steps are bounded by the last one;
ESDIRK steps are not, but each one iterates Newton on 4-7 stages. A Rosenbrock
method solves one linear system per stage instead, and a *W*-method keeps its order for any
approximation of the Jacobian, so the matrix may be the cheap one:

    J ≈ [[0, I], [−M⁻¹K, −M⁻¹C]]      (scaled state; the energy accumulators get J = 0)

(with the "stiction" friction law, also the coupling of its presliding states, see
`PreslidingCoupling`; driven by displacements, K and C also hold the tendons' stiffness
Σ_j ∇ℓ_j (∂T_j/∂q)ᵀ and damping Σ_j ∇ℓ_j (∂T_j/∂q̇)ᵀ, `tendon_matrices`)

with M, C from `newton_blocks` (≈ one vector-field evaluation) and K = diag(`Robot.stiffness`).
The stage systems (I/(hγ) − J) u = r never form M⁻¹: with r = (r_q, r_v),

    (M/(hγ) + C + hγ K) u_v = M r_v − hγ K r_q,        u_q = hγ (r_q + u_v),

one LU factorisation of a (3N, 3N) matrix per step and one pair of triangular solves per stage.

Method. ROS34PW2 of Rang & Angermann (BIT 45, 2005): four stages, order 3 as a W-method,
stiffly accurate and L-stable, with an embedded order-2 solution for step-size control. The
embedded weights used here are the ones that satisfy the order-2 W-conditions exactly with
b̂₃ = 1/2 (`tests/test_rosenbrock.py` checks all conditions). The stages are written in the
transformed variables u_i = Σ_j γ_ij k_j (Hairer & Wanner, Solving ODEs II, §IV.7), which need
no Jacobian-vector products. The time derivative of the vector field is taken as zero (the
tension profiles are piecewise smooth; the controller stops at their jumps), which a W-method
allows: it is the exact method for the autonomised system with a zero column in J.

Derivatives (`jax.grad`, `jvp` through `diffeqsolve`) treat the matrix as a constant: the
tangents are then the same W-method applied to the sensitivity equations, of the same order.

Per step: four vector-field evaluations (the last, at the new state, is reused as the first of
the next step and for the cubic Hermite dense output), one `newton_blocks`, one LU.
"""

from __future__ import annotations

from typing import ClassVar

import diffrax
import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import numpy as np

from .._model import lu_factor, lu_solve, newton_blocks
from ._state import split_extras, state_scale, unpack_state
from ._tendon import DisplacementDrive, applied_tensions, tendon_matrices

# ROS34PW2 (Rang & Angermann 2005) in the (alpha, gamma) form: k_i from
# (I − hγJ) k_i = h f(y + Σ α_ij k_j) + hJ Σ γ_ij k_j, y1 = y + Σ b_i k_i.
GAMMA = 4.3586652150845900e-01
_ALPHA = np.array([
    [0.0, 0.0, 0.0, 0.0],
    [8.7173304301691801e-01, 0.0, 0.0, 0.0],
    [8.4457060015369423e-01, -1.1299064236484185e-01, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
])
_GAMMA_OFF = np.array([
    [0.0, 0.0, 0.0, 0.0],
    [-8.7173304301691801e-01, 0.0, 0.0, 0.0],
    [-9.0338057013044082e-01, 5.4180672388095326e-02, 0.0, 0.0],
    [2.4212380706095346e-01, -1.2232505839045147e00, 5.4526025533510214e-01, 0.0],
])
_B = np.array([2.4212380706095346e-01, -1.2232505839045147e00, 1.5452602553351020e00,
               4.3586652150845900e-01])


def _embedded_weights() -> np.ndarray:
    """b̂ of order 2 (W-conditions Σb̂ = 1, Σb̂α = 1/2, Σb̂β = 1/2 − γ) with b̂₃ = 1/2."""
    alpha = _ALPHA.sum(1)
    beta = (_ALPHA + _GAMMA_OFF).sum(1)
    rows = np.stack([np.ones(4), alpha, beta])
    rhs = np.array([1.0, 0.5, 0.5 - GAMMA]) - 0.5 * rows[:, 2]
    free = rows[:, [0, 1, 3]]
    b1, b2, b4 = np.linalg.solve(free, rhs)
    return np.array([b1, b2, 0.5, b4])


_B_EMBEDDED = _embedded_weights()


def transformed_coefficients():
    """(a, c, m, m̂, α_i) of the transformed stages u_i = Σ_j Γ_ij k_j (Γ = γ_off + γI):
    (I/(hγ) − J) u_i = f(t0 + α_i h, y0 + Σ a_ij u_j) + Σ c_ij u_j / h, y1 = y0 + Σ m_i u_i,
    error Σ (m_i − m̂_i) u_i."""
    full = _GAMMA_OFF + GAMMA * np.eye(4)
    inverse = np.linalg.inv(full)
    a = _ALPHA @ inverse
    c = np.eye(4) / GAMMA - inverse
    return a, c, _B @ inverse, _B_EMBEDDED @ inverse, _ALPHA.sum(1)


_A, _C, _M, _M_EMBEDDED, _NODES = transformed_coefficients()

# The evaluations of a step after f0 (`KaneRosenbrock.step`): index j, the point y0 + a_j · u,
# the right-hand side term c_j · u / h and the time node of stages 2-4, then f1 at
# y1 = y0 + m · u and t1 (its c_j is unused: there is no fifth stage).
_EVALUATION_ROWS = (
    np.arange(1, 5),
    np.concatenate([_A[1:], _M[None]]),
    np.concatenate([_C[1:], np.zeros((1, 4))]),
    np.concatenate([_NODES[1:], [1.0]]),
)

# One compiled call (as `vector_field`): traced and transformed once per program.
_newton_blocks = eqx.filter_jit(newton_blocks)


class StageSystem:
    """The factorised stage matrix I/(hγ) − J at one step, solving for scaled right-hand
    sides r (len(y),) (see the module docstring)."""

    def __init__(self, robot, q, qd, zeta, tensions, model, step_gamma, tendon=None):
        # The matrix is held constant under differentiation: a W-method's order holds for
        # any matrix, so the tangents are the same W-method applied to the sensitivity
        # equations (with the same approximate Jacobian), and nothing of `newton_blocks`
        # enters the derivative program.
        mass, damp, coupling = jax.lax.stop_gradient(
            _newton_blocks(robot, q, qd, tensions, model, zeta))
        n3 = mass.shape[0]
        self.n3 = n3
        self.step_gamma = step_gamma
        self.mass = mass
        self.coupling = coupling  # the presliding states of the "stiction" law, or None
        self.stiffness = jax.lax.stop_gradient(robot.stiffness.reshape(n3))
        self.scale = state_scale(robot).reshape(n3)
        matrix = mass / step_gamma + damp + step_gamma * self.stiffness[None, :] * jnp.eye(n3)
        if coupling is not None:
            matrix = matrix + step_gamma * coupling.stiffness()
        # The tendons of a displacement run, springs in series with the robot: their
        # stiffness (3N, 3N) joins K in the matrix and in the right-hand side, their damping
        # (the base tensions follow the friction band) joins C.
        self.tendon = None
        if tendon is not None:
            self.tendon, tendon_damping = jax.lax.stop_gradient(tendon)
            matrix = matrix + step_gamma * self.tendon
            if tendon_damping is not None:
                matrix = matrix + tendon_damping
        self.factor = lu_factor(matrix)

    def solve(self, r):
        n3, sc, hg = self.n3, self.scale, self.step_gamma
        r_q, r_v, r_e = r[:n3] / sc, r[n3 : 2 * n3] / sc, r[2 * n3 :]
        rhs = self.mass @ r_v - hg * self.stiffness * r_q
        if self.tendon is not None:
            rhs = rhs - hg * (self.tendon @ r_q)
        if self.coupling is None:
            u_v = lu_solve(self.factor, rhs)
            u_e = hg * r_e
        else:  # ζ first among the extras: (M/hγ + C + hγ(K + K_p)) u_v = ... + hγ B r_ζ
            shape = self.coupling.gain.shape
            r_z = r_e[: shape[0] * shape[1]].reshape(shape)
            u_v = lu_solve(self.factor, rhs + hg * self.coupling.force(r_z))
            u_z = hg * (r_z + self.coupling.rate(u_v))
            u_e = jnp.concatenate([u_z.reshape(-1), hg * r_e[r_z.size :]])
        u_q = hg * (r_q + u_v)
        return jnp.concatenate([u_q * sc, u_v * sc, u_e])


class KaneRosenbrock(diffrax.AbstractAdaptiveSolver):
    """ROS34PW2, a Rosenbrock-W method of order 3 (embedded order 2), for `vector_field` with
    args = (robot, drive, model): see the module docstring. For an `ODETerm` of cr_jax's
    vector field only (it builds its matrix from the args); use it with a PID controller
    (adaptive, `Integrator(solver="ros34pw2", rtol=...)`) or a constant step.
    """

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = diffrax.ThirdOrderHermitePolynomialInterpolation

    def order(self, terms):
        return 3

    def error_order(self, terms):
        # The embedded solution is of order 2: the local error estimate is O(h³).
        return 3

    def init(self, terms, t0, t1, y0, args):
        # (first step, f(t0, y0)): the first step evaluates f0 itself, so that `init` adds no
        # copy of the vector field to the program.
        return jnp.asarray(True), jnp.zeros_like(y0)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        robot, drive, model = args
        first_step, f_last = solver_state
        h = t1 - t0
        q, qd, extra = unpack_state(robot, y0)
        zeta, _ = split_extras(robot, model, extra)
        tensions = applied_tensions(robot, drive, model, t0, q, qd, zeta)
        tendon = (tendon_matrices(robot, drive, model, t0, q, qd, zeta)
                  if isinstance(drive, DisplacementDrive) else None)
        system = StageSystem(robot, q, qd, zeta, tensions, model, GAMMA * h, tendon)
        # f0 is the last evaluation of the step before (FSAL) unless this is the first step
        # or one after a jump of the inputs; under `vmap` it is evaluated if any member needs
        # it (as in diffrax's Runge-Kutta solvers), and the others keep theirs.
        fresh = first_step | made_jump
        f0 = jax.lax.cond(eqxi.unvmap_any(fresh),
                          lambda: jnp.where(fresh, terms.vf(t0, y0, args), f_last),
                          lambda: f_last)
        stages = jnp.zeros((5,) + y0.shape, y0.dtype).at[0].set(system.solve(f0))

        def evaluation(stages, row):
            # Stages 2-4 and f1 at the new state as one loop body: with f0's, two copies of
            # the vector field in the program instead of four (compile time). The last
            # round's solve fills the unused slot 4.
            j, a_row, c_row, node = row
            point = y0 + a_row @ stages[:4]
            f = terms.vf(jnp.where(j == 4, t1, t0 + node * h), point, args)
            return stages.at[j].set(system.solve(f + (c_row / h) @ stages[:4])), (f, point)

        stages, (fs, points) = jax.lax.scan(evaluation, stages, _EVALUATION_ROWS)
        stages = stages[:4]
        y1, f1 = points[3], fs[3]  # y0 + m · u and f(t1, y1)
        error = jnp.asarray(_M - _M_EMBEDDED) @ stages
        dense_info = dict(y0=y0, y1=y1, k0=h * f0, k1=h * f1)
        return y1, error, dense_info, (jnp.asarray(False), f1), diffrax.RESULTS.successful

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)
