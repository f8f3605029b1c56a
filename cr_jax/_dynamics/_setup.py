"""The preparation shared by `simulate` and `tip_trajectory_fn`: the checks of the robot, the
options and the output times in one place (`prepare`), the
tension profile checked at the output times (`checked_profile`), the initial state
(`initial_state`, `initial_traceable`, `initial_vector`) and the jump times handed to the
step-size controller (`jump_times_between`)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._model import ModelOptions, Robot, check_robot, friction_sign, friction_state_from_factor
from .._statics import StaticsSolution, solve_statics
from .._validation import any_tracer, check_configuration
from ._options import Integrator
from ._profile_batch import check_profile_values
from ._profiles import TENSION, InputKind, InputProfile, as_input_profile
from ._solve import SolveSettings, solve_settings
from ._state import energy_size, pack_state

PAPER_STRAIGHT_BETA = -0.001  # 1/m, the paper's zero-actuation start (Section V-A)


def initial_state(robot: Robot, initial="equilibrium") -> tuple[jax.Array, jax.Array]:
    """Initial (q, q̇), each (N, 3).

    `initial`: "equilibrium" (the zero-tension static equilibrium under gravity, at rest — the
    paper's start for the actuated cases), "straight" (the paper's zero-actuation release:
    β = −0.001 1/m, γ = ε = 0, at rest), a `StaticsSolution`, q (N, 3) at rest, or (q, q̇).
    """
    n = robot.n_disks
    if isinstance(initial, str):
        if initial == "equilibrium":
            sol = solve_statics(robot, jnp.zeros(robot.n_cables), friction_bound="none")
            return sol.q, jnp.zeros((n, 3))
        if initial == "straight":
            q = jnp.zeros((n, 3)).at[:, 0].set(PAPER_STRAIGHT_BETA)
            return q, jnp.zeros((n, 3))
        raise ValueError(f"initial must be 'equilibrium', 'straight', a StaticsSolution, q or "
                         f"(q, qd); got {initial!r}")
    if isinstance(initial, StaticsSolution):
        return initial.q, jnp.zeros((n, 3))
    if isinstance(initial, (tuple, list)) and len(initial) == 2:
        q, qd = initial
    else:
        q, qd = initial, np.zeros((n, 3))
    return check_configuration(robot, q, "initial q"), check_configuration(robot, qd, "initial qd")


def initial_traceable(robot: Robot, initial) -> tuple[jax.Array, jax.Array]:
    """(q0, q̇0) like `initial_state`, also when the robot (or `initial`) is traced: the
    "equilibrium" start is then solved inside the trace (differentiable)."""
    if isinstance(initial, str) and initial == "equilibrium" and any_tracer(robot):
        sol = solve_statics(robot, jnp.zeros(robot.n_cables), friction_bound="none",
                            throw=False)
        return sol.q, jnp.zeros((robot.n_disks, 3))
    if not isinstance(initial, str) and any_tracer(initial):
        if isinstance(initial, (tuple, list)) and len(initial) == 2:
            return tuple(jnp.asarray(x, jnp.float64) for x in initial)
        return jnp.asarray(initial, jnp.float64), jnp.zeros((robot.n_disks, 3))
    return initial_state(robot, initial)


def initial_vector(robot: Robot, q0, qd0, model: ModelOptions, tensions0=None,
                   initial_friction=None) -> jax.Array:
    """The scaled initial state y0, with zero energy accumulators.

    With a presliding law ("stiction", or a user's `AbstractPresliding`), y0 holds the
    presliding states ζ0 that give the friction factors `initial_friction` at (q0, applied
    tensions `tensions0` (C,) N): None or "none" —
    unstressed contacts (s = 0); "loading" (-1) / "unloading" (+1), the statics' bounds; a
    number or an (N-1, C) array in [-1, 1] (e.g. `SimulationResult.friction_factor[-1]` to
    continue a run). Other laws take no `initial_friction` (a `ValueError`)."""
    parts = [jnp.zeros(energy_size(model))]
    if model.friction.state_size:
        parts.insert(0, initial_friction_state(robot, q0, tensions0, initial_friction).ravel())
    elif initial_friction is not None:
        raise ValueError(f"initial_friction is the start of a presliding friction law "
                         f"('stiction'); the friction law here is {model.friction!r}")
    return pack_state(robot, q0, qd0, jnp.concatenate(parts))


def initial_friction_state(robot: Robot, q0, tensions0, initial_friction) -> jax.Array:
    """ζ0 (N-1, C) of `initial_vector`."""
    s = friction_sign(robot, "none" if initial_friction is None else initial_friction)
    if tensions0 is None:
        tensions0 = jnp.zeros(robot.n_cables)
    applied = jnp.maximum(jnp.asarray(tensions0, jnp.float64), 0.0)
    return friction_state_from_factor(robot, s, q0, applied)


def checked_profile(robot: Robot, values, times: jax.Array, name: str,
                    kind: InputKind = TENSION) -> InputProfile:
    """The profile of `kind` meant by `values` (`as_input_profile`; tensions by default), its
    values checked to be finite (tensions also >= 0) at the output times `times` (s) when it
    is concrete (`check_profile_values`; `name`: the argument)."""
    profile = as_input_profile(robot, values, kind)
    if not any_tracer(profile):
        check_profile_values(profile, times, name)
    return profile


def output_times(times, sample_rate: float = 1000.0) -> jax.Array:
    """Output times (s): `times` itself if it is an array of them (increasing, >= 2 points),
    else 0..`times` (a duration, s) sampled at `sample_rate` Hz.

    Computed on the host (numpy), so they are concrete also under `jit` and the same for every
    entry point (`jnp.linspace` under `jax.ensure_compile_time_eval` differs in the last bit).
    """
    if times is None:
        raise ValueError("times: give a duration (s) or the output times (s)")
    if np.ndim(times) > 0:
        t = np.asarray(times, dtype=np.float64)
        if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ValueError("times: output times must be a finite, strictly increasing 1-D "
                             "array of >= 2 times")
        return jnp.asarray(t)
    duration = float(times)
    if not np.isfinite(duration) or duration <= 0:
        raise ValueError(f"times: a duration must be a positive number of seconds, got "
                         f"{duration}")
    if not sample_rate > 0:
        raise ValueError(f"sample_rate must be > 0 Hz, got {sample_rate}")
    n = max(2, int(round(duration * sample_rate)) + 1)
    return jnp.asarray(np.linspace(0.0, duration, n))


def jump_times_between(jumps, t0: float, t1: float) -> jax.Array | None:
    """The jump times (s) strictly inside (t0, t1), sorted, as an array (None if there are
    none): the step-size controller steps onto them."""
    inside = sorted({t for t in jumps if t0 < t < t1})
    return jnp.asarray(inside) if inside else None


class Prepared(NamedTuple):
    """What `prepare` checked and resolved."""

    times: jax.Array  # (T,) s, concrete
    t0: float
    t1: float
    model: ModelOptions
    integrator: Integrator
    settings: SolveSettings


def _options(entry: str, name: str, cls, given, default):
    if given is None:
        return default
    if not isinstance(given, cls):
        raise ValueError(f"{entry}: {name} must be a cr_jax.{cls.__name__}, got "
                         f"{type(given).__name__}")
    return given


def prepare(entry: str, robot, times, sample_rate, model, integrator, *,
            default_integrator: Integrator = Integrator()) -> Prepared:
    """The checks and options every entry point (`entry`: its name, for messages) starts
    with: the robot, the options (`model` default `ModelOptions()`, `integrator` default
    `default_integrator`) and the output times (concrete also under `jit`)."""
    if not isinstance(robot, Robot):
        raise ValueError(f"{entry}: robot must be a cr_jax.Robot")
    check_robot(robot)  # a Robot edited with eqx.tree_at skipped Robot.__init__'s checks
    model = _options(entry, "model", ModelOptions, model, ModelOptions())
    integrator = _options(entry, "integrator", Integrator, integrator, default_integrator)
    with jax.ensure_compile_time_eval():  # concrete also under jit
        times = output_times(times, sample_rate)
        t0, t1 = float(times[0]), float(times[-1])
    return Prepared(times, t0, t1, model, integrator, solve_settings(integrator))
