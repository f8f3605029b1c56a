"""Dynamics over batches of input profiles: `simulate_batch` (tensions) and
`simulate_batch_displacement` (base displacements, as `simulate_displacement`).

One `simulate` per profile of a batch, run by `vmap` over the traced inputs of the integration
in chunks of `chunk_size` profiles (every chunk has the same shape, the last one is padded by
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

from .._batching import Progress, batch_sharding, concatenate, default_workers, map_chunks
from .._model import ModelOptions, Robot
from .._validation import any_tracer, check_positive_int
from ._options import DERIVATIVE_DT0, Integrator
from ._profile_batch import (
    as_profile_batch,
    batch_jump_times,
    batch_values,
    check_batch_values,
    chunk_of,
)
from ._profiles import DISPLACEMENT, SampledProfile
from ._results import BatchSimulationResult, as_batch_result
from ._setup import initial_traceable, initial_vector, jump_times_between, prepare
from ._simulate import run_simulation
from ._simulate_displacement import (
    check_below_rest,
    check_extensible,
    start_state,
    tendon_rest_lengths,
)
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


def simulate_batch(
    robot: Robot,
    profiles,
    duration: float | None = None,
    *,
    ts=None,
    sample_rate: float = 1000.0,
    initial="equilibrium",
    model: ModelOptions | None = None,
    integrator: Integrator | None = None,
    chunk_size: int = DEFAULT_CHUNK,
    workers: int | None = None,
    progress: bool | None = None,
    **legacy,
) -> BatchSimulationResult:
    """Simulate the robot once per tension profile of a batch (same options for all).

    **Arguments:**
    - `profiles`: a (B, C) array of constant tensions N (applied from t = 0), a list of B
      profiles of one type and the same static fields, or a batched profile (every array leaf
      with a leading axis B; see `stack_profiles`).
    - `duration`, `ts`, `sample_rate`, `initial`, `model`, `integrator`, `**legacy`: as in
      `simulate`, shared by the batch (`max_steps` is per profile).
    - `chunk_size`: profiles per `vmap` call (memory ~ chunk_size x outputs; one compilation
      for any B). With several local devices (GPUs, or `XLA_FLAGS=
      --xla_force_host_platform_device_count=K` on CPU) each chunk is split evenly across
      them (`jax.sharding`, a 1-D mesh over the batch; `chunk_size` is rounded up to a
      multiple of the device count).
    - `workers`: chunks run at once on a single CPU device, one per core (default: the cores
      this process may use; 1 on GPUs and with several devices). A batch smaller than
      `workers * chunk_size` is cut into `workers` equal chunks. The results do not depend
      on it: every member's arithmetic is its own.
    - `progress`: progress bar on stderr (default: for >= 20 simulated seconds).

    Under `jax.jit`/`vmap`/`grad` (traced profiles, robot or load) the whole batch is one
    `vmap` without chunks or value checks (`dt0` then defaults to `DERIVATIVE_DT0`); read
    `status`. For derivatives `tip_trajectory_fn` (with its largest step) is the safer tool.

    **Returns:** a `BatchSimulationResult` (numpy-backed when called eagerly); a failed
    integration is reported per profile in `status` (its unreached samples are NaN).
    """
    prep = prepare("simulate_batch", robot, duration, ts, sample_rate, model, integrator, legacy)
    batched, b = as_profile_batch(robot, profiles)
    traced = any_tracer(batched, robot, prep.model, initial)
    if not traced:  # all checks before the (compiled) initial equilibrium
        check_batch_values(batched, prep.times)
        chunk, workers = _chunking(b, chunk_size, workers)
    q0, qd0 = initial_traceable(robot, initial)
    y0 = initial_vector(robot, q0, qd0, prep.model)
    if traced:
        return _traced_batch(robot, batched, b, None, prep, y0)
    return _chunked_batch("simulate_batch", robot, batched, b, None, prep, y0, chunk, workers,
                          progress)


def simulate_batch_displacement(
    robot: Robot,
    profiles,
    duration: float | None = None,
    *,
    ts=None,
    sample_rate: float = 1000.0,
    initial="equilibrium",
    pretension=None,
    model: ModelOptions | None = None,
    integrator: Integrator | None = None,
    chunk_size: int = DEFAULT_CHUNK,
    workers: int | None = None,
    progress: bool | None = None,
) -> BatchSimulationResult:
    """`simulate_displacement` once per displacement profile of a batch (motors; same robot,
    pre-tension and options for all), in chunks as `simulate_batch`.

    **Arguments:**
    - `profiles`: a (B, C) array of constant base displacements m (applied from t = 0), a list
      of B displacement profiles of one type and the same static fields (`StepDisplacement`,
      `RampDisplacement`, ...), or a batched one (every array leaf with a leading axis B;
      `stack_profiles`). Finite; no cable pulled in by its whole rest length (checked at the
      output times).
    - `initial`, `pretension`: as in `simulate_displacement` (a `DisplacementSolution`, q or
      (q, q̇) as well), shared by the batch.
    - `duration`, `ts`, `sample_rate`, `model`, `integrator`, `chunk_size`, `workers`,
      `progress`: as in `simulate_batch`.

    The robot's cables must be extensible (`Robot(tendon_stiffness=...)`), as for
    `simulate_displacement`. Under `jax.jit`/`vmap`/`grad` the whole batch is one `vmap` (as in
    `simulate_batch`).

    **Returns:** a `BatchSimulationResult` whose members are those of `simulate_displacement`
    (`applied_tensions` are the tendons' base tensions, with `displacements`, `slack` and
    `elongation`).
    """
    entry = "simulate_batch_displacement"
    prep = prepare(entry, robot, duration, ts, sample_rate, model, integrator, {})
    check_extensible(robot, entry)
    batched, b = as_profile_batch(robot, profiles, DISPLACEMENT)
    rest = tendon_rest_lengths(robot, pretension)
    traced = any_tracer(batched, robot, prep.model, initial, rest)
    if not traced:
        check_batch_values(batched, prep.times, DISPLACEMENT)
        check_below_rest(batch_values(batched, prep.times), prep.times, rest, "profiles")
        chunk, workers = _chunking(b, chunk_size, workers)
    q0, qd0, _ = start_state(robot, initial, pretension)
    y0 = initial_vector(robot, q0, qd0, prep.model)
    if traced:
        return _traced_batch(robot, batched, b, rest, prep, y0)
    return _chunked_batch(entry, robot, batched, b, rest, prep, y0, chunk, workers, progress)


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


def _chunked_batch(entry, robot, batched, b, rest_lengths, prep, y0, chunk, workers,
                   progress) -> BatchSimulationResult:
    """The concrete batch in compiled chunks of `chunk` members, `workers` at once."""
    jump_ts = jump_times_between(batch_jump_times(batched, b), prep.t0, prep.t1)
    enabled = (b * (prep.t1 - prep.t0) >= PROGRESS_THRESHOLD) if progress is None \
        else bool(progress)
    bar = Progress(b, entry, enabled)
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
