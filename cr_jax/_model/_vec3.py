"""Tiny 3-vector and 3x3 algebra as broadcast-multiply-and-sum on the trailing axes.

XLA:CPU calls a separate, unfused library kernel for every `dot` of 3x3 matrices; a
multiply-and-reduce instead fuses with its neighbours (a faster statics residual), and unlike
writing every component out by hand it keeps the graph small, so compile time stays low.
Shapes: vectors (..., 3), matrices (..., 3, 3).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def dot(a: jax.Array, b: jax.Array) -> jax.Array:
    """a·b over the last axis, (..., 3) x (..., 3) -> (...)."""
    return jnp.sum(a * b, axis=-1)


def cross(a: jax.Array, b: jax.Array) -> jax.Array:
    """a × b, (..., 3) x (..., 3) -> (..., 3)."""
    a0, a1, a2 = _components(a)
    b0, b1, b2 = _components(b)
    return jnp.concatenate([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _components(v: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    # The components as (..., 1) slices: one traced operation each (indexing adds a squeeze,
    # stacking a reshape per component), which keeps the graphs of the derivatives small.
    return tuple(jax.lax.slice_in_dim(v, i, i + 1, axis=-1) for i in range(3))


def matvec(m: jax.Array, v: jax.Array) -> jax.Array:
    """M v, (..., 3, 3) x (..., 3) -> (..., 3)."""
    return jnp.sum(m * v[..., None, :], axis=-1)


def tmatvec(m: jax.Array, v: jax.Array) -> jax.Array:
    """Mᵀ v, (..., 3, 3) x (..., 3) -> (..., 3)."""
    return jnp.sum(m * v[..., :, None], axis=-2)


def matmul(a: jax.Array, b: jax.Array) -> jax.Array:
    """A B, (..., 3, 3) x (..., 3, 3) -> (..., 3, 3)."""
    return jnp.sum(a[..., :, :, None] * b[..., None, :, :], axis=-2)
