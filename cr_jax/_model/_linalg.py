"""Small dense factorizations and solves (Cholesky, LU with partial pivoting) whose batched
form runs one matrix at a time.

They are LAPACK's, with the arithmetic of `jax.scipy.linalg`. Under `vmap`, JAX would call
LAPACK's batched kernels (getrf, potrf, trsm), and those split the batch over XLA:CPU's
intra-op thread pool and wait on it (jaxlib's `ParallelBatchMap`): two such programs running
at once (batch chunks in flight on one CPU, or one per device of a sharded batch) each hold a
pool thread while waiting for the other, and on a 2-core machine the process stops for good
(jaxlib 0.10: `lapack_dgetrf_ffi`, `dpotrf`, `lapack_dtrsm_ffi` in `BlockingCounter::Wait`).
So the batched rules here are a `lax.map` of the unbatched call: the same arithmetic for every
member as for a single one (a batch equals its members bit for bit), at about the cost of the
batched kernels for these small matrices (24 x 24 for the paper robot; measured by
`scripts/bench_xla_flags.py`, docs/guide/performance.md).
Many right-hand sides for one matrix (`jacfwd` through a solve) stay one multi-column solve.

The factorizations are constants of any derivative (factor a `stop_gradient`ed matrix, or
differentiate around them as `spd_solve` does); the solves are linear in the right-hand side
and differentiate in both modes (`lax.custom_linear_solve`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _one_at_a_time(fn, columns_argument=None):
    """`fn(*arrays)` batched under `vmap` by a `lax.map` over the batched members. If only
    argument `columns_argument` (the right-hand side b, (n,) or (n, k)) is batched, it is one
    call with the batch as extra columns instead."""
    wrapped = jax.custom_batching.custom_vmap(fn)

    @wrapped.def_vmap
    def _rule(axis_size, in_batched, *args):
        batched = [b for b in in_batched]
        if not any(batched):
            out = wrapped(*args)
            return out, jax.tree_util.tree_map(lambda _: False, out)
        if columns_argument is not None and batched == [
                k == columns_argument for k in range(len(args))]:
            b = args[columns_argument]  # (axis, n) or (axis, n, k) -> (n, k * axis)
            columns = jnp.moveaxis(b, 0, -1).reshape(b.shape[1], -1)
            out = wrapped(*args[:columns_argument], columns, *args[columns_argument + 1:])
            out = jnp.moveaxis(out.reshape(b.shape[1:] + (axis_size,)), -1, 0)
            return out, True
        full = [a if b else jnp.broadcast_to(a, (axis_size,) + jnp.shape(a))
                for a, b in zip(args, batched)]
        out = jax.lax.map(lambda xs: wrapped(*xs), tuple(full))
        return out, jax.tree_util.tree_map(lambda _: True, out)

    return wrapped


@_one_at_a_time
def cholesky_upper(a: jax.Array) -> jax.Array:
    """Upper Cholesky factor U (n, n) of a symmetric positive definite a (n, n), a = Uᵀ U (as
    `jax.scipy.linalg.cho_factor(a)[0]`); solve with `cholesky_solve`."""
    return jax.scipy.linalg.cho_factor(a)[0]


@_one_at_a_time
def lu_factor(a: jax.Array) -> tuple[jax.Array, jax.Array]:
    """LU factorization with partial pivoting of a (n, n): (lu (n, n), permutation (n,)),
    a[permutation] = L U with L unit lower and U upper packed in lu; solve with `lu_solve`."""
    lu, _, permutation = jax.lax.linalg.lu(a)
    return lu, permutation


@_one_at_a_time
def inverse(a: jax.Array) -> jax.Array:
    """a⁻¹ (n, n), as `jnp.linalg.inv(a)` (inf or NaN entries where a is singular)."""
    return jnp.linalg.inv(a)


def _triangular(a, b, lower, transpose=False, unit=False):
    return jax.lax.linalg.triangular_solve(a, b, left_side=True, lower=lower,
                                           transpose_a=transpose, unit_diagonal=unit)


def _lu_solve_columns(lu, permutation, b):
    x = b[permutation].reshape(b.shape[0], -1)
    x = _triangular(lu, _triangular(lu, x, lower=True, unit=True), lower=False)
    return x.reshape(b.shape)


def _lu_solve_transposed_columns(lu, permutation, b):
    # aᵀ = Uᵀ Lᵀ P: solve Uᵀ then Lᵀ, then undo the row permutation.
    x = b.reshape(b.shape[0], -1)
    x = _triangular(lu, _triangular(lu, x, lower=False, transpose=True), lower=True,
                    transpose=True, unit=True)
    return jnp.zeros_like(x).at[permutation].set(x, unique_indices=True).reshape(b.shape)


def _cholesky_solve_columns(upper, b):
    x = _triangular(upper, b.reshape(b.shape[0], -1), lower=False, transpose=True)
    return _triangular(upper, x, lower=False).reshape(b.shape)


_lu_solve = _one_at_a_time(_lu_solve_columns, columns_argument=2)
_lu_solve_transposed = _one_at_a_time(_lu_solve_transposed_columns, columns_argument=2)
_cholesky_solve = _one_at_a_time(_cholesky_solve_columns, columns_argument=1)


def lu_solve(factor: tuple[jax.Array, jax.Array], b: jax.Array,
             transpose: bool = False) -> jax.Array:
    """x = a⁻¹ b (or a⁻ᵀ b with `transpose`), b (n,) or (n, k), from `lu_factor(a)` (the
    arithmetic of `jax.scipy.linalg.lu_solve`); differentiable in b, the factor held
    constant."""
    lu, permutation = jax.lax.stop_gradient(factor)
    lower = jnp.tril(lu, -1) + jnp.eye(lu.shape[0], dtype=lu.dtype)

    def matvec(x):  # a x = Pᵀ L U x, for the derivative rules only
        y = (lower @ (jnp.triu(lu) @ x.reshape(x.shape[0], -1))).reshape(x.shape)
        return jnp.zeros_like(y).at[permutation].set(y, unique_indices=True)

    def matvec_transposed(x):  # aᵀ x = Uᵀ Lᵀ P x
        y = x[permutation].reshape(x.shape[0], -1)
        return (jnp.triu(lu).T @ (lower.T @ y)).reshape(x.shape)

    forward = lambda _, r: _lu_solve(lu, permutation, r)  # noqa: E731
    backward = lambda _, r: _lu_solve_transposed(lu, permutation, r)  # noqa: E731
    if transpose:
        return jax.lax.custom_linear_solve(matvec_transposed, b, backward, forward)
    return jax.lax.custom_linear_solve(matvec, b, forward, backward)


def cholesky_solve(upper: jax.Array, b: jax.Array) -> jax.Array:
    """x = a⁻¹ b, b (n,) or (n, k), from `upper = cholesky_upper(a)` (the arithmetic of
    `jax.scipy.linalg.cho_solve((upper, False), b)`); differentiable in b."""
    upper = jax.lax.stop_gradient(upper)

    def matvec(x):  # a x = Uᵀ U x
        return (upper.T @ (upper @ x.reshape(x.shape[0], -1))).reshape(x.shape)

    return jax.lax.custom_linear_solve(matvec, b, lambda _, r: _cholesky_solve(upper, r),
                                       symmetric=True)


def solve(a: jax.Array, b: jax.Array) -> jax.Array:
    """x = a⁻¹ b, a (n, n) held constant (`stop_gradient`), b (n,) or (n, k): as
    `jnp.linalg.solve` for the matrix of a Newton step, differentiable in b only."""
    return lu_solve(lu_factor(jax.lax.stop_gradient(a)), b)
