"""Dynamics over batches of inputs (`simulate` given a batch of tensions or displacements):
`simulate_many`.

One run per member of a batch, by `vmap` over the traced inputs of the integration in chunks of
`Batching.chunk_size` members (every chunk has the same shape, the last one is padded by
repeating its last profile, so one compilation serves any batch size and memory stays bounded
by the chunk). `profiles` is a (B, C) array of constant tensions (a step at t = 0 from the
initial state), a list of profiles of one type (same static fields: step time, ramp start and
duration), or one profile whose array leaves all carry a leading batch axis B (see
`stack_profiles`). The result is a `BatchSimulationResult`: the fields of `SimulationResult`
with a leading batch axis, with per-profile `status`, step counts and `success`.

Under `vmap` every profile of a chunk advances with its own adaptive step, but the chunk runs
until its slowest member is done (the others idle on masked steps), so group profiles of
similar difficulty. Jump times of the profiles (step times, sample times) are merged over the
batch and every member steps onto all of them.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax

from .._batching import (
    Batching,
    Progress,
    batch_sharding,
    concatenate,
    default_workers,
    map_chunks,
)
from .._model import Robot
from .._validation import any_tracer, check_positive_int
from ._options import DERIVATIVE_DT0
from ._profile_batch import (
    as_profile_batch,
    batch_jump_times,
    batch_values,
    check_batch_values,
    chunk_of,
)
from ._profiles import DISPLACEMENT, SampledProfile
from ._results import BatchSimulationResult, as_batch_result
from ._run import run_simulation
from ._setup import initial_traceable, initial_vector, jump_times_between
from ._single import check_below_rest, check_extensible, start_state, tendon_rest_lengths
from ._solve import solve_settings
from ._tendon import DisplacementDrive

DEFAULT_CHUNK = 32
# Above this many simulated seconds (profiles x duration), or when asked, a progress bar.
PROGRESS_THRESHOLD = 20.0


def _run_batch(robot, profiles, rest_lengths, model, y0, times, jump_ts, settings):
    """One `run_simulation` per member of the batched profile (tensions; displacements with
    the tendons' `rest_lengths` (C,) m, else None), under `vmap`."""
    def one(profile):
        drive = profile if rest_lengths is None else DisplacementDrive(
            displacements=profile, rest_lengths=rest_lengths)
        return run_simulation(robot, drive, model, y0, times, jump_ts, settings)

    return jax.vmap(one)(profiles)


_run_batch_jit = eqx.filter_jit(_run_batch)


def simulate_many(robot: Robot, kind, values, pretension, prep, initial,
                  batching: Batching) -> BatchSimulationResult:
    """`simulate` over a batch (the arguments as there; `kind` TENSION or DISPLACEMENT, `prep`
    what `prepare` checked): the batch in compiled chunks, or one traced `vmap`."""
    displaced = kind == DISPLACEMENT
    if displaced:
        check_extensible(robot)
    batched, b = as_profile_batch(robot, values, kind)
    rest = tendon_rest_lengths(robot, pretension) if displaced else None
    traced = any_tracer(batched, robot, prep.model, initial, rest)
    if not traced:  # all checks before the (compiled) initial equilibrium
        check_batch_values(batched, prep.times, kind)
        if displaced:
            check_below_rest(batch_values(batched, prep.times), prep.times, rest, "profiles")
        chunk, workers = _chunking(b, batching.chunk(DEFAULT_CHUNK), batching.workers)
    if displaced:
        q0, qd0, _ = start_state(robot, initial, pretension)
    else:
        q0, qd0 = initial_traceable(robot, initial)
    y0 = initial_vector(robot, q0, qd0, prep.model)
    if traced:
        return _traced_batch(robot, batched, b, rest, prep, y0)
    return _chunked_batch(robot, batched, b, rest, prep, y0, chunk, workers, batching.progress)


def _chunking(b: int, chunk_size, workers) -> tuple[int, int]:
    """(chunk size, workers) of a concrete batch of `b` members: a batch smaller than
    `workers * chunk_size` is cut into `workers` chunks, and with several local devices the
    chunk is a multiple of their number."""
    chunk = min(check_positive_int("chunk_size", chunk_size), b)
    workers = default_workers() if workers is None else check_positive_int("workers", workers)
    if workers > 1 and b < workers * chunk:  # a chunk for each worker
        chunk = -(-b // workers)
    sharding = batch_sharding()
    if sharding is not None:  # each chunk split evenly across the local devices
        chunk = -(-chunk // sharding.mesh.size) * sharding.mesh.size
    return chunk, workers


def _traced_batch(robot, batched, b, rest_lengths, prep, y0) -> BatchSimulationResult:
    """The whole batch as one traced `vmap` (under `jit`/`vmap`/`grad`)."""
    settings = prep.settings
    if prep.integrator.dt0 is None:  # see DERIVATIVE_DT0: no NaN from the automatic dt0
        settings = solve_settings(dataclasses.replace(prep.integrator, dt0=DERIVATIVE_DT0))
    jump_ts = None if isinstance(batched, SampledProfile) and any_tracer(batched.times) \
        else jump_times_between(batch_jump_times(batched, b), prep.t0, prep.t1)
    return as_batch_result(_run_batch(robot, batched, rest_lengths, prep.model, y0,
                                      prep.times, jump_ts, settings))


def _chunked_batch(robot, batched, b, rest_lengths, prep, y0, chunk, workers,
                   progress) -> BatchSimulationResult:
    """The concrete batch in compiled chunks of `chunk` members, `workers` at once."""
    jump_ts = jump_times_between(batch_jump_times(batched, b), prep.t0, prep.t1)
    enabled = (b * (prep.t1 - prep.t0) >= PROGRESS_THRESHOLD) if progress is None \
        else bool(progress)
    bar = Progress(b, "simulate", enabled)
    sharding = batch_sharding()

    def run(piece):
        if sharding is not None:
            piece = jax.tree_util.tree_map(
                lambda x: jax.device_put(x, sharding) if eqx.is_array(x) else x, piece)
        return _run_batch_jit(robot, piece, rest_lengths, prep.model, y0, prep.times,
                              jump_ts, prep.settings)

    pieces = [chunk_of(batched, k * chunk, chunk) for k in range(math.ceil(b / chunk))]
    parts = map_chunks(run, pieces, workers, lambda k: bar.update(min((k + 1) * chunk, b)))
    return as_batch_result(concatenate(parts, b))
