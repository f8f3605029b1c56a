"""Dynamics over batches of tension profiles, and derivatives through the dynamics.

- `simulate_batch(robot, profiles, duration, ...)`: one `simulate` per profile of a batch, run
  by `vmap` over the traced inputs of the integration in chunks of `chunk_size` profiles (every
  chunk has the same shape, the last one is padded by repeating its last profile, so one
  compilation serves any batch size and memory stays bounded by the chunk). `profiles` is a
  (B, C) array of constant tensions (a step at t = 0 from the initial state), a list of
  profiles of one type (same static fields: step time, ramp start and duration), or one
  profile whose array leaves all carry a leading batch axis B (see `stack_profiles`). The
  result is a `BatchSimulationResult`: the fields of `SimulationResult` with a leading batch
  axis, with per-profile `status`, step counts and `success`.

  Under `vmap` every profile of a chunk advances with its own adaptive step, but the chunk runs
  until its slowest member is done (the others idle on masked steps), so group profiles of
  similar difficulty. Jump times of the profiles (step times, sample times) are merged over the
  batch and every member steps onto all of them.

- `tip_trajectory_fn(robot, profile, duration, wrt=...)` -> `(fn, params)`: a pure function
  `fn(params) -> (T, 3)` of the disk (default tip) positions at the output times, of a dict of
  profile fields (e.g. "values" of a `StepTension`, the samples of a `SampledTension`) and Robot
  leaves (e.g. "youngs_modulus"), and the current `params`. It works under `jax.jit`,
  `jax.grad`, `jax.jacrev`, `jax.jacfwd`, `jax.vmap` and their compositions. Derivatives pass
  through diffrax: reverse mode (grad/jacrev/vjp) with the default
  `RecursiveCheckpointAdjoint`, forward mode (jacfwd/jvp) with `adjoint=diffrax.ForwardMode()`.
  They are the derivatives of the discretised solution at its step sequence (diffrax holds the
  step sizes fixed), equal to those of the exact solution to the order of the tolerances as
  long as the steps also resolve the derivative equations: the controller only watches the
  state, so from a state at rest it would take steps far too long for them, hence the default
  largest step `DERIVATIVE_DTMAX` = 0.1 ms (and a small first step `DERIVATIVE_DT0` against NaN
  from the automatic first step). With the "equilibrium" start the derivative of the initial
  equilibrium (implicit, through `solve_statics`) is included when Robot leaves are varied.

  Recipe, gradient of the tip x at t = T with respect to the step amplitudes and E:

      fn, p = tip_trajectory_fn(robot, StepTension([5., 0, 0]), 0.05,
                                wrt=("values", "youngs_modulus"), friction="smooth")
      g = jax.jit(jax.grad(lambda p: fn(p)[-1, 0]))(p)  # {"values": (3,), "youngs_modulus": (N,)}

  The default friction law "sat" clips the sliding rate (a kink): derivatives exist almost
  everywhere but jump where a contact enters or leaves saturation; "smooth" (C¹) or
  frictionless models give smooth derivatives.
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._simulate import (
    _N_ENERGY,
    DEFAULT_SOLVER,
    ConstantTension,
    ModelOptions,
    SampledTension,
    SimulationResult,
    TensionProfile,
    _friction_law,
    _pack,
    _simulate_core,
    _unpack,
    _vector_field,
    initial_state,
    make_solver,
    output_times,
)
from .._batching import Progress
from .._model import ExternalLoad, Robot, forward_kinematics
from .._statics import solve_statics
from .._validation import any_tracer, check_positive_int, check_tension_batch

DEFAULT_CHUNK = 32
#: First step (s) of `tip_trajectory_fn`. diffrax's automatic first step tries ~10 ms, whose
#: rejected Tsit5 stages reach states of ~1e20 rad where the vector field is NaN: harmless for
#: the solution (the step is rejected), but reverse mode multiplies the zero cotangent of the
#: rejected step by those NaN partials (0 * NaN). A small first step (the controller grows it
#: by up to 10x per step) avoids that.
DERIVATIVE_DT0 = 1e-5
# Above this many simulated seconds (profiles x duration), or when asked, a progress bar.
PROGRESS_THRESHOLD = 20.0
#: Fields of the built-in profiles that hold tensions (N): checked to be >= 0.
_TENSION_FIELDS = ("values", "before", "initial")


# ------------------------------------------------------------------------------------------
# Batched results
# ------------------------------------------------------------------------------------------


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


def _as_batch_result(res: SimulationResult) -> BatchSimulationResult:
    out = object.__new__(BatchSimulationResult)
    for name in SimulationResult.__dataclass_fields__:
        object.__setattr__(out, name, getattr(res, name))
    return out


# ------------------------------------------------------------------------------------------
# Batches of profiles
# ------------------------------------------------------------------------------------------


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


def _check_batch_values(batched: TensionProfile, times: jax.Array) -> None:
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


def _jump_times(batched: TensionProfile, b: int, t0: float, t1: float):
    """Union of the members' jump times strictly inside (t0, t1), or None."""
    if isinstance(batched, SampledTension):
        times = np.unique(np.asarray(batched.times).reshape(-1))
        jumps = [float(t) for t in times]
    else:
        jumps = set()
        for k in range(b):
            jumps.update(member_profile(batched, k).jump_times)
            if k == 0 and not _arrays_vary_jumps(batched):
                break
    jumps = sorted({t for t in jumps if t0 < t < t1})
    return jnp.asarray(jumps) if jumps else None


def _arrays_vary_jumps(batched) -> bool:
    # Built-in profiles other than SampledTension keep their jump times in static fields
    # (shared by the batch); a custom profile may compute them from its leaves.
    from ._simulate import ConstantTension as _C, RampTension, StepTension

    return not isinstance(batched, (_C, StepTension, RampTension))


# ------------------------------------------------------------------------------------------
# Shared preparation of the integration (what `simulate` does before `_simulate_core`)
# ------------------------------------------------------------------------------------------


class _Setup(eqx.Module):
    options: ModelOptions
    solver: diffrax.AbstractSolver
    adjoint: diffrax.AbstractAdjoint
    max_steps: int = eqx.field(static=True)
    rtol: jax.Array
    atol: jax.Array
    dt0: jax.Array | None
    pid: jax.Array
    n_energy: int = eqx.field(static=True)


def _setup(*, friction, damping, friction_iterations, load, solver, jacobian, rtol, atol, dt0,
           max_steps, pid, energy, adjoint) -> _Setup:
    if not (isinstance(rtol, (int, float)) and 0 < rtol < 1):
        raise ValueError(f"rtol must be a number in (0, 1), got {rtol!r}")
    atol = 1e-3 * rtol if atol is None else atol
    if not (isinstance(atol, (int, float)) and atol > 0):
        raise ValueError(f"atol must be a positive number, got {atol!r}")
    if friction_iterations is not None and int(friction_iterations) < 1:
        raise ValueError(f"friction_iterations must be >= 1 or None, got {friction_iterations}")
    if not (isinstance(max_steps, (int, np.integer)) and not isinstance(max_steps, bool)
            and max_steps > 0):
        raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
    if load is not None and not isinstance(load, ExternalLoad):
        raise ValueError("load must be a cr_jax.ExternalLoad or None")
    solver_obj = make_solver(solver, jacobian)
    adjoint = diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint
    if not isinstance(adjoint, diffrax.AbstractAdjoint):
        raise ValueError(f"adjoint must be a diffrax adjoint (e.g. diffrax.ForwardMode()), got "
                         f"{adjoint!r}")
    if pid is None:
        implicit = isinstance(solver_obj, diffrax.AbstractImplicitSolver)
        pid = (0.3, 0.4, 0.0) if implicit else (0.0, 1.0, 0.0)
    options = ModelOptions(
        friction=_friction_law(friction), damping=bool(damping),
        friction_iterations=None if friction_iterations is None else int(friction_iterations),
        energy=bool(energy),
    )
    n_energy = (_N_ENERGY + (load is not None)) if energy else 0
    return _Setup(options=options, solver=solver_obj, adjoint=adjoint, max_steps=int(max_steps),
                  rtol=jnp.asarray(rtol, jnp.float64), atol=jnp.asarray(atol, jnp.float64),
                  dt0=None if dt0 is None else jnp.asarray(dt0, jnp.float64),
                  pid=jnp.asarray(pid, jnp.float64), n_energy=n_energy)


def _initial_traceable(robot: Robot, initial):
    """(q0, q̇0) like `initial_state`, also when the robot (or `initial`) is traced: the
    "equilibrium" start is then solved inside the trace (differentiable)."""
    if isinstance(initial, str) and initial == "equilibrium" and any_tracer(robot):
        sol = solve_statics(robot, jnp.zeros(robot.n_cables), friction="none", throw=False)
        return sol.q, jnp.zeros((robot.n_disks, 3))
    if not isinstance(initial, str) and any_tracer(initial):
        if isinstance(initial, (tuple, list)) and len(initial) == 2:
            return tuple(jnp.asarray(x, jnp.float64) for x in initial)
        return jnp.asarray(initial, jnp.float64), jnp.zeros((robot.n_disks, 3))
    return initial_state(robot, initial)


def _run(robot, profile, load, y0, times, jump_ts, setup: _Setup):
    return _simulate_core(robot, profile, load, y0, times, jump_ts, setup.options, setup.solver,
                          setup.rtol, setup.atol, setup.dt0, setup.max_steps, setup.pid, False,
                          setup.adjoint)


def _run_batch(robot, profiles, load, y0, times, jump_ts, setup):
    return jax.vmap(lambda p: _run(robot, p, load, y0, times, jump_ts, setup))(profiles)


_run_batch_jit = eqx.filter_jit(_run_batch)


# ------------------------------------------------------------------------------------------
# simulate_batch
# ------------------------------------------------------------------------------------------


def _pad(batched, start: int, size: int, n: int):
    def piece(x):
        if not eqx.is_array(x):
            return x
        p = x[start:start + size]
        if p.shape[0] < size:
            p = jnp.concatenate([p, jnp.repeat(p[-1:], size - p.shape[0], axis=0)])
        return p

    return jax.tree_util.tree_map(piece, batched)


def simulate_batch(
    robot: Robot,
    profiles,
    duration: float | None = None,
    *,
    ts=None,
    sample_rate: float = 1000.0,
    initial="equilibrium",
    friction: bool | str = True,
    damping: bool = True,
    friction_iterations: int | None = None,
    load: ExternalLoad | None = None,
    solver=DEFAULT_SOLVER,
    jacobian: str = "approximate",
    rtol: float = 1e-6,
    atol: float | None = None,
    dt0: float | None = None,
    max_steps: int = 200_000,
    pid: tuple[float, float, float] | None = None,
    energy: bool = True,
    adjoint: diffrax.AbstractAdjoint | None = None,
    chunk_size: int = DEFAULT_CHUNK,
    progress: bool | None = None,
) -> BatchSimulationResult:
    """Simulate the robot once per tension profile of a batch (same options for all).

    **Arguments:**
    - `profiles`: a (B, C) array of constant tensions N (applied from t = 0), a list of B
      profiles of one type and the same static fields, or a batched profile (every array leaf
      with a leading axis B; see `stack_profiles`).
    - `duration`, `ts`, `sample_rate`, `initial`, `friction`, `damping`, `friction_iterations`,
      `load`, `solver`, `jacobian`, `rtol`, `atol`, `dt0`, `max_steps`, `pid`, `energy`,
      `adjoint`: as in `simulate`, shared by the batch (`max_steps` is per profile).
    - `chunk_size`: profiles per `vmap` call (memory ~ chunk_size x outputs; one compilation
      for any B). `progress`: progress bar on stderr (default: for >= 20 simulated seconds).

    Under `jax.jit`/`vmap`/`grad` (traced profiles, robot or load) the whole batch is one
    `vmap` without chunks or value checks (`dt0` then defaults to `DERIVATIVE_DT0`); read
    `status`. For derivatives `tip_trajectory_fn` (with its largest step) is the safer tool.

    **Returns:** a `BatchSimulationResult` (numpy-backed when called eagerly); a failed
    integration is reported per profile in `status` (its unreached samples are NaN).
    """
    if not isinstance(robot, Robot):
        raise ValueError("simulate_batch: robot must be a cr_jax.Robot")
    batched, b = as_profile_batch(robot, profiles)
    with jax.ensure_compile_time_eval():  # concrete also under jit
        times = output_times(duration, ts, sample_rate)
        t0, t1 = float(times[0]), float(times[-1])
    setup = _setup(friction=friction, damping=damping, friction_iterations=friction_iterations,
                   load=load, solver=solver, jacobian=jacobian, rtol=rtol, atol=atol, dt0=dt0,
                   max_steps=max_steps, pid=pid, energy=energy, adjoint=adjoint)
    traced = any_tracer(batched, robot, load, initial)
    if not traced:  # all checks before the (compiled) initial equilibrium
        _check_batch_values(batched, times)
        chunk = min(check_positive_int("chunk_size", chunk_size), b)
    q0, qd0 = _initial_traceable(robot, initial)
    y0 = _pack(robot, q0, qd0, jnp.zeros(setup.n_energy))
    if traced:
        if dt0 is None:  # see DERIVATIVE_DT0: no NaN from the automatic first step
            setup = eqx.tree_at(lambda s: s.dt0, setup, jnp.asarray(DERIVATIVE_DT0),
                                is_leaf=lambda x: x is None)
        jump_ts = None if isinstance(batched, SampledTension) and any_tracer(batched.times) \
            else _jump_times(batched, b, t0, t1)
        return _as_batch_result(_run_batch(robot, batched, load, y0, times, jump_ts, setup))
    jump_ts = _jump_times(batched, b, t0, t1)
    enabled = (b * (t1 - t0) >= PROGRESS_THRESHOLD) if progress is None else bool(progress)
    bar = Progress(b, "simulate_batch", enabled)
    parts = []
    for k in range(math.ceil(b / chunk)):
        piece = _pad(batched, k * chunk, chunk, b)
        out = _run_batch_jit(robot, piece, load, y0, times, jump_ts, setup)
        parts.append(jax.tree_util.tree_map(np.asarray, out))
        bar.update(min((k + 1) * chunk, b))
    res = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs)[:b], *parts)
    return _as_batch_result(res)


# ------------------------------------------------------------------------------------------
# Derivatives through the dynamics
# ------------------------------------------------------------------------------------------


#: Largest step (s) of `tip_trajectory_fn`. The step-size controller watches the error of the
#: state only, not of its derivatives: where the state rests (e.g. a zero-amplitude step from
#: the equilibrium) it lets the step grow far past what the derivative (tangent/adjoint)
#: equations resolve, and the derivatives come out wrong by ~0.1-1 %. 1e-4 s resolves the
#: friction band (rates ~2e4 1/s) and the fastest modes of the paper's robot.
DERIVATIVE_DTMAX = 1e-4


def _positions_core(robot, profile, load, y0, ts, jump_ts, options, solver, rtol, atol, dt0,
                    dtmax, max_steps, pid, adjoint, index):
    """Disk `index` positions (T, 3) at `ts` (NaN where not reached): `_simulate_core` without
    the observables, with a largest step `dtmax`."""
    controller = diffrax.PIDController(rtol=rtol, atol=atol, pcoeff=pid[0], icoeff=pid[1],
                                       dcoeff=pid[2], dtmax=dtmax)
    if jump_ts is not None:
        controller = diffrax.ClipStepSizeController(controller, jump_ts=jump_ts)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_vector_field), solver, ts[0], ts[-1], dt0, y0,
        args=(robot, profile, load, options), saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=controller, max_steps=max_steps, adjoint=adjoint, throw=False)
    reached = jnp.all(jnp.isfinite(sol.ys), axis=-1)
    ys = jnp.where(reached[:, None], sol.ys, y0)

    def one(y):
        q, _, _ = _unpack(robot, y)
        return forward_kinematics(q, robot.segment_length).positions[index]

    return jnp.where(reached[:, None], jax.vmap(one)(ys), jnp.nan)


def _robot_leaf_names(robot: Robot) -> list[str]:
    return [f for f in robot.__dataclass_fields__ if eqx.is_array(getattr(robot, f))]


def tip_trajectory_fn(
    robot: Robot,
    profile,
    duration: float | None = None,
    *,
    ts=None,
    sample_rate: float = 1000.0,
    wrt=("values",),
    disk: int | None = None,
    initial="equilibrium",
    friction: bool | str = True,
    damping: bool = True,
    friction_iterations: int | None = None,
    load: ExternalLoad | None = None,
    solver=DEFAULT_SOLVER,
    jacobian: str = "approximate",
    rtol: float = 1e-6,
    atol: float | None = None,
    dt0: float | None = DERIVATIVE_DT0,
    dtmax: float | None = DERIVATIVE_DTMAX,
    max_steps: int = 200_000,
    pid: tuple[float, float, float] | None = None,
    adjoint: diffrax.AbstractAdjoint | None = None,
):
    """A differentiable function of the trajectory: `(fn, params)` with `fn(params) -> (T, 3)`
    positions (m, base frame) of disk `disk` (1-based; default the tip) at the output times.

    **Arguments:**
    - `profile`: the tension profile (or constant tensions (C,)) whose fields are varied.
    - `wrt`: names of the parameters `fn` takes, in a dict: fields of the profile ("values",
      "before" of a `StepTension`; "values" (K, C) of a `SampledTension`; ...) and/or array
      leaves of the Robot ("youngs_modulus", "shear_modulus", "friction_coefficient",
      "bending_damping", "disk_mass", ...) and/or "q0", "qd0": the initial coordinates and
      rates (N, 3) (then held fixed: the "equilibrium" start is not re-solved for a new
      robot). `params` holds their current values.
    - the other options as in `simulate`, but `dt0` defaults to `DERIVATIVE_DT0` (see there:
      this keeps NaN out of reverse-mode derivatives), and `dtmax` (s, largest step, None for
      none) to `DERIVATIVE_DTMAX` (see there: derivatives from states at rest). `adjoint`:
      None (reverse mode, for grad/jacrev/vjp) or `diffrax.ForwardMode()` (for jacfwd/jvp).
      Energy bookkeeping is off (not needed).

    `fn` is pure: use it under `jax.jit`, `grad`, `jacrev`, `jacfwd` (with ForwardMode), `vmap`
    (e.g. over a batch of amplitudes) and compositions. Samples the solver did not reach are
    NaN in the value (check it; its derivative is then zero, not NaN).
    """
    from ._simulate import as_profile

    if not isinstance(robot, Robot):
        raise ValueError("tip_trajectory_fn: robot must be a cr_jax.Robot")
    template = as_profile(robot, profile)
    with jax.ensure_compile_time_eval():  # concrete also under jit
        times = output_times(duration, ts, sample_rate)
        t0, t1 = float(times[0]), float(times[-1])
    setup = _setup(friction=friction, damping=damping, friction_iterations=friction_iterations,
                   load=load, solver=solver, jacobian=jacobian, rtol=rtol, atol=atol, dt0=dt0,
                   max_steps=max_steps, pid=pid, energy=False, adjoint=adjoint)
    wrt = (wrt,) if isinstance(wrt, str) else tuple(wrt)
    if not wrt:
        raise ValueError("wrt: name at least one parameter")
    prof_fields = [f for f in getattr(template, "__dataclass_fields__", {})
                   if eqx.is_array(getattr(template, f))]
    robot_fields = _robot_leaf_names(robot)
    params = {}
    q_init, qd_init = None, None
    if "q0" in wrt or "qd0" in wrt:
        q_init, qd_init = initial_state(robot, initial)
    for name in wrt:
        if name == "q0":
            params[name] = jnp.asarray(q_init)
        elif name == "qd0":
            params[name] = jnp.asarray(qd_init)
        elif name in prof_fields:
            params[name] = jnp.asarray(getattr(template, name))
        elif name in robot_fields:
            params[name] = jnp.asarray(getattr(robot, name))
        else:
            raise ValueError(f"wrt: unknown parameter {name!r}; profile fields: {prof_fields}, "
                             f"robot leaves: {robot_fields}, or q0 / qd0 (initial state)")
    if disk is None:
        disk = robot.n_disks
    if isinstance(disk, bool) or not isinstance(disk, (int, np.integer)) or not (
            1 <= disk <= robot.n_disks):
        raise ValueError(f"disk must be in 1..{robot.n_disks}, got {disk!r}")
    jumps = sorted({t for t in template.jump_times if t0 < t < t1})
    jump_ts = jnp.asarray(jumps) if jumps else None
    p_names = tuple(n for n in wrt if n in prof_fields)
    r_names = tuple(n for n in wrt if n in robot_fields)
    q_fixed = None
    if q_init is not None:
        q_fixed = (q_init, qd_init)
    elif not r_names and not any_tracer(initial):
        q_fixed = initial_state(robot, initial)  # eager once: no statics solve inside fn
    index = int(disk) - 1
    if dtmax is not None and not (isinstance(dtmax, (int, float)) and dtmax > 0):
        raise ValueError(f"dtmax must be a positive number of seconds or None, got {dtmax!r}")
    dt_max = None if dtmax is None else jnp.asarray(dtmax, jnp.float64)

    def fn(p):
        missing = set(wrt) - set(p)
        if missing:
            raise ValueError(f"fn: params lacks {sorted(missing)} (expected keys {list(wrt)})")
        prof = template
        if p_names:
            prof = eqx.tree_at(lambda x: [getattr(x, n) for n in p_names], template,
                               [jnp.asarray(p[n], jnp.float64) for n in p_names])
        rob = robot
        if r_names:
            rob = eqx.tree_at(lambda x: [getattr(x, n) for n in r_names], robot,
                              [jnp.asarray(p[n], jnp.float64) for n in r_names])
        q0, qd0 = q_fixed if q_fixed is not None else _initial_traceable(rob, initial)
        q0 = jnp.asarray(p["q0"], jnp.float64) if "q0" in p else q0
        qd0 = jnp.asarray(p["qd0"], jnp.float64) if "qd0" in p else qd0
        y0 = _pack(rob, q0, qd0, jnp.zeros(0))
        return _positions_core(rob, prof, load, y0, times, jump_ts, setup.options, setup.solver,
                               setup.rtol, setup.atol, setup.dt0, dt_max, setup.max_steps,
                               setup.pid, setup.adjoint, index)

    return fn, params
