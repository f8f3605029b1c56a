"""Tiny 3-vector and 3x3 algebra as broadcast-multiply-and-sum on the trailing axes.

XLA:CPU calls a separate, unfused library kernel for every `dot` of 3x3 matrices; a
multiply-and-reduce instead fuses with its neighbours (2x faster statics residual), and unlike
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
    return jnp.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        -1,
    )


def matvec(m: jax.Array, v: jax.Array) -> jax.Array:
    """M v, (..., 3, 3) x (..., 3) -> (..., 3)."""
    return jnp.sum(m * v[..., None, :], axis=-1)


def tmatvec(m: jax.Array, v: jax.Array) -> jax.Array:
    """Mᵀ v, (..., 3, 3) x (..., 3) -> (..., 3)."""
    return jnp.sum(m * v[..., :, None], axis=-2)


def matmul(a: jax.Array, b: jax.Array) -> jax.Array:
    """A B, (..., 3, 3) x (..., 3, 3) -> (..., 3, 3)."""
    return jnp.sum(a[..., :, :, None] * b[..., None, :, :], axis=-2)
