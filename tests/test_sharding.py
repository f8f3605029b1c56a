"""Sweeps and batched `simulate` split their batch across all local devices (`jax.sharding`, a
1-D mesh over the batch axis). Tested on CPU with two forced host devices, in a subprocess (the
device count is fixed when jax starts): the sharded sweep must equal one `vmap` on one device,
the sharded batch of `simulate` the single runs, and batched factorizations running on both
devices at once must finish (they did not with LAPACK's batched kernels)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.optimised  # long fits and simulations (conftest.py)

SCRIPT = textwrap.dedent("""
    import diffrax
    import jax
    import numpy as np
    import cr_jax as cr

    assert jax.local_device_count() == 2, jax.devices()
    placed = []  # every placement the sweep asks for
    device_put = jax.device_put
    def spy(x, device=None, *args, **kwargs):
        placed.append(device)
        return device_put(x, device, *args, **kwargs)
    jax.device_put = spy
    robot = cr.paper_robot(n_disks=2)
    tensions = np.random.default_rng(0).uniform(0.0, 5.0, (7, 3))
    # The quasi-Newton solve alone (these loads converge without the continuation fallback,
    # which would only add compile time).
    quasi_newton = cr.StaticsSolver(continuation=False)
    # chunk_size 3 is rounded up to 4, a multiple of the 2 devices; 7 rows make 2 chunks.
    sweep = cr.sweep_statics(robot, tensions, batching=cr.Batching(chunk_size=3),
                             solver=quasi_newton)
    jax.device_put = device_put
    shardings = [p for p in placed if isinstance(p, jax.sharding.NamedSharding)]
    assert len(shardings) == 2 and all(p.mesh.size == 2 for p in shardings), placed
    one_device = jax.jit(jax.vmap(lambda t: cr.solve_statics(robot, t, solver=quasi_newton,
                                                             throw=False)))
    ref = one_device(jax.device_put(tensions, jax.devices()[0]))
    assert np.all(sweep.status == 0), sweep.status
    np.testing.assert_allclose(sweep.q, np.asarray(ref.q), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(sweep.num_steps, np.asarray(ref.num_steps))
    print("sharded sweep == one device")

    # simulate_batch: 3 profiles, chunk 3 -> 4 (two per device), against single runs.
    small = cr.paper_robot(n_disks=2)
    integrator = cr.Integrator(solver="ros34pw2", dt0=1e-3,
                               stepsize_controller=diffrax.ConstantStepSize())
    profiles = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.5, 0.0, 3.0]])
    placed.clear()
    jax.device_put = spy
    # Frictionless from straight and without energy bookkeeping: the smallest programs that
    # still integrate the cable tensions (no initial equilibrium to compile).
    options = dict(integrator=integrator, initial="straight",
                   model=cr.ModelOptions(friction="none", energy=False))
    batch = cr.simulate(small, profiles, 0.02, batching=cr.Batching(chunk_size=3), **options)
    jax.device_put = device_put
    shardings = [p for p in placed if isinstance(p, jax.sharding.NamedSharding)]
    assert shardings and all(p.mesh.size == 2 for p in shardings), placed
    for i, t in enumerate(profiles):
        single = cr.simulate(small, t, 0.02, **options)
        np.testing.assert_allclose(batch.q[i], np.asarray(single.q), rtol=1e-10, atol=1e-14)
    print("sharded simulate_batch == single runs")

    # Batched factorizations and solves on both devices at once: a loop of `accelerations`
    # (Cholesky of the mass matrix, triangular solves) and batched statics solves (an LU
    # inverse). LAPACK's batched kernels (jaxlib 0.10) wait on XLA's thread pool, and two
    # programs doing so at once stopped this program for good; cr_jax's run one matrix at a
    # time (`_model/_linalg.py`).
    P = jax.sharding.PartitionSpec
    mesh = jax.sharding.Mesh(np.array(jax.devices()), ("b",))
    rng = np.random.default_rng(1)
    paper = cr.paper_robot()  # 24 x 24 matrices: the hang needs kernels of some size
    qs, ts = rng.normal(size=(256, 8, 3)), rng.uniform(0.0, 5.0, (256, 3))
    def loop(q, t):
        acc = jax.vmap(lambda q, v, t: cr.model.accelerations(paper, q, v, t))
        v = jax.lax.fori_loop(0, 300, lambda i, v: v + 1e-6 * acc(q, v, t), q)
        sol = jax.vmap(lambda t: cr.solve_statics(paper, t, solver=quasi_newton,
                                                  throw=False))(t)
        return v, sol.q, sol.status
    in_specs = (P("b"), P("b"))
    sharded = jax.jit(jax.shard_map(loop, mesh=mesh, in_specs=in_specs, out_specs=P("b"),
                                    check_vma=False))
    v, q, status = (np.asarray(x) for x in sharded(qs, ts))
    assert np.all(status == 0) and np.all(np.isfinite(v)) and np.max(np.abs(q)) > 1.0
    # The same program with the two halves swapped between the devices: each row comes out
    # bit for bit the same, whichever device computed it and whatever the other one did
    # meanwhile (the rows of a half are vectorised in the same order on either device).
    swap = np.r_[128:256, 0:128]
    for got, want in zip(sharded(qs[swap], ts[swap]), (v, q, status)):
        np.testing.assert_array_equal(np.asarray(got), want[swap])
    print("factorizations on two devices at once finish")
""")


def test_batches_sharded_over_two_devices_equal_one_device():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "sharded sweep == one device" in out.stdout
    assert "sharded simulate_batch == single runs" in out.stdout
    assert "factorizations on two devices at once finish" in out.stdout
