"""Time integration of Kane's equations (paper Section V) with diffrax.

`simulate` integrates M_wgt(q) q̈ = V_wgt(q, q̇, T(t)) (see `cr_jax._model._kane`) as a first-order system
with an adaptive diffrax solver. The state is scaled to radians: y = (L0 β, L0 γ, ε, L0 β̇,
L0 γ̇, ε̇, energy accumulators), so `rtol`/`atol` mean the same thing for bending and twist (atol
in rad and rad/s).

Solvers. The problem is stiff: bending/torsion modes up to ~600 Hz beside a ~4 Hz first mode,
and near rest the saturated friction is a viscous damper with rates ~2·10⁴ 1/s (slope 1/ḋ_sat,
5 N). The stiff solvers are the ESDIRK methods Kvaerno3/4/5 with `KaneChord`, a chord-Newton
whose matrix comes from the analytic `jacobian_blocks` (~2 vector-field evaluations instead of
a 48-column forward-mode Jacobian). For the paper's robot the explicit Tsit5 is nevertheless
the fastest (benchmark, c1 at rtol 1e-6: Tsit5 ~6,800 steps at ~0.12 ms, Kvaerno5 ~3,600 steps
at ~1.6 ms, i.e. ~7x slower): lightly damped 25-150 Hz modes, excited by a step in tension and
still ringing after 1 s, bound the step for accuracy anyway (frictionless: ~2,100 Tsit5 or
~1,500 Kvaerno5 steps), so an implicit step (~15 stage evaluations plus a Jacobian) buys
little. The friction band costs Tsit5 its extra, stability-limited steps (a real eigenvalue
~ −1.4·10⁴ 1/s near rest, h ≈ 0.17 ms); PID gains and controller limits move the count by
only ±2%, and Dopri5/Dopri8/Bosh3 need as many or more evaluations. `DEFAULT_SOLVER` is
therefore "tsit5"; choose "kvaerno5" for stiffer friction (smaller ḋ_sat, larger tensions) or
stiffer robots, where explicit steps shrink with the stiffness and implicit ones do not.

Cost per step. A Tsit5 step is 6 evaluations of `_vector_field` (~12-16 µs each for the 8-disk
robot on a shared 2-core machine: ~85 small XLA kernels, latency- not flop-bound; see
`kane_state`) plus diffrax's bookkeeping (stage combinations, error norm, controller, dense
output at the sample times; ~8 µs per step for a trivial vector field of the same size).
Measured ~85-150 µs per step in all, depending on the machine's load.

Cable tensions are any `TensionProfile` (constant, step, ramp, sampled, or a JAX-traceable
function of time); their known discontinuities are handed to the step-size controller as jump
times so the solver steps exactly onto them instead of rejecting steps to find them.

Energy bookkeeping integrates the powers of `KaneState` alongside the motion: cable (actuator)
work W_c = ∫ −Σ T_app ℓ̇ dt, friction loss ∫ −P_fric dt ≥ 0, damping loss ∫ −P_damp dt ≥ 0 and
external work ∫ P_ext dt, so that kinetic + elastic + gravitational energy − W_c − W_ext +
losses is constant along any exact solution (`Energies.balance`).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx

from .._model import ExternalLoad, Robot, jacobian_blocks, kane_state, observables
from .._statics import StaticsSolution, solve_statics

# ------------------------------------------------------------------------------------------
# Tension profiles
# ------------------------------------------------------------------------------------------


def _check_values(name: str, values, n_cables: int | None = None) -> jax.Array:
    v = np.asarray(values, dtype=np.float64)
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name}: tensions must be finite, got {v}")
    if np.any(v < 0):
        raise ValueError(f"{name}: tensions must be >= 0 (cables cannot push), got {v}")
    if n_cables is not None and v.shape[-1:] != (n_cables,):
        raise ValueError(f"{name}: expected {n_cables} tensions (one per cable), got shape "
                         f"{v.shape}")
    return jnp.asarray(v)


class TensionProfile(eqx.Module):
    """Applied cable tensions at the base as a function of time: `profile(t)` -> (C,) N.

    Subclasses: `ConstantTension`, `StepTension`, `RampTension`, `SampledTension`,
    `FunctionTension`. `jump_times` lists times (s) where T(t) or its slope is discontinuous.
    """

    def __call__(self, t) -> jax.Array:
        raise NotImplementedError

    @property
    def n_cables(self) -> int:
        raise NotImplementedError

    @property
    def jump_times(self) -> tuple[float, ...]:
        return ()


class ConstantTension(TensionProfile):
    """T(t) = `values` (C,) N."""

    values: jax.Array

    def __init__(self, values):
        self.values = _check_values("ConstantTension", np.atleast_1d(values))

    def __call__(self, t):
        return self.values

    @property
    def n_cables(self):
        return self.values.shape[0]


class StepTension(TensionProfile):
    """T(t) = `before` for t < `time`, `values` for t >= `time` (N, s). The paper's steps are
    `StepTension([5, 0, 0])` (at t = 0, from zero)."""

    values: jax.Array
    before: jax.Array
    time: float = eqx.field(static=True)

    def __init__(self, values, time: float = 0.0, before=None):
        self.values = _check_values("StepTension", np.atleast_1d(values))
        b = np.zeros(self.values.shape) if before is None else np.atleast_1d(before)
        self.before = _check_values("StepTension.before", b, self.values.shape[0])
        self.time = float(time)

    def __call__(self, t):
        return jnp.where(t >= self.time, self.values, self.before)

    @property
    def n_cables(self):
        return self.values.shape[0]

    @property
    def jump_times(self):
        return (self.time,)


class RampTension(TensionProfile):
    """Linear ramp from `initial` at `start` to `values` at `start + duration` (N, s), constant
    before and after."""

    values: jax.Array
    initial: jax.Array
    start: float = eqx.field(static=True)
    duration: float = eqx.field(static=True)

    def __init__(self, values, duration: float, start: float = 0.0, initial=None):
        self.values = _check_values("RampTension", np.atleast_1d(values))
        b = np.zeros(self.values.shape) if initial is None else np.atleast_1d(initial)
        self.initial = _check_values("RampTension.initial", b, self.values.shape[0])
        if not float(duration) > 0:
            raise ValueError(f"RampTension: duration must be > 0 s, got {duration}")
        self.start = float(start)
        self.duration = float(duration)

    def __call__(self, t):
        frac = jnp.clip((t - self.start) / self.duration, 0.0, 1.0)
        return self.initial + frac * (self.values - self.initial)

    @property
    def n_cables(self):
        return self.values.shape[0]

    @property
    def jump_times(self):
        return (self.start, self.start + self.duration)


class SampledTension(TensionProfile):
    """Piecewise-linear interpolation of samples `values` (K, C) N at increasing `times` (K,) s,
    held constant outside [times[0], times[-1]]."""

    times: jax.Array
    values: jax.Array

    def __init__(self, times, values):
        t = np.asarray(times, dtype=np.float64)
        v = np.asarray(values, dtype=np.float64)
        if t.ndim != 1 or t.size < 1 or not np.all(np.isfinite(t)):
            raise ValueError("SampledTension: times must be a finite 1-D array")
        if np.any(np.diff(t) <= 0):
            raise ValueError("SampledTension: times must be strictly increasing")
        if v.ndim == 1:
            v = v[:, None]
        if v.shape[0] != t.size:
            raise ValueError(f"SampledTension: values must have shape (K, C) with K = {t.size} "
                             f"samples, got {v.shape}")
        self.times = jnp.asarray(t)
        self.values = _check_values("SampledTension", v)

    def __call__(self, t):
        return jax.vmap(lambda col: jnp.interp(t, self.times, col), in_axes=1)(self.values)

    @property
    def n_cables(self):
        return self.values.shape[1]

    @property
    def jump_times(self):
        return tuple(float(x) for x in np.asarray(self.times))


class FunctionTension(TensionProfile):
    """Any JAX-traceable `fn(t) -> (C,)` N. Negative values are treated as a slack cable (0 N);
    list kinks or jumps of `fn` in `jumps` (s) so the solver steps onto them."""

    fn: Callable = eqx.field(static=True)
    cables: int = eqx.field(static=True)
    jumps: tuple[float, ...] = eqx.field(static=True)

    def __init__(self, fn: Callable, n_cables: int, jumps=()):
        if not callable(fn):
            raise ValueError("FunctionTension: fn must be callable, t -> tensions (C,)")
        self.fn = fn
        self.cables = int(n_cables)
        self.jumps = tuple(float(x) for x in jumps)
        out = jax.eval_shape(fn, jnp.zeros(()))
        if getattr(out, "shape", None) != (self.cables,):
            raise ValueError(f"FunctionTension: fn(t) must return shape ({self.cables},), got "
                             f"{getattr(out, 'shape', type(out))}")

    def __call__(self, t):
        return jnp.maximum(jnp.asarray(self.fn(t), dtype=jnp.float64), 0.0)

    @property
    def n_cables(self):
        return self.cables

    @property
    def jump_times(self):
        return self.jumps


def as_profile(robot: Robot, tensions) -> TensionProfile:
    """A `TensionProfile` from a profile, a callable t -> (C,), or constant tensions (C,) N."""
    if isinstance(tensions, TensionProfile):
        profile = tensions
    elif callable(tensions):
        profile = FunctionTension(tensions, robot.n_cables)
    else:
        profile = ConstantTension(tensions)
    if profile.n_cables != robot.n_cables:
        raise ValueError(f"tensions: the robot has {robot.n_cables} cables, the profile gives "
                         f"{profile.n_cables}")
    return profile


# ------------------------------------------------------------------------------------------
# Results
# ------------------------------------------------------------------------------------------


class Energies(eqx.Module):
    """Energy bookkeeping at the output times, each (T,) J.

    `kinetic`, `elastic`, `gravity` (potential, −Σ m g·p), `cable_work` (work done on the robot by
    the actuators, ∫ −Σ T_app ℓ̇ dt), `external_work`, `friction_loss` and `damping_loss` (energy
    dissipated so far, >= 0). `mechanical` = kinetic + elastic + gravity; `balance` =
    mechanical − cable_work − external_work + friction_loss + damping_loss is constant for an
    exact solution; `balance_error` is its drift from t0.
    """

    kinetic: jax.Array
    elastic: jax.Array
    gravity: jax.Array
    cable_work: jax.Array
    external_work: jax.Array
    friction_loss: jax.Array
    damping_loss: jax.Array

    @property
    def mechanical(self):
        return self.kinetic + self.elastic + self.gravity

    @property
    def balance(self):
        return (self.mechanical - self.cable_work - self.external_work + self.friction_loss
                + self.damping_loss)

    @property
    def balance_error(self):
        b = self.balance
        return b - b[..., :1]


class SimulationResult(eqx.Module):
    """A simulated trajectory at the output times.

    - `ts` (T,) s; `q`, `qd` (T, N, 3) (β, γ [1/m], ε [rad] and their rates per s).
    - `disk_positions` (T, N, 3) m, `disk_rotations` (T, N, 3, 3) (base frame, disks 1..N).
    - `applied_tensions` (T, C) N; `segment_tensions` (T, N, C) N.
    - `friction_factor` (T, N-1, C): the sat(ḋ_dsk/ḋ_sat) in use; `power_friction`,
      `power_damping`, `power_cable` (T,) W.
    - `energies`: `Energies` (None if `energy=False`).
    - `num_steps`, `num_accepted_steps`, `num_rejected_steps`: solver statistics.
    - `status`: diffrax result code (0 = success); `reached` (T,) bool: outputs actually computed
      (a failed run fills the others with NaN). `message` describes the status.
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
    energies: Energies | None
    num_steps: jax.Array
    num_accepted_steps: jax.Array
    num_rejected_steps: jax.Array
    status: jax.Array
    reached: jax.Array
    result: Any

    @property
    def success(self) -> bool:
        return bool(np.asarray(self.status) == 0)

    @property
    def message(self) -> str:
        return "successful" if self.success else diffrax.RESULTS[self.result]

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


# ------------------------------------------------------------------------------------------
# The vector field
# ------------------------------------------------------------------------------------------


class ModelOptions(eqx.Module):
    """Static switches of the equations of motion (see `kane_state`)."""

    friction: str = eqx.field(static=True, default="sat")
    damping: bool = eqx.field(static=True, default=True)
    friction_iterations: int | None = eqx.field(static=True, default=None)
    energy: bool = eqx.field(static=True, default=True)


_N_ENERGY = 3  # cable work, friction loss, damping loss (+ external work if a load is given)


def _scale(robot: Robot) -> jax.Array:
    """(N, 3) factors q -> radians: (L0, L0, 1)."""
    length = robot.segment_length
    return jnp.stack([length, length, jnp.ones_like(length)], -1)


def _pack(robot, q, qd, extra):
    sc = _scale(robot)
    return jnp.concatenate([(q * sc).reshape(-1), (qd * sc).reshape(-1), extra])


def _unpack(robot, y):
    n = robot.n_disks
    sc = _scale(robot)
    q = y[: 3 * n].reshape(n, 3) / sc
    qd = y[3 * n : 6 * n].reshape(n, 3) / sc
    return q, qd, y[6 * n :]


def _state_at(robot, y, tensions, load, options):
    q, qd, _ = _unpack(robot, y)
    st = kane_state(robot, q, qd, tensions, friction=options.friction, damping=options.damping,
                    friction_iterations=options.friction_iterations, load=load)
    return q, qd, st


def _vector_field(t, y, args):
    robot, profile, load, options = args
    q, qd, st = _state_at(robot, y, profile(t), load, options)
    sc = _scale(robot)
    qdd = st.accelerations()
    parts = [(qd * sc).reshape(-1), (qdd * sc).reshape(-1)]
    if options.energy:
        parts.append(jnp.stack([st.power_cable, -st.power_friction, -st.power_damping]))
        if load is not None:
            parts.append(st.power_external[None])
    return jnp.concatenate(parts)


def _approx_jacobian(t, y, args):
    """Approximate ∂f/∂y (len(y), len(y)) of `_vector_field` in the scaled state (see
    `jacobian_blocks`): [[0, I, 0], [S A_q S⁻¹, S A_q̇ S⁻¹, 0], [0, 0, 0]]."""
    robot, profile, load, options = args
    q, qd, _ = _unpack(robot, y)
    a_q, a_qd = jacobian_blocks(robot, q, qd, profile(t), friction=options.friction,
                                damping=options.damping,
                                friction_iterations=options.friction_iterations, load=load)
    n3 = a_q.shape[0]
    sc = _scale(robot).reshape(n3)
    a_q = sc[:, None] * a_q / sc[None, :]
    a_qd = sc[:, None] * a_qd / sc[None, :]
    size = y.shape[0]
    jac = jnp.zeros((size, size), y.dtype)
    jac = jac.at[:n3, n3 : 2 * n3].set(jnp.eye(n3))
    jac = jac.at[n3 : 2 * n3, :n3].set(a_q)
    return jac.at[n3 : 2 * n3, n3 : 2 * n3].set(a_qd)


try:  # diffrax's chord state; private, hence the fallback to the exact-Jacobian VeryChord.
    from diffrax._root_finder._verychord import _VeryChordState
except ImportError:  # pragma: no cover
    _VeryChordState = None


class KaneChord(diffrax.VeryChord):
    """diffrax's `VeryChord` with the Newton matrix built from `jacobian_blocks`.

    The implicit RK stage equations are r(f) = f − F(t_i, y_partial + a_ii Δt f) (or the same in
    k = Δt f). Their Jacobian I − a_ii Δt ∂F/∂y is assembled from the cheap analytic
    approximation of ∂F/∂y instead of a forward-mode Jacobian of the whole vector field
    (≈ 50 vector-field evaluations, with a very large compiled program). The residual is
    exact, so the converged stages, the error estimates and gradients through the solve are
    those of the exact equations; only the Newton contraction rate depends on the
    approximation. diffrax passes the stage data as the root-finding `args` (its
    `_implicit_relation_f` / `_k`, which it documents as available to custom root finders);
    anything else falls back to the exact Jacobian.
    """

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        if "init_state" in options or _VeryChordState is None:
            return super().init(fn, y, args, options, f_struct, aux_struct, tags)
        if isinstance(args, tuple) and len(args) == 8:  # f-space
            _, diagonal, _, prod, ti, yi_partial, ode_args, control = args
            increment = prod(y, control)
        elif isinstance(args, tuple) and len(args) == 7:  # k-space
            _, diagonal, _, ti, yi_partial, ode_args, control = args
            increment = y
        else:
            return super().init(fn, y, args, options, f_struct, aux_struct, tags)
        eye = jnp.eye(y.shape[0], dtype=y.dtype)

        def newton_matrix():
            yi = yi_partial + diagonal * increment
            return eye - (diagonal * control) * _approx_jacobian(ti, yi, ode_args)

        # ESDIRK methods first ask for the matrix of their explicit stage (diagonal 0: the
        # identity); skip the Jacobian there.
        if not isinstance(diagonal, jax.core.Tracer) and np.all(np.asarray(diagonal) == 0):
            matrix = eye
        else:
            matrix = jax.lax.cond(diagonal == 0, lambda: eye, newton_matrix)
        operator = lx.MatrixLinearOperator(jax.lax.stop_gradient(matrix))
        linear_state = (operator, jax.lax.stop_gradient(self.linear_solver.init(operator, {})))
        return _VeryChordState(
            linear_state=linear_state,
            diff=jnp.full(y.shape, jnp.inf, y.dtype),
            diffsize=jnp.array(jnp.inf, dtype=y.dtype),
            diffsize_prev=jnp.array(1.0, dtype=y.dtype),
            result=optx.RESULTS.successful,
            step=jnp.array(0),
        )

    def terminate(self, fn, y, args, options, state, tags):
        # diffrax's VeryChord reports divergence whenever two iterations have not converged,
        # which suits an exact Newton matrix only. A chord iteration with an approximate matrix
        # contracts linearly (rate ~1e-3..1e-1 here), so keep iterating while it contracts and
        # report divergence only if it does not (rate >= 1) or `root_find_max_steps` runs out.
        del fn, y, args, options, tags
        at_least_two = state.step >= 2
        rate = state.diffsize / state.diffsize_prev
        factor = state.diffsize * rate / (1 - rate)
        small = state.diffsize < 10 ** (2 - jnp.finfo(state.diffsize.dtype).precision)
        diverged = ~jnp.isfinite(rate) | (rate >= 1)
        converged = (factor > 0) & (factor < self.kappa)
        terminate = at_least_two & (small | diverged | converged)
        result = optx.RESULTS.where(at_least_two & ~small & diverged,
                                    optx.RESULTS.nonlinear_divergence, optx.RESULTS.successful)
        linsolve_fail = state.result != optx.RESULTS.successful
        result = optx.RESULTS.where(linsolve_fail, state.result, result)
        return terminate | linsolve_fail, result


# ------------------------------------------------------------------------------------------
# Solvers
# ------------------------------------------------------------------------------------------

SOLVERS = {
    "kvaerno3": diffrax.Kvaerno3,
    "kvaerno4": diffrax.Kvaerno4,
    "kvaerno5": diffrax.Kvaerno5,
    "tsit5": diffrax.Tsit5,
    "dopri5": diffrax.Dopri5,
    "dopri8": diffrax.Dopri8,
}
SOLVERS = dict(sorted(SOLVERS.items()))
IMPLICIT = ("kvaerno3", "kvaerno4", "kvaerno5")
DEFAULT_SOLVER = "tsit5"


def make_solver(solver, jacobian: str = "approximate") -> diffrax.AbstractSolver:
    """A diffrax solver from a name in `SOLVERS` (or pass a solver instance through).

    Implicit solvers get `KaneChord` (`jacobian="approximate"`) or diffrax's default
    `VeryChord` with the exact forward-mode Jacobian (`"exact"`).
    """
    if isinstance(solver, diffrax.AbstractSolver):
        return solver
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {sorted(SOLVERS)} or a diffrax solver, "
                         f"got {solver!r}")
    if jacobian not in ("approximate", "exact"):
        raise ValueError(f"jacobian must be 'approximate' or 'exact', got {jacobian!r}")
    cls = SOLVERS[solver]
    if solver in IMPLICIT and jacobian == "approximate":
        root_finder = diffrax.with_stepsize_controller_tols(KaneChord)(
            linear_solver=lx.LU())
        return cls(root_finder=root_finder)
    return cls()


class _StderrProgressMeter(diffrax.TextProgressMeter):
    """diffrax's text progress meter, printing to stderr (stdout may carry JSON)."""

    @staticmethod
    def _init_bar():
        print("simulate: 0%", file=sys.stderr, flush=True)
        return [0.0]

    @staticmethod
    def _step_bar(bar, progress):
        progress = float(np.asarray(progress))
        bar[0] = progress
        print(f"simulate: {100 * progress:.0f}%", file=sys.stderr, flush=True)

    @staticmethod
    def _close_bar(bar):
        if bar[0] != 1:
            print("simulate: 100%", file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------------------
# simulate
# ------------------------------------------------------------------------------------------


def _postprocess(robot, ys, ts, profile, options, n_energy):
    reached = jnp.all(jnp.isfinite(ys), axis=-1)
    ys = jnp.where(reached[:, None], ys, ys[:1])  # evaluate on finite values only

    def one(t, y):
        q, qd, _ = _unpack(robot, y)
        tensions = jnp.maximum(profile(t), 0.0)
        obs = observables(robot, q, qd, tensions, friction=options.friction,
                          damping=options.damping,
                          friction_iterations=options.friction_iterations)
        return q, qd, tensions, obs

    out = jax.vmap(one)(ts, ys)

    def mask(a):
        return jnp.where(reached.reshape((-1,) + (1,) * (a.ndim - 1)), a, jnp.nan)

    q, qd, applied, obs = jax.tree_util.tree_map(mask, out)
    energies = None
    if options.energy:
        acc = mask(ys[:, 6 * robot.n_disks :])
        ext = acc[:, 3] if n_energy > 3 else jnp.zeros_like(acc[:, 0])
        energies = Energies(
            kinetic=obs.kinetic, elastic=obs.elastic, gravity=obs.gravity,
            cable_work=acc[:, 0], external_work=ext, friction_loss=acc[:, 1],
            damping_loss=acc[:, 2],
        )
    return q, qd, applied, obs, energies, reached


@eqx.filter_jit
def _simulate_core(robot, profile, load, y0, ts, jump_ts, options, solver, rtol, atol, dt0,
                   max_steps, pid, progress, adjoint=diffrax.RecursiveCheckpointAdjoint()):
    n_energy = (_N_ENERGY + (load is not None)) if options.energy else 0
    term = diffrax.ODETerm(_vector_field)
    controller = diffrax.PIDController(rtol=rtol, atol=atol, pcoeff=pid[0], icoeff=pid[1],
                                       dcoeff=pid[2])
    if jump_ts is not None:
        controller = diffrax.ClipStepSizeController(controller, jump_ts=jump_ts)
    sol = diffrax.diffeqsolve(
        term, solver, ts[0], ts[-1], dt0, y0, args=(robot, profile, load, options),
        saveat=diffrax.SaveAt(ts=ts), stepsize_controller=controller, max_steps=max_steps,
        adjoint=adjoint, throw=False,
        progress_meter=_StderrProgressMeter(minimum_increase=0.1) if progress else
        diffrax.NoProgressMeter(),
    )
    q, qd, applied, obs, energies, reached = _postprocess(robot, sol.ys, ts, profile, options,
                                                          n_energy)
    return SimulationResult(
        ts=ts, q=q, qd=qd, disk_positions=obs.positions, disk_rotations=obs.rotations,
        applied_tensions=applied, segment_tensions=obs.segment_tensions,
        friction_factor=obs.friction_factor, power_friction=obs.power_friction,
        power_damping=obs.power_damping, power_cable=obs.power_cable, energies=energies,
        num_steps=sol.stats["num_steps"], num_accepted_steps=sol.stats["num_accepted_steps"],
        num_rejected_steps=sol.stats["num_rejected_steps"], status=sol.result._value,
        reached=reached, result=sol.result,
    )


def _friction_law(friction) -> str:
    if friction is True:
        return "sat"
    if friction is False or friction is None:
        return "none"
    if friction in ("sat", "smooth", "none"):
        return friction
    raise ValueError(f"friction must be True, False, 'sat', 'smooth' or 'none', got {friction!r}")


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
            sol = solve_statics(robot, jnp.zeros(robot.n_cables), friction="none")
            return sol.q, jnp.zeros((n, 3))
        if initial == "straight":
            q = jnp.zeros((n, 3)).at[:, 0].set(PAPER_STRAIGHT_BETA)
            return q, jnp.zeros((n, 3))
        raise ValueError(f"initial must be 'equilibrium', 'straight', a StaticsSolution, q or "
                         f"(q, qd); got {initial!r}")
    if isinstance(initial, StaticsSolution):
        return initial.q, jnp.zeros((n, 3))
    if isinstance(initial, (tuple, list)) and len(initial) == 2:
        q, qd = (jnp.asarray(x, dtype=jnp.float64) for x in initial)
    else:
        q = jnp.asarray(initial, dtype=jnp.float64)
        qd = jnp.zeros((n, 3))
    for name, x in (("q", q), ("qd", qd)):
        if x.shape != (n, 3):
            raise ValueError(f"initial {name}: expected shape ({n}, 3), got {x.shape}")
        if not bool(jnp.all(jnp.isfinite(x))):
            raise ValueError(f"initial {name} must be finite")
    return q, qd


def output_times(duration=None, ts=None, sample_rate: float = 1000.0) -> jax.Array:
    """Output times (s): `ts` as given (increasing, >= 2 points), else 0..duration sampled at
    `sample_rate` Hz."""
    if ts is not None:
        t = np.asarray(ts, dtype=np.float64)
        if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ValueError("ts must be a finite, strictly increasing 1-D array of >= 2 times")
        return jnp.asarray(t)
    if duration is None:
        raise ValueError("give either duration (s) or ts (output times, s)")
    duration = float(duration)
    if not np.isfinite(duration) or duration <= 0:
        raise ValueError(f"duration must be a positive number of seconds, got {duration}")
    if not sample_rate > 0:
        raise ValueError(f"sample_rate must be > 0 Hz, got {sample_rate}")
    n = max(2, int(round(duration * sample_rate)) + 1)
    return jnp.linspace(0.0, duration, n)


def simulate(
    robot: Robot,
    tensions,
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
    progress: bool = False,
    throw: bool = False,
    adjoint: diffrax.AbstractAdjoint | None = None,
) -> SimulationResult:
    """Simulate the robot's motion under applied cable tensions.

    **Arguments:**
    - `tensions`: a `TensionProfile`, a JAX-traceable `t -> (C,)` function, or constant (C,) N.
    - `duration` (s) with `sample_rate` (Hz, default 1 kHz) or explicit output times `ts` (s);
      the integration runs from ts[0] to ts[-1].
    - `initial`: see `initial_state` (default: zero-tension static equilibrium, at rest).
    - `friction`: True / "sat" — dynamic belt friction with sat(ḋ_dsk/ḋ_sat) (eq. 38);
      "smooth" — the same with the C¹ `smooth_saturation`; False / "none" — frictionless.
      `damping`: Kelvin–Voigt damping of the robot; `friction_iterations`: None for the exact
      friction fixed point, or the paper's iteration count.
    - `load`: optional constant `ExternalLoad`.
    - `solver`: name in `SOLVERS` (explicit: tsit5 — the default, dopri5, dopri8; implicit:
      kvaerno3/4/5, see the module docstring for the choice) or a diffrax solver.
    - `jacobian`: Newton matrix of the implicit solvers: "approximate" (analytic stiff terms,
      see `KaneChord`) or "exact" (diffrax's forward-mode Jacobian: slow to run and compile).
    - `rtol`, `atol` (rad, rad/s; default 1e-3·rtol): step-size control on the radian-scaled
      state; `dt0` first step (None: automatic); `max_steps`; `pid` = (pcoeff, icoeff, dcoeff)
      of the controller (default (0.3, 0.4, 0) for implicit solvers, (0, 1, 0) otherwise).
    - `energy`: integrate the energy bookkeeping; `progress`: print progress to stderr.
    - `throw`: raise `IntegrationError` if the solver fails (else read `result.status`).
    - `adjoint`: how derivatives pass through the solve (a diffrax adjoint): None = diffrax's
      `RecursiveCheckpointAdjoint()` (reverse mode: `jax.grad`/`jacrev`); `diffrax.ForwardMode()`
      for `jax.jacfwd`/`jvp`. For derivatives prefer `tip_trajectory_fn` (cr_jax._dynamics_batch:
      traceable set-up, a small first step and a largest step that keep them finite and
      accurate).

    **Returns:** a `SimulationResult`.
    """
    if not isinstance(robot, Robot):
        raise ValueError("simulate: robot must be a cr_jax.Robot")
    profile = as_profile(robot, tensions)
    times = output_times(duration, ts, sample_rate)
    q0, qd0 = initial_state(robot, initial)
    if not (isinstance(rtol, (int, float)) and 0 < rtol < 1):
        raise ValueError(f"rtol must be a number in (0, 1), got {rtol!r}")
    atol = 1e-3 * rtol if atol is None else atol
    if not (isinstance(atol, (int, float)) and atol > 0):
        raise ValueError(f"atol must be a positive number, got {atol!r}")
    if friction_iterations is not None and int(friction_iterations) < 1:
        raise ValueError(f"friction_iterations must be >= 1 or None, got {friction_iterations}")
    if not (isinstance(max_steps, (int, np.integer)) and max_steps > 0):
        raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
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
    y0 = _pack(robot, q0, qd0, jnp.zeros(n_energy))
    t0, t1 = float(times[0]), float(times[-1])
    jumps = sorted({t for t in profile.jump_times if t0 < t < t1})
    jump_ts = jnp.asarray(jumps) if jumps else None
    # Tolerances and controller gains are traced (changing them does not recompile).
    result = _simulate_core(robot, profile, load, y0, times, jump_ts, options, solver_obj,
                            jnp.asarray(rtol, jnp.float64), jnp.asarray(atol, jnp.float64),
                            None if dt0 is None else jnp.asarray(dt0, jnp.float64),
                            int(max_steps), jnp.asarray(pid, jnp.float64), bool(progress),
                            adjoint)
    if throw and not result.success:
        raise IntegrationError(f"simulate: integration failed ({result.message}) after "
                               f"{int(result.num_steps)} steps")
    return result
