"""`KaneChord`: the chord-Newton root finder of the implicit solvers, with the Newton matrix
of the stage equations built from the analytic `jacobian_blocks` (~2 vector-field evaluations
instead of a 48-column forward-mode Jacobian). What it needs of diffrax's private structures
comes from `_diffrax_adapter`."""

from __future__ import annotations

import diffrax
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx

from .._model import lu_factor, lu_solve
from ._diffrax_adapter import VeryChordState, check_compatibility, chord_state, stage_equation
from ._state import approximate_jacobian


class KaneChord(diffrax.VeryChord):
    """diffrax's `VeryChord` with the Newton matrix built from `jacobian_blocks`.

    The implicit RK stage equations are r(f) = f − F(t_i, y_partial + a_ii Δt f) (or the same in
    k = Δt f). Their Jacobian I − a_ii Δt ∂F/∂y is assembled from the cheap analytic
    approximation of ∂F/∂y instead of a forward-mode Jacobian of the whole vector field
    (≈ 50 vector-field evaluations, with a very large compiled program). The residual is
    exact, so the converged stages, the error estimates and gradients through the solve are
    those of the exact equations; only the Newton contraction rate depends on the
    approximation. diffrax passes the stage data as the root-finding `args` (its
    `_implicit_relation_f` / `_k`, which it documents as available to custom root finders);
    anything else falls back to the exact Jacobian. `KaneChord.check_diffrax()` raises if the
    installed diffrax no longer has the structures this relies on.
    """

    check_diffrax = staticmethod(check_compatibility)

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        stage = None if "init_state" in options or VeryChordState is None else \
            stage_equation(args, y)
        if stage is None:
            return super().init(fn, y, args, options, f_struct, aux_struct, tags)
        diagonal = stage.diagonal
        eye = jnp.eye(y.shape[0], dtype=y.dtype)

        def newton_matrix():
            yi = stage.yi_partial + diagonal * stage.increment
            return eye - (diagonal * stage.control) * approximate_jacobian(stage.ti, yi,
                                                                           stage.ode_args)

        # ESDIRK methods first ask for the matrix of their explicit stage (diagonal 0: the
        # identity); skip the Jacobian there.
        if not isinstance(diagonal, jax.core.Tracer) and np.all(np.asarray(diagonal) == 0):
            matrix = eye
        else:
            matrix = jax.lax.cond(diagonal == 0, lambda: eye, newton_matrix)
        operator = lx.MatrixLinearOperator(jax.lax.stop_gradient(matrix))
        linear_state = (operator, jax.lax.stop_gradient(self.linear_solver.init(operator, {})))
        return chord_state(linear_state, y)

    def terminate(self, fn, y, args, options, state, tags):
        # diffrax's VeryChord reports divergence whenever two iterations have not converged,
        # which suits an exact Newton matrix only. A chord iteration with an approximate matrix
        # contracts linearly (rate ~1e-3..1e-1 here), so keep iterating while it contracts and
        # report divergence only if it does not (rate >= 1) or `root_find_max_steps` runs out.
        del fn, y, args, options, tags
        at_least_two = state.step >= 2
        rate = state.diffsize / state.diffsize_prev
        factor = state.diffsize * rate / (1 - rate)
        small = state.diffsize < 10 ** (2 - jnp.finfo(state.diffsize.dtype).precision)
        diverged = ~jnp.isfinite(rate) | (rate >= 1)
        converged = (factor > 0) & (factor < self.kappa)
        terminate = at_least_two & (small | diverged | converged)
        result = optx.RESULTS.where(at_least_two & ~small & diverged,
                                    optx.RESULTS.nonlinear_divergence, optx.RESULTS.successful)
        linsolve_fail = state.result != optx.RESULTS.successful
        result = optx.RESULTS.where(linsolve_fail, state.result, result)
        return terminate | linsolve_fail, result


class MemberLU(lx.AbstractLinearSolver):
    """lineax's `LU` for a square matrix on flat vectors, with `lu_factor` and `lu_solve`:
    one matrix at a time under `vmap`, so that batch chunks in flight at once never wait on
    XLA's thread pool (see `_model/_linalg.py`)."""

    def init(self, operator, options):
        del options
        return lu_factor(operator.as_matrix()), eqxi.Static(False)

    def compute(self, state, vector, options):
        del options
        factor, transposed = state
        return lu_solve(factor, vector, transpose=transposed.value), lx.RESULTS.successful, {}

    def transpose(self, state, options):
        factor, transposed = state
        return (factor, eqxi.Static(not transposed.value)), {}

    def conj(self, state, options):
        return state, {}  # real matrices

    def assume_full_rank(self):
        return True
