"""Time integration of Kane's equations (paper Section V) with diffrax: `simulate`.

`simulate` integrates M_wgt(q) q̈ = V_wgt(q, q̇, T(t)) (see `kane_state`) as a first-order
system in a radian-scaled state (`_state`) with an adaptive diffrax solver (`_solve`: the choice
of solver). What is integrated is a `ModelOptions`, how an `Integrator` (`_options`).

Cable tensions are any `TensionProfile` (constant, step, ramp, sampled, or a JAX-traceable
function of time); their known discontinuities are handed to the step-size controller as jump
times so the solver steps exactly onto them instead of rejecting steps to find them.

Energy bookkeeping integrates the powers of `KaneState` alongside the motion: cable (actuator)
work W_c = ∫ −Σ T_app ℓ̇ dt, friction loss ∫ −P_fric dt ≥ 0, damping loss ∫ −P_damp dt ≥ 0 and
external work ∫ P_ext dt, so that kinetic + elastic + gravitational energy − W_c − W_ext +
losses is constant along any exact solution (`Energies.balance`).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .._model import ModelOptions, Robot, observables
from ._diffrax_adapter import result_code
from ._options import Integrator
from ._results import Energies, IntegrationError, SimulationResult
from ._setup import (
    checked_profile,
    initial_traceable,
    initial_vector,
    jump_times_between,
    prepare,
)
from ._solve import SolveSettings, integrate
from ._state import energy_size, split_extras, unpack_state
from ._tendon import DisplacementDrive, tendon_state


def _observe(robot, ys, ts, drive, model: ModelOptions):
    """Coordinates, applied tensions, observables, energies and (driven by displacements) the
    `TendonState` at the output times; the samples the solver did not reach (not finite) are
    NaN."""
    reached = jnp.all(jnp.isfinite(ys), axis=-1)
    ys = jnp.where(reached[:, None], ys, ys[:1])  # evaluate on finite values only

    def one(t, y):
        q, qd, extra = unpack_state(robot, y)
        zeta, acc = split_extras(robot, model, extra)
        tendon = None
        if isinstance(drive, DisplacementDrive):
            tendon = tendon_state(robot, drive, model, t, q, qd, zeta)
            tensions = tendon.tensions
        else:
            tensions = jnp.maximum(drive(t), 0.0)
        obs = observables(robot, q, qd, tensions, model, friction_state=zeta)
        return q, qd, zeta, acc, tensions, obs, tendon

    out = jax.vmap(one)(ts, ys)

    def mask(a):
        if a.dtype == bool:
            return a & reached.reshape((-1,) + (1,) * (a.ndim - 1))
        return jnp.where(reached.reshape((-1,) + (1,) * (a.ndim - 1)), a, jnp.nan)

    q, qd, zeta, acc, applied, obs, tendon = jax.tree_util.tree_map(mask, out)
    energies = None
    if model.energy:
        ext = acc[:, 3] if energy_size(model) > 3 else jnp.zeros_like(acc[:, 0])
        friction_loss, stored = acc[:, 1], jnp.zeros_like(obs.kinetic)
        if tendon is not None:  # what the tendons took in and did not store (`_tendon`)
            stored = tendon.energy
            friction_loss = friction_loss - (stored - stored[0])
        energies = Energies(
            kinetic=obs.kinetic, elastic=obs.elastic, gravity=obs.gravity,
            cable_work=acc[:, 0], external_work=ext, friction_loss=friction_loss,
            damping_loss=acc[:, 2], presliding=obs.presliding_energy, tendon=stored,
        )
    return q, qd, zeta, applied, obs, energies, reached, tendon


@eqx.filter_jit
def run_simulation(robot, drive, model: ModelOptions, y0, ts, jump_ts,
                   settings: SolveSettings, progress: bool = False) -> SimulationResult:
    """One integration and its `SimulationResult` (compiled; also traceable under `vmap`);
    `drive` a `TensionProfile` or a `DisplacementDrive`."""
    sol = integrate(robot, drive, model, y0, ts, jump_ts, settings, progress)
    q, qd, zeta, applied, obs, energies, reached, tendon = _observe(robot, sol.ys, ts, drive,
                                                                    model)
    displaced = {} if tendon is None else dict(
        displacements=tendon.displacements, slack=tendon.slack, elongation=tendon.elongation)
    return SimulationResult(
        ts=ts, q=q, qd=qd, disk_positions=obs.positions, disk_rotations=obs.rotations,
        applied_tensions=applied, segment_tensions=obs.segment_tensions,
        friction_factor=obs.friction_factor, power_friction=obs.power_friction,
        power_damping=obs.power_damping, power_cable=obs.power_cable, friction_state=zeta,
        energies=energies,
        num_steps=sol.stats["num_steps"], num_accepted_steps=sol.stats["num_accepted_steps"],
        num_rejected_steps=sol.stats["num_rejected_steps"], status=result_code(sol.result),
        reached=reached, result=sol.result, **displaced,
    )


def raise_if_failed(entry: str, result: SimulationResult, throw: bool) -> SimulationResult:
    """`result`, or with `throw` an `IntegrationError` if the integration failed."""
    if throw and not result.success:
        raise IntegrationError(f"{entry}: integration failed ({result.message}) after "
                               f"{int(result.num_steps)} steps")
    return result


def simulate(
    robot: Robot,
    tensions,
    duration: float | None = None,
    *,
    ts=None,
    sample_rate: float = 1000.0,
    initial="equilibrium",
    initial_friction=None,
    model: ModelOptions | None = None,
    integrator: Integrator | None = None,
    progress: bool = False,
    throw: bool = False,
    **legacy,
) -> SimulationResult:
    """Simulate the robot's motion under applied cable tensions.

    **Arguments:**
    - `tensions`: a `TensionProfile`, a JAX-traceable `t -> (C,)` function, or constant (C,) N
      (see `as_profile`); finite and >= 0 (cables cannot push): checked at the output times
      before integrating (`ValueError` naming the time and the cable) unless traced.
    - `duration` (s) with `sample_rate` (Hz, default 1 kHz) or explicit output times `ts` (s);
      the integration runs from ts[0] to ts[-1].
    - `initial`: see `initial_state` (default: zero-tension static equilibrium, at rest).
    - `initial_friction`: the friction factors the contacts start with, for the "stiction"
      law only (see `initial_vector`: None = unstressed, "loading", "unloading", a number or
      an (N-1, C) array in [-1, 1]).
    - `model`: the equations (`ModelOptions`: friction law, damping, friction iterations,
      energy bookkeeping, load); default `ModelOptions()`.
    - `integrator`: the integration (`Integrator`: solver, tolerances or step-size controller,
      dt0, dtmax, max_steps, adjoint); default `Integrator()` (Tsit5, rtol 1e-6). For
      derivatives prefer `tip_trajectory_fn` (a small first step and a largest step that keep
      them finite and accurate).
    - `progress`: print progress to stderr; `throw`: raise `IntegrationError` if the solver
      fails (else read `result.status`).
    - `**legacy`: the fields of `ModelOptions` and `Integrator` as keywords (`friction=`,
      `rtol=`, `solver=`, ...), as before the options objects; not together with `model=` /
      `integrator=` for the same object.

    **Returns:** a `SimulationResult`.
    """
    prep = prepare("simulate", robot, duration, ts, sample_rate, model, integrator, legacy)
    profile = checked_profile(robot, tensions, prep.times, "tensions")
    q0, qd0 = initial_traceable(robot, initial)
    y0 = initial_vector(robot, q0, qd0, prep.model, profile(prep.t0), initial_friction)
    jump_ts = jump_times_between(profile.jump_times, prep.t0, prep.t1)
    result = run_simulation(robot, profile, prep.model, y0, prep.times, jump_ts, prep.settings,
                            bool(progress))
    return raise_if_failed("simulate", result, throw)
