"""Process-wide set-up, imported first by `cr_jax/__init__.py`.

- float64: the model mixes stiffnesses of 1e-2 N m² with displacements of 1e-6 m, and float32
  loses the equilibria and the energy balance, so importing cr_jax turns on `jax_enable_x64`.
- `enable_compilation_cache`: JAX's persistent compilation cache, used by the command line so
  that a second run of a command starts faster.
- `XLA_CPU_FLAGS`: XLA:CPU settings that importing cr_jax adds to `$XLA_FLAGS` (before JAX
  starts its CPU backend; `CR_JAX_XLA_FLAGS=0` leaves `$XLA_FLAGS` alone). jaxlib 0.10 hands
  small reductions (the 3x3 multiply-and-sum products of `_model/_vec3.py`) to YNNPACK
  library fusions, which on these tiny shapes cost more than the loops XLA emits itself: a
  batch of 1,000 statics solves ran at 13,300-19,000 equilibria/s without them against
  7,500-9,700 with them, single solves alike (`scripts/bench_xla_flags.py`, 2026-12-17).
  And XLA:CPU's newer fusion emitters (MLIR-based, on by default in jaxlib 0.10) are turned
  off for the older elemental emitters: cr_jax's programs are many small fusions inside
  while loops, for which the newer emitters spend about twice the compile time for the same or
  slower code (`scripts/bench_xla_flags.py --compare emitters`; numbers in the README).
"""

from __future__ import annotations

import os
import pathlib

import jax

jax.config.update("jax_enable_x64", True)

#: Added to `$XLA_FLAGS` at import (see the module docstring): no YNNPACK library fusions, and
#: the elemental fusion emitters.
XLA_CPU_FLAGS = ("--xla_cpu_experimental_ynn_fusion_type=",
                 "--xla_cpu_use_fusion_emitters=false")
#: Environment variable that, set to "0", keeps cr_jax from touching `$XLA_FLAGS`.
XLA_FLAGS_ENV = "CR_JAX_XLA_FLAGS"


def add_xla_cpu_flags() -> None:
    """Append `XLA_CPU_FLAGS` to `$XLA_FLAGS` unless the user set that flag (or opted out).

    XLA reads `$XLA_FLAGS` when JAX first creates a backend, so this acts only if no JAX
    computation ran before cr_jax was imported. The flag exists in the jaxlib versions
    pyproject.toml admits (0.10.x); XLA stops the process on an unknown flag, so other
    versions are left alone."""
    if os.environ.get(XLA_FLAGS_ENV, "1").strip() == "0":
        return
    if jax.__version_info__[:2] != (0, 10):
        return
    flags = os.environ.get("XLA_FLAGS", "")
    missing = [f for f in XLA_CPU_FLAGS if f.split("=")[0] not in flags]
    if missing:
        os.environ["XLA_FLAGS"] = " ".join([flags, *missing]).strip()


add_xla_cpu_flags()

__version__ = "0.1.0"

#: Environment variable naming the cache folder ("" disables the cache).
CACHE_ENV = "CR_JAX_CACHE_DIR"


def enable_compilation_cache(path: str | os.PathLike | None = None) -> pathlib.Path | None:
    """Keep compiled XLA programs in `path` (default `$CR_JAX_CACHE_DIR`, else
    `~/.cache/cr_jax/xla`), so later processes reuse them. Returns the folder, or None if
    `$CR_JAX_CACHE_DIR` is set to an empty string (disabled) or the folder cannot be created."""
    if path is None:
        env = os.environ.get(CACHE_ENV)
        if env is not None and env.strip() == "":
            return None
        path = env or pathlib.Path.home() / ".cache" / "cr_jax" / "xla"
    folder = pathlib.Path(path).expanduser()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", str(folder))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    except (OSError, AttributeError):  # a read-only home, or a jax without the option: compile
        return None
    return folder
