"""Batched linear algebra of the model (`_model/_linalg.py`): LAPACK's factorizations and
solves, one matrix at a time under `vmap`, so that two batched programs in flight never wait
on XLA's thread pool (see that module's docstring). Through the public `accelerations`
(Cholesky of the mass matrix and its triangular solves):

- a batch equals its members bit for bit;
- its derivatives under `vmap` agree in reverse and forward mode and with central
  differences (the solves are linear in the right-hand side and transpose);
- two threads running the same batched program at once both finish, with the same results
  (a smoke check: with this small robot it also finished with LAPACK's batched kernels; the
  two-device check in test_sharding.py, on the paper robot, is the one that hung with them).
"""

from __future__ import annotations

import threading

import jax
import jax.numpy as jnp
import numpy as np

import cr_jax as cr

ROBOT = cr.paper_robot(n_disks=3)
RNG = np.random.default_rng(3)
B = 6
Q = RNG.normal(scale=2.0, size=(B, 3, 3))  # 1/m, 1/m, rad
QD = RNG.normal(scale=5.0, size=(B, 3, 3))
T = RNG.uniform(0.0, 5.0, size=(B, 3))
OPTIONS = cr.ModelOptions(friction="smooth")


def accelerations(q, qd, t):
    return cr.model.accelerations(ROBOT, q, qd, t, OPTIONS)


BATCHED = jax.jit(jax.vmap(accelerations))
SINGLE = jax.jit(accelerations)


def test_a_batch_equals_its_members_bit_for_bit():
    batch = np.asarray(BATCHED(Q, QD, T))
    for k in range(B):
        np.testing.assert_array_equal(batch[k], SINGLE(Q[k], QD[k], T[k]))
    assert np.all(np.isfinite(batch))


def test_derivatives_under_vmap_agree_in_both_modes():
    weights = RNG.normal(size=(B, 3, 3))

    @jax.jit
    def loss(scale):  # a weighted sum of the accelerations (rad/s² · m⁻¹-like units)
        return jnp.sum(weights * jax.vmap(accelerations)(Q * scale[:, None, None], QD, T))

    scale = jnp.linspace(0.5, 1.5, B)
    rev = jax.jit(jax.grad(loss))(scale)
    fwd = jax.jit(jax.jacfwd(loss))(scale)
    eps = 1e-6
    # Central differences of the compiled loss (compiled once; eager calls of the batched
    # model would dispatch op by op).
    fd = np.array([(loss(scale.at[k].add(eps)) - loss(scale.at[k].add(-eps))) / (2 * eps)
                   for k in range(B)])
    np.testing.assert_allclose(rev, fd, rtol=1e-6, atol=1e-9 * np.max(np.abs(fd)))
    np.testing.assert_allclose(fwd, rev, rtol=1e-10, atol=1e-12 * np.max(np.abs(rev)))


def test_two_batched_programs_in_flight_finish():
    program = jax.jit(jax.vmap(lambda q, qd, t: jax.lax.fori_loop(
        0, 50, lambda i, v: v + 1e-6 * accelerations(q, v, t), qd)))
    args = tuple(jnp.asarray(np.tile(x, (8,) + (1,) * (x.ndim - 1))) for x in (Q, QD, T))
    expected = np.asarray(program(*args))
    results = [[], []]

    def run(k):
        for _ in range(10):
            results[k].append(np.asarray(program(*args)))

    threads = [threading.Thread(target=run, args=(k,), daemon=True) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not any(t.is_alive() for t in threads), "batched programs in two threads hung"
    for r in results[0] + results[1]:
        np.testing.assert_array_equal(r, expected)
