"""Checks of user input at the boundary of the package, in one place.

Each check raises `ValueError` with a one-line message that names the argument (the command
line turns it into exit code 2). Traced values (under `jit`, `vmap`, `grad`) cannot be checked
on the host; where that matters the check is done with `eqx.error_if` instead.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np


def is_tracer(x) -> bool:
    """True for a value being traced by `jit`, `vmap` or `grad`."""
    return isinstance(x, jax.core.Tracer)


def any_tracer(*trees) -> bool:
    """True if any array leaf of the pytrees is being traced (under jit/vmap/grad)."""
    return any(is_tracer(leaf) for tree in trees for leaf in jax.tree_util.tree_leaves(tree))


def check_positive_int(name: str, value) -> int:
    """`value` as an int >= 1 (bools and floats are rejected)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def check_friction_iterations(value) -> int | None:
    """None (the exact friction limit) or the paper's number of friction rounds, an int >= 1."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"friction_iterations must be >= 1 (an integer) or None, got {value!r}")
    return int(value)


def as_float64(value, name: str):
    """`value` as a float64 array: a jax array when traced, else numpy (a one-line
    `ValueError` naming `name` if it is not numbers)."""
    if is_tracer(value):
        return jnp.asarray(value, dtype=jnp.float64)
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name}: expected numbers, got {value!r}") from err


def check_tensions(robot, tensions, name: str = "tensions", *, check_traced: bool = True):
    """Applied tensions (C,) N: finite and >= 0. Returns numpy float64; when traced, a jax
    array checked by `eqx.error_if` (`check_traced`) or unchecked (the caller handles them)."""
    return check_per_cable(robot, tensions, name, check_traced=check_traced, non_negative=True)


def check_displacements(robot, displacements, name: str = "displacements", *,
                        check_traced: bool = True):
    """Base displacements (C,) m of the cables (positive = pulled in): finite, any sign.
    Returns and checks as `check_tensions` does."""
    return check_per_cable(robot, displacements, name, check_traced=check_traced,
                           non_negative=False)


def check_per_cable(robot, values, name: str, *, check_traced: bool, non_negative: bool):
    """One value per cable (C,): finite and (`non_negative`) >= 0 (a cable cannot push).
    Returns numpy float64; when traced, a jax array checked by `eqx.error_if`
    (`check_traced`) or unchecked (the caller handles them)."""
    t = as_float64(values, name)
    if t.shape != (robot.n_cables,):
        raise ValueError(
            f"{name}: expected shape ({robot.n_cables},) (one per cable), got {t.shape}"
        )
    if is_tracer(t):
        if not check_traced:
            return t
        if not non_negative:
            return eqx.error_if(t, jnp.any(~jnp.isfinite(t)), f"{name} must be finite")
        return eqx.error_if(t, jnp.any(~jnp.isfinite(t) | (t < 0)),
                            f"{name} must be finite and >= 0 (cables cannot push)")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{name} must be finite, got {t}")
    if non_negative and np.any(t < 0):
        raise ValueError(f"{name} must be >= 0 (cables cannot push), got {t}")
    return t


def check_tension_batch(robot, tensions, name: str = "tensions") -> np.ndarray:
    """A batch (B, C) of applied tensions N: finite, >= 0, float64 numpy (not traced)."""
    return check_batch(robot, tensions, name, non_negative=True)


def check_displacement_batch(robot, displacements, name: str = "displacements") -> np.ndarray:
    """A batch (B, C) of base displacements m: finite, any sign, float64 numpy (not traced)."""
    return check_batch(robot, displacements, name, non_negative=False)


def check_batch(robot, values, name: str, *, non_negative: bool) -> np.ndarray:
    """A batch (B, C), one row per equilibrium and one column per cable: finite and
    (`non_negative`) >= 0, float64 numpy (not traced)."""
    t = as_float64(values, name)
    if t.ndim != 2 or t.shape[1] != robot.n_cables or t.shape[0] < 1:
        raise ValueError(f"{name}: expected shape (B, {robot.n_cables}) with B >= 1 (one row "
                         f"per equilibrium, one column per cable), got {t.shape}")
    bad = ~np.isfinite(t)
    if bad.any():
        row = int(np.argwhere(bad)[0][0])
        raise ValueError(f"{name}: row {row} is not finite: {t[row].tolist()}")
    if non_negative and np.any(t < 0):
        row = int(np.argwhere(t < 0)[0][0])
        raise ValueError(f"{name}: row {row} has a negative tension {t[row].tolist()} "
                         "(cables cannot push)")
    return t


def check_configuration(robot, q, name: str = "q0"):
    """Coordinates (N, 3) (β, γ [1/m], ε [rad]) as float64, or None. Anything with a `.q`
    (a `StaticsSolution`) gives its q."""
    if q is None:
        return None
    q = as_float64(getattr(q, "q", q), name)
    if q.shape != (robot.n_disks, 3):
        raise ValueError(f"{name}: expected shape ({robot.n_disks}, 3), got {q.shape}")
    if not is_tracer(q) and not np.all(np.isfinite(q)):
        raise ValueError(f"{name} must be finite")
    return jnp.asarray(q)


def check_friction_factors(s) -> None:
    """Friction factors s (any shape) must be finite and in [-1, 1]."""
    if is_tracer(s):
        return
    s = np.asarray(s, dtype=np.float64)
    if not np.all(np.isfinite(s)) or np.any(np.abs(s) > 1):
        raise ValueError("friction factors must be finite and in [-1, 1]")
