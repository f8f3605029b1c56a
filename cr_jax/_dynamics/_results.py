"""What the integrations return: `SimulationResult` (one run), `BatchSimulationResult` (a
batch, every field with a leading batch axis), `Energies` (the energy bookkeeping) and
`IntegrationError` (raised by `simulate(..., throw=True)`)."""

from __future__ import annotations

from typing import Any

import diffrax
import equinox as eqx
import jax
import numpy as np

from .._status import CODES, StatusMixin, status_message

#: Where the step budget is set, appended to diffrax's advice to raise `max_steps`.
MAX_STEPS_HINT = " (`Integrator(max_steps=...)`; `cr-jax simulate --max-steps N`)"


class Energies(eqx.Module):
    """Energy bookkeeping at the output times, each (T,) J.

    `kinetic`, `elastic`, `gravity` (potential, −Σ m g·p), `cable_work` (work done on the robot by
    the actuators, ∫ −Σ T_app ℓ̇ dt; in a displacement run the motors' work on the cables,
    ∫ Σ Δ̇ (T + ½ c T²) dt, see `simulate`), `external_work`, `friction_loss` and
    `damping_loss` (energy dissipated so far, >= 0), `presliding` (the energy stored in the
    presliding states of the "stiction" friction law, 0 for the other laws), `tendon` (the
    elastic energy of the stretched tendons, Σ ½ c T² × unstretched length, in a displacement
    run; 0 in a tension run). `mechanical` = kinetic + elastic + gravity; `balance` =
    mechanical + presliding + tendon − cable_work − external_work + friction_loss +
    damping_loss is constant for an exact solution; `balance_error` is its drift from t0.
    """

    kinetic: jax.Array
    elastic: jax.Array
    gravity: jax.Array
    cable_work: jax.Array
    external_work: jax.Array
    friction_loss: jax.Array
    damping_loss: jax.Array
    presliding: jax.Array
    tendon: jax.Array = 0.0

    @property
    def mechanical(self):
        return self.kinetic + self.elastic + self.gravity

    @property
    def balance(self):
        return (self.mechanical + self.presliding + self.tendon - self.cable_work
                - self.external_work + self.friction_loss + self.damping_loss)

    @property
    def balance_error(self):
        b = self.balance
        return b - b[..., :1]


class SimulationResult(eqx.Module, StatusMixin):
    """A simulated trajectory at the output times.

    - `ts` (T,) s; `q`, `qd` (T, N, 3) (β, γ [1/m], ε [rad] and their rates per s).
    - `disk_positions` (T, N, 3) m, `disk_rotations` (T, N, 3, 3) (base frame, disks 1..N).
    - `applied_tensions` (T, C) N; `segment_tensions` (T, N, C) N.
    - `friction_factor` (T, N-1, C): the friction factor s in use (sat(ḋ_dsk/ḋ_sat) for the
      paper's law; -1 loading .. +1 unloading); `power_friction`, `power_damping`,
      `power_cable` (T,) W.
    - `friction_state` (T, N-1, C): the presliding states ζ of the "stiction" law (None for
      the other laws; the last row starts a continuation, `simulate(initial_friction=...)`).
    - `energies`: `Energies` (None if `energy=False`).
    - `num_steps`, `num_accepted_steps`, `num_rejected_steps`: solver statistics.
    - Driven by displacements (`Displacements`; None otherwise): `displacements`
      (T, C) m, the input Δ(t); `slack` (T, C) bool, cables slack at the sample;
      `elongation` (T, C) m, each cable's stretch. `applied_tensions` are then the base
      tensions the tendons carry.
    - `status`: the code of a `RESULTS` item (0 = success; `result` is the item); `reached`
      (T,) bool: outputs actually computed (a failed run fills the others with NaN). `message`
      describes the status (for a run that used up its step budget, where to raise it; for
      another failure, diffrax's own message, from `diffrax_result`).
    """

    ts: jax.Array
    q: jax.Array
    qd: jax.Array
    disk_positions: jax.Array
    disk_rotations: jax.Array
    applied_tensions: jax.Array
    segment_tensions: jax.Array
    friction_factor: jax.Array
    power_friction: jax.Array
    power_damping: jax.Array
    power_cable: jax.Array
    friction_state: jax.Array | None
    energies: Energies | None
    num_steps: jax.Array
    num_accepted_steps: jax.Array
    num_rejected_steps: jax.Array
    status: jax.Array
    reached: jax.Array
    diffrax_result: Any
    displacements: jax.Array | None = None
    slack: jax.Array | None = None
    elongation: jax.Array | None = None

    @property
    def message(self) -> str:
        code = int(np.asarray(self.status))
        message = status_message(code)
        if code == CODES["max_steps_reached"]:
            message += MAX_STEPS_HINT
        elif code == CODES["integration_failed"]:
            message += f" ({diffrax.RESULTS[self.diffrax_result]})"
        return message

    @property
    def tip_position(self) -> jax.Array:
        """(T, 3) m."""
        return self.disk_positions[..., -1, :]

    @property
    def stats(self) -> dict[str, int]:
        return {
            "num_steps": int(self.num_steps),
            "num_accepted_steps": int(self.num_accepted_steps),
            "num_rejected_steps": int(self.num_rejected_steps),
        }


class IntegrationError(RuntimeError):
    """Raised by `simulate(..., throw=True)` when the integration does not reach the end."""

class BatchSimulationResult(SimulationResult):
    """`SimulationResult` of a batch of B profiles: every field has a leading batch axis
    ((B, T, ...) trajectories, (B,) `status`, `num_steps`, ...). `success` is (B,) bool,
    `messages` one string per profile, `member(k)` the k-th `SimulationResult`."""

    def __len__(self) -> int:
        return int(np.shape(self.status)[0])

    @property
    def success(self):  # (B,) bool
        return np.asarray(self.status) == 0

    @property
    def all_success(self) -> bool:
        return bool(np.all(self.success))

    @property
    def message(self) -> str:
        bad = int(np.sum(~self.success))
        return "successful" if bad == 0 else f"{bad} of {len(self)} profiles failed"

    @property
    def messages(self) -> list[str]:
        return [self.member(k).message for k in range(len(self))]

    @property
    def stats(self) -> dict[str, np.ndarray]:
        return {name: np.asarray(getattr(self, name)) for name in
                ("num_steps", "num_accepted_steps", "num_rejected_steps")}

    def member(self, k: int) -> SimulationResult:
        """The result of profile `k` as a plain `SimulationResult`."""
        leaves, treedef = jax.tree_util.tree_flatten(self)
        one = jax.tree_util.tree_unflatten(treedef, [x[k] for x in leaves])
        fields = {f: getattr(one, f) for f in SimulationResult.__dataclass_fields__}
        out = object.__new__(SimulationResult)
        for name, value in fields.items():
            object.__setattr__(out, name, value)
        return out

    def tip_displacement(self) -> np.ndarray:
        """(B, T) m: distance of the tip from its position at the first output time."""
        tip = np.asarray(self.tip_position)
        return np.linalg.norm(tip - tip[:, :1], axis=-1)


def as_batch_result(res: SimulationResult) -> BatchSimulationResult:
    """The batched fields of `res` (a `vmap` of one run) as a `BatchSimulationResult`."""
    out = object.__new__(BatchSimulationResult)
    for name in SimulationResult.__dataclass_fields__:
        object.__setattr__(out, name, getattr(res, name))
    return out

