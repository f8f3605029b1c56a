"""One integration of Kane's equations and its `SimulationResult`: `run_simulation` (compiled,
also traceable under `vmap`), with the observables and the energy bookkeeping at the output
times (`_observe`). The energy bookkeeping integrates the powers of `KaneState` alongside the
motion: cable (actuator) work W_c = ∫ −Σ T_app ℓ̇ dt, friction loss ∫ −P_fric dt ≥ 0, damping
loss ∫ −P_damp dt ≥ 0 and external work ∫ P_ext dt, so that kinetic + elastic + gravitational
energy − W_c − W_ext + losses is constant along any exact solution (`Energies.balance`)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .._model import ModelOptions, observables
from ._diffrax_adapter import result_code
from ._results import Energies, SimulationResult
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
        reached=reached, diffrax_result=sol.result, **displaced,
    )
