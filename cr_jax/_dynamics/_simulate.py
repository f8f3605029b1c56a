"""`simulate`: time integration of Kane's equations (paper Section V) with diffrax, the one entry
point of the dynamics for either input kind and for single runs or batches.

It integrates M_wgt(q) q̈ = V_wgt(q, q̇, T(t)) (see `kane_state`) as a first-order system in a
radian-scaled state (`_state`) with a diffrax solver (`_solve`). What is integrated is a
`ModelOptions`, how an `Integrator` (`_options`). The inputs are typed (`Tensions`,
`Displacements`, or a profile, which carries its kind); under displacements each tendon is a
massless spring in series with the robot and the base tensions follow from its stretch at every
evaluation of the vector field (`_tendon`). Known discontinuities of the input are handed to the
step-size controller as jump times, so the solver steps onto them instead of rejecting steps to
find them. A batch of inputs (a (B, C) array, a list of profiles, a batched profile) runs in
compiled chunks (`_batch`); one input runs once (`_single`).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .._batching import as_batching
from .._inputs import Displacements, Tensions, as_inputs
from .._model import ModelOptions, Robot
from ._batch import simulate_many
from ._options import Integrator
from ._profile_batch import is_batched_profile
from ._profiles import DISPLACEMENT, TENSION, DisplacementProfile, InputProfile
from ._results import BatchSimulationResult, IntegrationError, SimulationResult
from ._setup import prepare
from ._single import simulate_single


def input_kind(inputs):
    """(kind, values, pretension) of `simulate`'s `inputs`: a profile or a list of profiles
    carries its kind; anything else untyped means tensions."""
    if not isinstance(inputs, (Tensions, Displacements)):
        first = inputs[0] if isinstance(inputs, (list, tuple)) and inputs else inputs
        if isinstance(first, DisplacementProfile):
            inputs = Displacements(inputs)
    inputs = as_inputs(inputs, "simulate")
    if isinstance(inputs, Displacements):
        return DISPLACEMENT, inputs.values, inputs.pretension
    return TENSION, inputs.values, None


def is_batch(values) -> bool:
    """A batch of inputs: a list of profiles, a batched profile or a (B, C) array."""
    if isinstance(values, (list, tuple)):  # (an empty list: an empty batch, an error)
        return (not values or any(isinstance(v, InputProfile) for v in values)
                or np.ndim(values) == 2)
    if isinstance(values, InputProfile):
        return is_batched_profile(values)
    if callable(values):
        return False
    return jnp.ndim(values) == 2


def raise_if_failed(result, throw: bool):
    """`result` (one run or a batch), or with `throw` an `IntegrationError` if an integration
    failed."""
    if not throw:
        return result
    if isinstance(result, BatchSimulationResult):
        if not result.all_success:
            raise IntegrationError(f"simulate: {result.message} (first: {result.messages[0]}); "
                                   "read `status` with throw=False")
    elif not result.success:
        raise IntegrationError(f"simulate: integration failed ({result.message}) after "
                               f"{int(result.num_steps)} steps")
    return result


def simulate(
    robot: Robot,
    inputs,
    times,
    *,
    sample_rate: float = 1000.0,
    initial="equilibrium",
    initial_friction=None,
    model: ModelOptions | None = None,
    integrator: Integrator | None = None,
    batching=None,
    throw: bool = True,
) -> SimulationResult | BatchSimulationResult:
    """Simulate the robot's motion under its cable inputs: one run, or one per member of a
    batch.

    **Arguments:**
    - `inputs`: `Tensions` (N, >= 0: cables cannot push) or `Displacements` (m, positive =
      pulled in by the motor, with the `pretension` N that sets the tendons' rest lengths;
      the robot's cables must be extensible, `Robot(tendon_stiffness=...)`), holding a
      profile (`StepTension`, `RampDisplacement`, ... or a JAX-traceable `t -> (C,)` function)
      or constant values (C,); a bare profile carries its kind, a bare array means tensions.
      A batch: a (B, C) array of constants (applied from t = 0), a list of B profiles of one
      type and the same static fields, or a batched profile (every array leaf with a leading
      axis B; `stack_profiles`). Checked at the output times before integrating (a
      `ValueError` naming the time and the cable) unless traced.
    - `times`: the duration (s), sampled from 0 at `sample_rate` (Hz, default 1 kHz), or the
      output times (T,) s themselves; the integration runs from the first to the last.
    - `initial`: see `initial_state` (default: the zero-input static equilibrium, at rest;
      under displacements the frictionless displacement equilibrium with the pre-tension).
    - `initial_friction`: the friction factors the contacts start with, for the "stiction"
      law and single runs only (see `initial_vector`: None = unstressed, "loading",
      "unloading", a number or an (N-1, C) array in [-1, 1]).
    - `model`: the equations (`ModelOptions`: friction law, damping, friction iterations,
      energy bookkeeping, load); default `ModelOptions()`.
    - `integrator`: the integration (`Integrator`: solver, tolerances or step-size controller,
      dt0, dtmax, max_steps, adjoint); default `Integrator()`. For derivatives prefer
      `tip_trajectory_fn` (a small first step and a largest step that keep them finite and
      accurate).
    - `batching`: a `Batching` (chunk size, default 32 runs; workers; progress bar, by
      default for batches of >= 20 simulated seconds). Under `jax.jit`/`vmap`/`grad` a batch
      is one `vmap` without chunks or value checks.
    - `throw`: raise `IntegrationError` if an integration failed (the default, as in the
      statics); False returns the result to read `status` from (a failed run's unreached
      samples are NaN).

    **Returns:** a `SimulationResult`, or for a batch a `BatchSimulationResult` (its fields
    with a leading batch axis). Under displacements `applied_tensions` are the tendons' base
    tensions, with `displacements`, `slack` and `elongation` (T, C); in `energies`, `tendon`
    is the tendons' elastic energy and `cable_work` the motors' work ∫ Σ Δ̇ (T + ½ c T²) dt,
    so that the balance closes (a jump of Δ inside the run is an instantaneous motor stroke
    whose work is not integrated: use a ramp for the books).
    """
    kind, values, pretension = input_kind(inputs)
    batching = as_batching(batching)
    prep = prepare("simulate", robot, times, sample_rate, model, integrator)
    if is_batch(values):
        if initial_friction is not None:
            raise ValueError("simulate: initial_friction is for single runs (the batch starts "
                             "from unstressed contacts)")
        result = simulate_many(robot, kind, values, pretension, prep, initial, batching)
    else:
        result = simulate_single(robot, kind, values, pretension, prep, initial,
                                 initial_friction, bool(batching.progress))
    return raise_if_failed(result, throw)
