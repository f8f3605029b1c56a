"""How the dynamics are integrated, as an `eqx.Module` in the manner of diffrax/optimistix:
`Integrator` (solver, tolerances or a step-size controller, first and largest step, step
budget, adjoint). What is integrated is a `ModelOptions` (friction law, damping, friction
iterations, energy bookkeeping, external load), defined with the model in `cr_jax._model`
because Kane's terms take it too. `simulate`, `tip_trajectory_fn` and `cr-jax simulate` take
them as `model=` and `integrator=`.

The friction of the dynamics is a friction *law* (`ModelOptions(friction=...)`: how the belt
friction depends on the sliding rate), not the friction *bound* of the statics
(`solve_statics(friction_bound="loading" | "unloading" | "none" | s)`).
"""

from __future__ import annotations

import math
from typing import Literal

import diffrax
import equinox as eqx
import numpy as np

from .._validation import check_positive_int
from ._rosenbrock import KaneRosenbrock

SOLVERS = {
    "dopri5": diffrax.Dopri5,
    "dopri8": diffrax.Dopri8,
    "kvaerno3": diffrax.Kvaerno3,
    "kvaerno4": diffrax.Kvaerno4,
    "kvaerno5": diffrax.Kvaerno5,
    "ros34pw2": KaneRosenbrock,
    "tsit5": diffrax.Tsit5,
}
IMPLICIT = ("kvaerno3", "kvaerno4", "kvaerno5")
DEFAULT_SOLVER = "tsit5"
#: Relative tolerance when `Integrator.rtol` is None (and no step-size controller is given).
DEFAULT_RTOL = 1e-6
JACOBIANS = ("approximate", "exact")

#: First step (s) of `tip_trajectory_fn`. diffrax's automatic first step tries ~10 ms, whose
#: rejected Tsit5 stages reach states of ~1e20 rad where the vector field is NaN: harmless for
#: the solution (the step is rejected), but reverse mode multiplies the zero cotangent of the
#: rejected step by those NaN partials (0 * NaN). A small first step (the controller grows it
#: by up to 10x per step) avoids that.
DERIVATIVE_DT0 = 1e-5
#: Largest step (s) of `tip_trajectory_fn`. The step-size controller watches the error of the
#: state only, not of its derivatives: where the state rests (e.g. a zero-amplitude step from
#: the equilibrium) it lets the step grow far past what the derivative (tangent/adjoint)
#: equations resolve, and the derivatives come out wrong by ~0.1-1 %. 1e-4 s resolves the
#: friction band (rates ~2e4 1/s) and the fastest modes of the paper's robot.
DERIVATIVE_DTMAX = 1e-4


def _is_real(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(
        x, (bool, np.bool_))


def _check_positive(name: str, value, *, upper: float | None = None) -> None:
    """`value` is None or a finite real number in (0, upper)."""
    if value is None:
        return
    if not (_is_real(value) and math.isfinite(value) and value > 0
            and (upper is None or value < upper)):
        bound = f"in (0, {upper:g})" if upper is not None else "> 0"
        raise ValueError(f"{name} must be a number {bound} or None, got {value!r}")


def _adjoint(adjoint):
    return diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint


def _pid(pid):
    if pid is None:
        return None
    try:
        gains = tuple(float(g) for g in pid)
    except (TypeError, ValueError):
        gains = ()
    if len(gains) != 3 or not all(math.isfinite(g) for g in gains):
        raise ValueError(f"pid must be (pcoeff, icoeff, dcoeff), three finite numbers, or None; "
                         f"got {pid!r}")
    return gains


class Integrator(eqx.Module):
    """How the equations of motion are integrated (diffrax settings).

    **Arguments:**
    - `solver`: a name in `SOLVERS` (explicit: "tsit5" — the default, "dopri5", "dopri8";
      implicit: "kvaerno3/4/5", for stiffer friction or robots; linearly implicit: "ros34pw2",
      the Rosenbrock-W method `KaneRosenbrock`, not limited by the stiffness of the friction
      band and the damping, also with a fixed step) or a diffrax solver instance.
    - `jacobian`: Newton matrix of the implicit solvers named by `solver`: "approximate"
      (analytic stiff terms, see `KaneChord`) or "exact" (diffrax's forward-mode Jacobian:
      slow to run and compile).
    - `rtol` (default 1e-6), `atol` (rad, rad/s; default 1e-3·rtol): step-size control on the
      radian-scaled state; `pid` = (pcoeff, icoeff, dcoeff) of the PID controller (default
      (0.3, 0.4, 0) for implicit solvers, (0.4, 0.3, 0) for "ros34pw2", (0, 1, 0) otherwise).
    - `stepsize_controller`: a diffrax step-size controller used instead of the PID controller
      of `rtol`/`atol`/`pid`/`dtmax` (give one or the other); the jump times of the tension
      profile are added to an adaptive one.
    - `dt0`: first step (s; None: diffrax's automatic choice); `dtmax`: largest step (s; None:
      unbounded); `max_steps`: the step budget (per profile of a batch).
    - `adjoint`: how derivatives pass through the solve: None = diffrax's
      `RecursiveCheckpointAdjoint()` (reverse mode: `jax.grad`/`jacrev`);
      `diffrax.ForwardMode()` for `jax.jacfwd`/`jvp`.

    The numbers are traced in the compiled solve: changing them does not recompile.
    """

    solver: str | diffrax.AbstractSolver = DEFAULT_SOLVER
    jacobian: Literal["approximate", "exact"] = eqx.field(static=True, default="approximate")
    rtol: float | None = None
    atol: float | None = None
    pid: tuple[float, float, float] | None = eqx.field(default=None, converter=_pid)
    stepsize_controller: diffrax.AbstractStepSizeController | None = None
    dt0: float | None = None
    dtmax: float | None = None
    max_steps: int = eqx.field(static=True, default=200_000)
    adjoint: diffrax.AbstractAdjoint = eqx.field(default=diffrax.RecursiveCheckpointAdjoint(),
                                                 converter=_adjoint)

    def __check_init__(self):
        if not isinstance(self.solver, diffrax.AbstractSolver) and self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {sorted(SOLVERS)} or a diffrax solver, "
                             f"got {self.solver!r}")
        if self.jacobian not in JACOBIANS:
            raise ValueError(f"jacobian must be 'approximate' or 'exact', got {self.jacobian!r}")
        _check_positive("rtol", self.rtol, upper=1.0)
        _check_positive("atol", self.atol)
        _check_positive("dt0", self.dt0)
        _check_positive("dtmax", self.dtmax)
        check_positive_int("max_steps", self.max_steps)
        if not isinstance(self.adjoint, diffrax.AbstractAdjoint):
            raise ValueError(f"adjoint must be a diffrax adjoint (e.g. diffrax.ForwardMode()), "
                             f"got {self.adjoint!r}")
        controller = self.stepsize_controller
        if controller is not None:
            if not isinstance(controller, diffrax.AbstractStepSizeController):
                raise ValueError(f"stepsize_controller must be a diffrax step-size controller, "
                                 f"got {controller!r}")
            both = [n for n in ("rtol", "atol", "pid", "dtmax") if getattr(self, n) is not None]
            if both:
                raise ValueError(f"give {'/'.join(both)} or a stepsize_controller, not both "
                                 "(set them on the controller)")
            if isinstance(controller, diffrax.ConstantStepSize) and self.dt0 is None:
                raise ValueError("a ConstantStepSize controller needs dt0 (the step, s)")

    @property
    def implicit(self) -> bool:
        """True for an implicit (stiff) solver."""
        if isinstance(self.solver, diffrax.AbstractSolver):
            return isinstance(self.solver, diffrax.AbstractImplicitSolver)
        return self.solver in IMPLICIT


#: The default `Integrator` of `tip_trajectory_fn`: a small first step and a largest step that
#: keep derivatives through the solve finite and accurate (see `DERIVATIVE_DT0`,
#: `DERIVATIVE_DTMAX`).
DERIVATIVE_INTEGRATOR = Integrator(dt0=DERIVATIVE_DT0, dtmax=DERIVATIVE_DTMAX)
