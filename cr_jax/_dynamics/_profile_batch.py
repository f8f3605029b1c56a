"""Batches of tension profiles: one profile whose array leaves carry a leading batch axis B.

`simulate_batch` takes a (B, C) array of constant tensions, a list of profiles of one type and
the same static fields, or such a batched profile; `as_profile_batch` turns any of them into the
batched profile, `check_batch_values` checks every member at the boundary, `batch_jump_times`
merges the members' jump times (every member steps onto all of them) and `chunk_of` cuts a
fixed-size, padded chunk for one compiled `vmap`.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model import Robot
from .._validation import any_tracer, check_tension_batch
from ._profiles import ConstantTension, RampTension, SampledTension, StepTension, TensionProfile

#: Fields of the built-in profiles that hold tensions (N): checked to be >= 0.
_TENSION_FIELDS = ("values", "before", "initial")


def _arrays(tree):
    return [x for x in jax.tree_util.tree_leaves(tree) if eqx.is_array(x)]


def stack_profiles(profiles) -> TensionProfile:
    """One batched profile from a list of profiles of the same type and static fields (step
    time, ramp start/duration, sample count): every array leaf gets a leading batch axis."""
    profiles = list(profiles)
    if not profiles:
        raise ValueError("profiles: the batch is empty")
    for k, p in enumerate(profiles):
        if not isinstance(p, TensionProfile):
            raise ValueError(f"profiles[{k}]: expected a TensionProfile, got {type(p).__name__}")
    ref = jax.tree_util.tree_structure(profiles[0])
    shapes0 = [np.shape(x) for x in jax.tree_util.tree_leaves(profiles[0])]
    for k, p in enumerate(profiles[1:], 1):
        if jax.tree_util.tree_structure(p) != ref:
            raise ValueError(
                f"profiles[{k}] ({type(p).__name__}) differs from profiles[0] "
                f"({type(profiles[0]).__name__}) in type or static fields (step time, ramp "
                "start/duration, function): a batch shares them")
        shapes = [np.shape(x) for x in jax.tree_util.tree_leaves(p)]
        if shapes != shapes0:
            raise ValueError(f"profiles[{k}]: array shapes {shapes} differ from profiles[0] "
                             f"{shapes0} (same number of cables and samples needed)")
    if not _arrays(profiles[0]):
        raise ValueError(f"{type(profiles[0]).__name__} has no array leaves to batch over")
    return jax.tree_util.tree_map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]),
                                  *profiles)


def _batch_size(profiles: TensionProfile) -> int:
    leaves = _arrays(profiles)
    if not leaves:
        raise ValueError(f"profiles: {type(profiles).__name__} has no array leaves to batch "
                         "over; pass a (B, C) array or a list of profiles")
    sizes = {x.shape[0] if x.ndim else None for x in leaves}
    if len(sizes) != 1 or None in sizes:
        raise ValueError(
            f"profiles: every array leaf of a batched {type(profiles).__name__} needs the same "
            f"leading batch axis, got shapes {[tuple(x.shape) for x in leaves]} (use "
            "stack_profiles to build one from a list)")
    return int(sizes.pop())


def member_profile(profiles: TensionProfile, k: int) -> TensionProfile:
    """Profile `k` of a batched profile."""
    return jax.tree_util.tree_map(lambda x: x[k] if eqx.is_array(x) else x, profiles)


def as_profile_batch(robot: Robot, profiles) -> tuple[TensionProfile, int]:
    """(batched profile, B) from a (B, C) array, a list of profiles or a batched profile."""
    if isinstance(profiles, TensionProfile):
        batched = profiles
    elif isinstance(profiles, (list, tuple)) and profiles and all(
            isinstance(p, TensionProfile) for p in profiles):
        batched = stack_profiles(profiles)
    else:
        if any_tracer(profiles):
            t = jnp.asarray(profiles, dtype=jnp.float64)
        else:
            t = jnp.asarray(check_tension_batch(robot, profiles, "profiles"))
        template = ConstantTension(np.zeros(robot.n_cables))
        batched = eqx.tree_at(lambda p: p.values, template, t)
    b = _batch_size(batched)
    one = member_profile(batched, 0)
    if one.n_cables != robot.n_cables:
        raise ValueError(f"profiles: the robot has {robot.n_cables} cables, the profiles give "
                         f"{one.n_cables}")
    out = jax.eval_shape(one, jnp.zeros(()))
    if getattr(out, "shape", None) != (robot.n_cables,):
        raise ValueError(f"profiles: a profile must return ({robot.n_cables},) tensions, got "
                         f"{getattr(out, 'shape', type(out))}")
    return batched, b


def check_batch_values(batched: TensionProfile, times: jax.Array) -> None:
    """Finite leaves; tension fields >= 0; sampled times increasing; the tensions at the output
    times finite and >= 0 (covers custom profiles). Errors name the first bad profile."""
    def first_bad(mask) -> int:
        return int(np.argwhere(mask.reshape(mask.shape[0], -1).any(axis=1))[0][0])

    name = type(batched).__name__
    for field in getattr(batched, "__dataclass_fields__", {}):
        x = getattr(batched, field)
        if not eqx.is_array(x):
            continue
        x = np.asarray(x)
        if not np.issubdtype(x.dtype, np.number):
            continue
        if not np.all(np.isfinite(x)):
            k = first_bad(~np.isfinite(x))
            raise ValueError(f"profiles[{k}] ({name}.{field}): values must be finite, got "
                             f"{x[k].tolist()}")
        if field in _TENSION_FIELDS and np.any(x < 0):
            k = first_bad(x < 0)
            raise ValueError(f"profiles[{k}] ({name}.{field}): tensions must be >= 0 (cables "
                             f"cannot push), got {x[k].tolist()}")
    if isinstance(batched, SampledTension):
        t = np.asarray(batched.times)
        if np.any(np.diff(t, axis=-1) <= 0):
            k = first_bad(np.diff(t, axis=-1) <= 0)
            raise ValueError(f"profiles[{k}] (SampledTension.times): times must be strictly "
                             "increasing")
    values = np.asarray(jax.vmap(lambda p: jax.vmap(p)(times))(batched))
    if not np.all(np.isfinite(values)) or np.any(values < 0):
        k = first_bad(~np.isfinite(values) | (values < 0))
        raise ValueError(f"profiles[{k}]: the tensions must be finite and >= 0 at every output "
                         "time")


def batch_jump_times(batched: TensionProfile, b: int) -> list[float] | set[float]:
    """The union of the jump times (s) of the `b` members, in any order."""
    if isinstance(batched, SampledTension):
        return [float(t) for t in np.unique(np.asarray(batched.times).reshape(-1))]
    jumps = set()
    for k in range(b):
        jumps.update(member_profile(batched, k).jump_times)
        if k == 0 and not _arrays_vary_jumps(batched):
            break
    return jumps


def _arrays_vary_jumps(batched) -> bool:
    # Built-in profiles other than SampledTension keep their jump times in static fields
    # (shared by the batch); a custom profile may compute them from its leaves.
    return not isinstance(batched, (ConstantTension, StepTension, RampTension))


def chunk_of(batched: TensionProfile, start: int, size: int) -> TensionProfile:
    """Members start .. start + size - 1 of a batched profile, padded to `size` members by
    repeating the last one (every chunk has one shape: one compilation)."""
    def piece(x):
        if not eqx.is_array(x):
            return x
        p = x[start:start + size]
        if p.shape[0] < size:
            p = jnp.concatenate([p, jnp.repeat(p[-1:], size - p.shape[0], axis=0)])
        return p

    return jax.tree_util.tree_map(piece, batched)

