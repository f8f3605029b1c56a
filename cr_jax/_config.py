"""Process-wide set-up, imported first by `cr_jax/__init__.py`.

- float64: the model mixes stiffnesses of 1e-2 N m² with displacements of 1e-6 m, and float32
  loses the equilibria and the energy balance, so importing cr_jax turns on `jax_enable_x64`.
- `enable_compilation_cache`: JAX's persistent compilation cache, used by the command line so
  that a second run of a command starts faster.
"""

from __future__ import annotations

import os
import pathlib

import jax

jax.config.update("jax_enable_x64", True)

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
