"""The solvers and the one call of `diffrax.diffeqsolve` that `simulate` and `tip_trajectory_fn`
share.

Solvers. The problem is stiff: bending/torsion modes far above the first mode, and near rest
the saturated friction is a viscous damper of slope 1/ḋ_sat. The stiff solvers are the ESDIRK
methods Kvaerno3/4/5 with `KaneChord`, a chord-Newton whose matrix comes from the analytic
`jacobian_blocks` (a few vector-field evaluations instead of a forward-mode Jacobian of the
whole state), and the linearly implicit `KaneRosenbrock` (ROS34PW2). For the paper's robot the
explicit Tsit5 is nevertheless competitive at tight tolerances: its lightly damped modes,
excited by a step in tension and ringing for seconds, bound the step for accuracy anyway, so
an implicit step (many stage evaluations plus a Jacobian) buys little there; the friction band
costs Tsit5 its extra, stability-limited steps. `DEFAULT_SOLVER` is therefore "tsit5"; choose
"ros34pw2" (also with a fixed step) or "kvaerno5" for stiffer friction (smaller ḋ_sat, larger
tensions) or stiffer robots, where explicit steps shrink with the stiffness and implicit ones
do not. What each costs, at equal accuracy against MuJoCo, is measured by
`scripts/bench_work_precision.py` and `scripts/bench_dynamics.py` (docs/guide/performance.md).

Cost per step. A Tsit5 step is 6 evaluations of `vector_field` (many small XLA kernels:
latency-bound, not flop-bound; see `kane_state`) plus diffrax's bookkeeping (stage
combinations, error norm, controller, dense output at the sample times).
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from ._chord import KaneChord, MemberLU
from ._diffrax_adapter import StderrProgressMeter
from ._options import DEFAULT_RTOL, IMPLICIT, JACOBIANS, SOLVERS, Integrator
from ._rosenbrock import KaneRosenbrock
from ._state import vector_field


def make_solver(solver, jacobian: str = "approximate") -> diffrax.AbstractSolver:
    """A diffrax solver from a name in `SOLVERS` (or pass a solver instance through).

    Implicit solvers get `KaneChord` (`jacobian="approximate"`) or diffrax's default
    `VeryChord` with the exact forward-mode Jacobian (`"exact"`), both solving with
    `MemberLU`.
    """
    if isinstance(solver, diffrax.AbstractSolver):
        return solver
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {sorted(SOLVERS)} or a diffrax solver, "
                         f"got {solver!r}")
    if jacobian not in JACOBIANS:
        raise ValueError(f"jacobian must be 'approximate' or 'exact', got {jacobian!r}")
    cls = SOLVERS[solver]
    if solver in IMPLICIT:
        chord = KaneChord if jacobian == "approximate" else diffrax.VeryChord
        return cls(root_finder=diffrax.with_stepsize_controller_tols(chord)(
            linear_solver=MemberLU()))
    return cls()


class SolveSettings(eqx.Module):
    """An `Integrator` made ready for the compiled solve: the solver built, the defaults
    filled in, the numbers as float64 arrays (traced: changing them does not recompile)."""

    solver: diffrax.AbstractSolver
    adjoint: diffrax.AbstractAdjoint
    max_steps: int = eqx.field(static=True)
    rtol: jax.Array | None
    atol: jax.Array | None
    pid: jax.Array | None
    dt0: jax.Array | None
    dtmax: jax.Array | None
    controller: diffrax.AbstractStepSizeController | None


def _array(x):
    return None if x is None else jnp.asarray(x, jnp.float64)


def default_pid(integrator: Integrator) -> tuple[float, float, float]:
    """(pcoeff, icoeff, dcoeff) when `Integrator.pid` is None: a PI controller for the
    implicit solvers, (0.4, 0.3) for ROS34PW2 (fewest rejected steps for a given error on the
    paper's 5 N step: 111 of 561 steps at rtol 1e-2, against 220 of 572 for the I controller
    with twice the tip error), the I controller otherwise."""
    if isinstance(integrator.solver, KaneRosenbrock) or integrator.solver == "ros34pw2":
        return (0.4, 0.3, 0.0)
    return (0.3, 0.4, 0.0) if integrator.implicit else (0.0, 1.0, 0.0)


def solve_settings(integrator: Integrator) -> SolveSettings:
    """The `SolveSettings` of an (already validated) `Integrator`."""
    tolerances = integrator.stepsize_controller is None
    rtol = DEFAULT_RTOL if integrator.rtol is None else integrator.rtol
    atol = 1e-3 * rtol if integrator.atol is None else integrator.atol
    pid = integrator.pid
    if pid is None:
        pid = default_pid(integrator)
    return SolveSettings(
        solver=make_solver(integrator.solver, integrator.jacobian), adjoint=integrator.adjoint,
        max_steps=integrator.max_steps, rtol=_array(rtol) if tolerances else None,
        atol=_array(atol) if tolerances else None, pid=_array(pid) if tolerances else None,
        dt0=_array(integrator.dt0), dtmax=_array(integrator.dtmax),
        controller=integrator.stepsize_controller)


def step_size_controller(settings: SolveSettings, jump_ts) -> diffrax.AbstractStepSizeController:
    """The PID controller of the settings (or the user's controller), clipped onto the jump
    times `jump_ts` (s, or None) of the tension profile."""
    controller = settings.controller
    if controller is None:
        pid = settings.pid
        controller = diffrax.PIDController(rtol=settings.rtol, atol=settings.atol,
                                           pcoeff=pid[0], icoeff=pid[1], dcoeff=pid[2],
                                           dtmax=settings.dtmax)
    adaptive = isinstance(controller, diffrax.AbstractAdaptiveStepSizeController) and not \
        isinstance(controller, diffrax.ClipStepSizeController)
    if jump_ts is not None and adaptive:
        controller = diffrax.ClipStepSizeController(controller, jump_ts=jump_ts)
    return controller


def integrate(robot, profile, model, y0, ts, jump_ts, settings: SolveSettings,
              progress: bool = False) -> diffrax.Solution:
    """Integrate the scaled state from `y0` at ts[0] to ts[-1], saved at `ts` (s).

    `args` of the vector field are (robot, profile, model); `throw=False`: a failure is in
    `Solution.result` (and the unreached `ys` are not finite).
    """
    return diffrax.diffeqsolve(
        diffrax.ODETerm(vector_field), settings.solver, ts[0], ts[-1], settings.dt0, y0,
        args=(robot, profile, model), saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=step_size_controller(settings, jump_ts),
        max_steps=settings.max_steps, adjoint=settings.adjoint, throw=False,
        progress_meter=StderrProgressMeter(minimum_increase=0.1) if progress else
        diffrax.NoProgressMeter(),
    )
