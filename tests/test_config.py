"""Process-wide settings of `cr_jax/_config.py`: the XLA:CPU flags added at import."""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import pytest

import cr_jax

ON_JAX_0_10 = jax.__version_info__[:2] == (0, 10)


@pytest.mark.skipif(not ON_JAX_0_10, reason="the flags are added on jax 0.10.x only")
def test_small_reductions_compile_to_xla_loops_not_library_fusions():
    # The 3x3 multiply-and-sum products of the model: with the flag in effect (added when
    # cr_jax was imported, before the CPU backend started) XLA emits its own loops for them.
    assert all(f.split("=")[0] in os.environ.get("XLA_FLAGS", "") for f in cr_jax.XLA_CPU_FLAGS)
    x = jnp.ones((64, 3, 3))
    text = jax.jit(lambda a: jnp.sum(a[..., :, :, None] * a[..., None, :, :], -2)).lower(
        x).compile().as_text()
    assert "ynn" not in text.lower()


def test_flags_added_once_and_never_over_the_users(monkeypatch):
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    monkeypatch.delenv("CR_JAX_XLA_FLAGS", raising=False)
    cr_jax.add_xla_cpu_flags()
    added = os.environ.get("XLA_FLAGS", "")
    if not ON_JAX_0_10:
        assert added == ""  # XLA stops on unknown flags: other versions are left alone
        return
    assert added.split() == list(cr_jax.XLA_CPU_FLAGS)
    cr_jax.add_xla_cpu_flags()
    assert os.environ["XLA_FLAGS"] == added  # not twice
    # The user's own setting of a flag (any value) and their other flags stay as they are;
    # the flags they did not set are added.
    for k, flag in enumerate(cr_jax.XLA_CPU_FLAGS):
        name = flag.split("=")[0]
        mine = f"--xla_force_host_platform_device_count=2 {name}=mine"
        monkeypatch.setenv("XLA_FLAGS", mine)
        cr_jax.add_xla_cpu_flags()
        others = [f for j, f in enumerate(cr_jax.XLA_CPU_FLAGS) if j != k]
        assert os.environ["XLA_FLAGS"].split() == [*mine.split(), *others]
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
    cr_jax.add_xla_cpu_flags()
    assert os.environ["XLA_FLAGS"].split() == ["--xla_force_host_platform_device_count=2",
                                               *cr_jax.XLA_CPU_FLAGS]
    # Opting out leaves $XLA_FLAGS alone.
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
    monkeypatch.setenv("CR_JAX_XLA_FLAGS", "0")
    cr_jax.add_xla_cpu_flags()
    assert os.environ["XLA_FLAGS"] == "--xla_force_host_platform_device_count=2"
