"""Batches of input profiles (tensions or displacements): one profile whose array leaves carry
a leading batch axis B.

`simulate` runs a batch given a (B, C) array of constants, a list of profiles of one type and
the same static fields, or such a batched profile (`is_batched_profile`); `as_profile_batch`
turns any of them into the batched profile, `check_batch_values` checks every member at the
boundary, `batch_jump_times` merges the members' jump times (every member steps onto all of
them) and `chunk_of` cuts a fixed-size, padded chunk for one compiled `vmap`.
`check_profile_values` is the same check for the one profile of `simulate` and
`tip_trajectory_fn`.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model import Robot
from .._validation import any_tracer, check_batch, is_tracer
from ._profiles import (
    TENSION,
    ConstantProfile,
    InputKind,
    InputProfile,
    RampProfile,
    SampledProfile,
    StepProfile,
    profile_classes,
)

#: Fields of the built-in profiles that hold the input values: checked to be >= 0 for tensions.
_VALUE_FIELDS = ("values", "before", "initial")


def _arrays(tree):
    return [x for x in jax.tree_util.tree_leaves(tree) if eqx.is_array(x)]


def stack_profiles(profiles) -> InputProfile:
    """One batched profile from a list of profiles of the same type and static fields (step
    time, ramp start/duration, sample count): every array leaf gets a leading batch axis.
    Tension or displacement profiles, all of the first one's kind (for `simulate`)."""
    profiles = list(profiles)
    if not profiles:
        raise ValueError("profiles: the batch is empty")
    first = profiles[0]
    base = profile_classes(first.kind)[0] if isinstance(first, InputProfile) else None
    for k, p in enumerate(profiles):
        if base is None or not isinstance(p, base):
            expected = (
                "a TensionProfile or DisplacementProfile"
                if base is None
                else f"a {base.__name__} (as profiles[0])"
            )
            raise ValueError(f"profiles[{k}]: expected {expected}, got {type(p).__name__}")
    ref = jax.tree_util.tree_structure(profiles[0])
    shapes0 = [np.shape(x) for x in jax.tree_util.tree_leaves(profiles[0])]
    for k, p in enumerate(profiles[1:], 1):
        if jax.tree_util.tree_structure(p) != ref:
            raise ValueError(
                f"profiles[{k}] ({type(p).__name__}) differs from profiles[0] "
                f"({type(profiles[0]).__name__}) in type or static fields (step time, ramp "
                "start/duration, function): a batch shares them"
            )
        shapes = [np.shape(x) for x in jax.tree_util.tree_leaves(p)]
        if shapes != shapes0:
            raise ValueError(f"profiles[{k}]: array shapes {shapes} differ from profiles[0] "
                             f"{shapes0} (same number of cables and samples needed)")
    if not _arrays(profiles[0]):
        raise ValueError(f"{type(profiles[0]).__name__} has no array leaves to batch over")
    return jax.tree_util.tree_map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]),
                                  *profiles)


def _batch_size(profiles: InputProfile) -> int:
    leaves = _arrays(profiles)
    if not leaves:
        raise ValueError(f"profiles: {type(profiles).__name__} has no array leaves to batch "
                         "over; pass a (B, C) array or a list of profiles")
    sizes = {x.shape[0] if x.ndim else None for x in leaves}
    if len(sizes) != 1 or None in sizes:
        raise ValueError(
            f"profiles: every array leaf of a batched {type(profiles).__name__} needs the same "
            f"leading batch axis, got shapes {[tuple(x.shape) for x in leaves]} (use "
            "stack_profiles to build one from a list)"
        )
    return int(sizes.pop())


def is_batched_profile(profile: InputProfile) -> bool:
    """True for a batched built-in profile: its `values` carry a leading batch axis ((B, C), or
    (B, K, C) sampled). Function profiles (no array leaves) are single."""
    values = getattr(profile, "values", None)
    if not eqx.is_array(values):
        return False
    return values.ndim > (2 if isinstance(profile, SampledProfile) else 1)


def member_profile(profiles: InputProfile, k: int) -> InputProfile:
    """Profile `k` of a batched profile."""
    return jax.tree_util.tree_map(lambda x: x[k] if eqx.is_array(x) else x, profiles)


def as_profile_batch(robot: Robot, profiles, kind: InputKind = TENSION
                     ) -> tuple[InputProfile, int]:
    """(batched profile, B) from a (B, C) array, a list of profiles or a batched profile of
    `kind` (tensions by default)."""
    base, constant, _ = profile_classes(kind)
    if isinstance(profiles, InputProfile):
        batched = profiles
    elif (
        isinstance(profiles, (list, tuple))
        and profiles
        and any(isinstance(p, InputProfile) for p in profiles)
    ):
        batched = stack_profiles(profiles)
    else:
        if any_tracer(profiles):
            t = jnp.asarray(profiles, dtype=jnp.float64)
        else:
            t = jnp.asarray(check_batch(robot, profiles, "profiles",
                                        non_negative=kind.non_negative))
        template = constant(np.zeros(robot.n_cables))
        batched = eqx.tree_at(lambda p: p.values, template, t)
    if not isinstance(batched, base):
        raise ValueError(
            f"profiles: expected {kind.quantity} ({base.__name__}s), got a {type(batched).__name__}"
        )
    b = _batch_size(batched)
    one = member_profile(batched, 0)
    if one.n_cables != robot.n_cables:
        raise ValueError(
            f"profiles: the robot has {robot.n_cables} cables, the profiles give {one.n_cables}"
        )
    out = jax.eval_shape(one, jnp.zeros(()))
    if getattr(out, "shape", None) != (robot.n_cables,):
        raise ValueError(f"profiles: a profile must return ({robot.n_cables},) "
                         f"{kind.quantity}, got {getattr(out, 'shape', type(out))}")
    return batched, b


def _first_bad(mask) -> int:
    return int(np.argwhere(mask.reshape(mask.shape[0], -1).any(axis=1))[0][0])


def _check_leaves(batched: InputProfile, label, kind: InputKind = TENSION) -> None:
    """Finite array leaves, value fields >= 0 (for a `kind` that asks for it), sampled times
    increasing (member `k` is named `label(k)`)."""
    name = type(batched).__name__
    for field in getattr(batched, "__dataclass_fields__", {}):
        x = getattr(batched, field)
        if not eqx.is_array(x):
            continue
        x = np.asarray(x)
        if not np.issubdtype(x.dtype, np.number):
            continue
        if not np.all(np.isfinite(x)):
            k = _first_bad(~np.isfinite(x))
            raise ValueError(
                f"{label(k)} ({name}.{field}): values must be finite, got {x[k].tolist()}"
            )
        if kind.non_negative and field in _VALUE_FIELDS and np.any(x < 0):
            k = _first_bad(x < 0)
            raise ValueError(f"{label(k)} ({name}.{field}): {kind.quantity} must be >= 0 "
                             f"({kind.reason}), got {x[k].tolist()}")
    if isinstance(batched, SampledProfile):
        t = np.asarray(batched.times)
        if np.any(np.diff(t, axis=-1) <= 0):
            k = _first_bad(np.diff(t, axis=-1) <= 0)
            raise ValueError(f"{label(k)} ({name}.times): times must be strictly increasing")


def _check_at_times(evaluate, times: jax.Array, label, kind: InputKind = TENSION) -> None:
    """The values `evaluate(times)` (B, T, C) are finite (and >= 0 for tensions): the check
    that also covers custom profiles and functions. Skipped for a function of traced values (under
    `jit`/`grad`), which has no values to check."""
    with jax.ensure_compile_time_eval():  # concrete also inside a caller's jit
        values = evaluate(times)
    if is_tracer(values):
        return
    values = np.asarray(values)
    bad = ~np.isfinite(values) | ((values < 0) if kind.non_negative else False)
    if np.any(bad):
        k, i, c = np.argwhere(bad)[0]
        t = float(np.asarray(times)[i])  # concrete output times, also under a caller's jit
        rule = f"finite and >= 0 ({kind.reason})" if kind.non_negative else "finite"
        raise ValueError(f"{label(k)}: the {kind.quantity[:-1]} of cable {c + 1} at t = {t:g} "
                         f"s is {values[k, i, c]:g} {kind.unit}; {kind.quantity} must be "
                         f"{rule}")


def check_batch_values(batched: InputProfile, times: jax.Array,
                       kind: InputKind = TENSION) -> None:
    """Finite leaves; tension fields >= 0 (for tensions); sampled times increasing; the values
    at the output times `times` (s) finite (tensions also >= 0; covers custom profiles).
    Errors name the first bad profile."""

    def label(k):
        return f"profiles[{k}]"

    _check_leaves(batched, label, kind)
    _check_at_times(lambda ts: batch_values(batched, ts), times, label, kind)


def batch_values(batched: InputProfile, times: jax.Array) -> jax.Array:
    """The values (B, T, C) of every member of a batched profile at the times (T,) s."""
    return jax.vmap(lambda p: jax.vmap(p)(times))(batched)


def check_profile_values(profile: InputProfile, times: jax.Array, name: str) -> None:
    """`check_batch_values` for the one concrete profile of `simulate` and `tip_trajectory_fn`
    (`name`: its argument, for messages; the rules of its `kind`): before integrating, so that
    a negative or NaN tension (a NaN displacement) is an input error, not a silent clamp or a
    run to the step limit.
    """

    def label(k):
        return name

    kind = profile.kind
    _check_leaves(jax.tree_util.tree_map(lambda x: x[None] if eqx.is_array(x) else x, profile),
                  label, kind)
    _check_at_times(lambda ts: jax.vmap(profile)(ts)[None], times, label, kind)


def batch_jump_times(batched: InputProfile, b: int) -> list[float] | set[float]:
    """The union of the jump times (s) of the `b` members, in any order."""
    if isinstance(batched, SampledProfile):
        return [float(t) for t in np.unique(np.asarray(batched.times).reshape(-1))]
    jumps = set()
    for k in range(b):
        jumps.update(member_profile(batched, k).jump_times)
        if k == 0 and not _arrays_vary_jumps(batched):
            break
    return jumps


def _arrays_vary_jumps(batched) -> bool:
    # Built-in profiles other than the sampled ones keep their jump times in static fields
    # (shared by the batch); a custom profile may compute them from its leaves.
    return not isinstance(batched, (ConstantProfile, StepProfile, RampProfile))


def chunk_of(batched: InputProfile, start: int, size: int) -> InputProfile:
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
