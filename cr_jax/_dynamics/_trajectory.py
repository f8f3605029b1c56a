"""Derivatives through the dynamics: `tip_trajectory_fn(robot, inputs, times, wrt=...)` ->
`(fn, params)`.

`fn(params) -> (T, 3)` gives the disk (default tip) positions at the output times as a pure
function of a dict of profile fields (e.g. "values" of a `StepTension`, the samples of a
`SampledTension`) and Robot leaves (e.g. "youngs_modulus"); `params` holds their current
values. It works under `jax.jit`, `jax.grad`, `jax.jacrev`, `jax.jacfwd`, `jax.vmap` and their
compositions. Derivatives pass through diffrax: reverse mode (grad/jacrev/vjp) with the default
`RecursiveCheckpointAdjoint`, forward mode (jacfwd/jvp) with
`Integrator(adjoint=diffrax.ForwardMode())`. They are the derivatives of the discretised
solution at its step sequence (diffrax holds the step sizes fixed), equal to those of the exact
solution to the order of the tolerances as long as the steps also resolve the derivative
equations: the controller only watches the state, so from a state at rest it would take steps
far too long for them, hence the default largest step `DERIVATIVE_DTMAX` = 0.1 ms (and a small
first step `DERIVATIVE_DT0` against NaN from the automatic first step): the default
`Integrator` here is `DERIVATIVE_INTEGRATOR`. With the "equilibrium" start the derivative of
the initial equilibrium (implicit, through `solve_statics`) is included when Robot leaves are
varied.

Recipe, gradient of the tip x at t = T with respect to the step amplitudes and E:

    fn, p = tip_trajectory_fn(robot, StepTension([5., 0, 0]), 0.05,
                              wrt=("values", "youngs_modulus"),
                              model=ModelOptions(friction="smooth"))

A displacement drive is the same with a displacement profile (`StepDisplacement`, ...), or
`Displacements(profile, pretension=...)`; then the tendon compliance is a robot leaf too.
    g = jax.jit(jax.grad(lambda p: fn(p)[-1, 0]))(p)  # {"values": (3,), "youngs_modulus": (N,)}

The default friction law "sat" clips the sliding rate (a kink): derivatives exist almost
everywhere but jump where a contact enters or leaves saturation; "smooth" (C¹) or frictionless
models give smooth derivatives.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model import ModelOptions, Robot, forward_kinematics
from .._statics import pretension_argument, rest_lengths
from .._validation import any_tracer
from ._options import DERIVATIVE_INTEGRATOR, Integrator
from ._profiles import DISPLACEMENT, InputProfile
from ._setup import (
    checked_profile,
    initial_state,
    initial_traceable,
    initial_vector,
    jump_times_between,
    prepare,
)
from ._simulate import input_kind
from ._single import check_below_rest, check_extensible, start_state, tendon_rest_lengths
from ._solve import integrate
from ._state import unpack_state
from ._tendon import DisplacementDrive


def _array_fields(tree) -> list[str]:
    return [f for f in getattr(tree, "__dataclass_fields__", {})
            if eqx.is_array(getattr(tree, f))]


def _parameters(robot: Robot, template: InputProfile, wrt, initial):
    """The names in `wrt` split into profile fields and robot leaves, their current values,
    and the initial state if "q0"/"qd0" are among them (else None)."""
    wrt = (wrt,) if isinstance(wrt, str) else tuple(wrt)
    if not wrt:
        raise ValueError("wrt: name at least one parameter")
    prof_fields, robot_fields = _array_fields(template), _array_fields(robot)
    start = initial_state(robot, initial) if "q0" in wrt or "qd0" in wrt else None
    params = {}
    for name in wrt:
        if name in ("q0", "qd0"):
            params[name] = jnp.asarray(start[name == "qd0"])
        elif name in prof_fields:
            params[name] = jnp.asarray(getattr(template, name))
        elif name in robot_fields:
            params[name] = jnp.asarray(getattr(robot, name))
        else:
            raise ValueError(f"wrt: unknown parameter {name!r}; profile fields: {prof_fields}, "
                             f"robot leaves: {robot_fields}, or q0 / qd0 (initial state)")
    p_names = tuple(n for n in wrt if n in prof_fields)
    r_names = tuple(n for n in wrt if n in robot_fields)
    return wrt, p_names, r_names, params, start


def _replace(tree, names, p):
    if not names:
        return tree
    return eqx.tree_at(lambda x: [getattr(x, n) for n in names], tree,
                       [jnp.asarray(p[n], jnp.float64) for n in names])


def tip_trajectory_fn(
    robot: Robot,
    inputs,
    times,
    *,
    sample_rate: float = 1000.0,
    wrt=("values",),
    disk: int | None = None,
    initial="equilibrium",
    model: ModelOptions | None = None,
    integrator: Integrator | None = None,
):
    """A differentiable function of the trajectory: `(fn, params)` with `fn(params) -> (T, 3)`
    positions (m, base frame) of disk `disk` (1-based; default the tip) at the output times.

    **Arguments:**
    - `inputs`: the input whose fields are varied, as in `simulate` (one run): a tension or
      displacement profile, `Tensions(...)` / `Displacements(profile, pretension=...)`, or
      constant values (C,) (tensions); checked like there (its values at the output times,
      not those later passed to `fn`).
    - `wrt`: names of the parameters `fn` takes, in a dict: fields of the profile ("values",
      "before" of a `StepTension`; "values" (K, C) of a `SampledTension`; ...) and/or array
      leaves of the Robot ("youngs_modulus", "shear_modulus", "friction_coefficient",
      "bending_damping", "disk_mass", "tendon_compliance", ...) and/or "q0", "qd0": the
      initial coordinates and rates (N, 3) (then held fixed: the "equilibrium" start is not
      re-solved for a new robot). `params` holds their current values.
    - `times`, `sample_rate`, `initial`, `model`: as in `simulate`; the energy bookkeeping is
      always off here (not needed).
    - `integrator`: default `DERIVATIVE_INTEGRATOR`, i.e. `Integrator(dt0=DERIVATIVE_DT0,
      dtmax=DERIVATIVE_DTMAX)`: the small first step keeps NaN out of reverse-mode
      derivatives, the largest step keeps derivatives from states at rest accurate. Its
      `adjoint`: None (reverse mode, for grad/jacrev/vjp) or `diffrax.ForwardMode()` (for
      jacfwd/jvp).

    `fn` is pure: use it under `jax.jit`, `grad`, `jacrev`, `jacfwd` (with ForwardMode), `vmap`
    (e.g. over a batch of amplitudes) and compositions. Samples the solver did not reach are
    NaN in the value (check it; its derivative is then zero, not NaN).
    """
    prep = prepare("tip_trajectory_fn", robot, times, sample_rate, model, integrator,
                   default_integrator=DERIVATIVE_INTEGRATOR)
    model = dataclasses.replace(prep.model, energy=False)
    kind, values, pretension = input_kind(inputs)
    displaced = kind == DISPLACEMENT
    if displaced:
        check_extensible(robot, "tip_trajectory_fn")
        rest = tendon_rest_lengths(robot, pretension)
    template = checked_profile(robot, values, prep.times, kind.quantity, kind)
    if displaced:
        check_below_rest(jax.vmap(template)(prep.times)[None], prep.times, rest)
    wrt, p_names, r_names, params, start = _parameters(robot, template, wrt, initial)
    if disk is None:
        disk = robot.n_disks
    if isinstance(disk, bool) or not isinstance(disk, (int, np.integer)) or not (
            1 <= disk <= robot.n_disks):
        raise ValueError(f"disk must be in 1..{robot.n_disks}, got {disk!r}")
    jump_ts = jump_times_between(template.jump_times, prep.t0, prep.t1)

    def begin(rob):
        if displaced:
            return start_state(rob, initial, pretension)[:2]
        return initial_traceable(rob, initial)

    if start is None and not r_names and not any_tracer(initial):
        start = begin(robot)  # eager once: no statics solve inside fn
    index = int(disk)  # rows of `forward_kinematics(...).positions`: 0 is the base

    def fn(p):
        missing = set(wrt) - set(p)
        if missing:
            raise ValueError(f"fn: params lacks {sorted(missing)} (expected keys {list(wrt)})")
        prof, rob = _replace(template, p_names, p), _replace(robot, r_names, p)
        q0, qd0 = start if start is not None else begin(rob)
        q0 = jnp.asarray(p["q0"], jnp.float64) if "q0" in p else q0
        qd0 = jnp.asarray(p["qd0"], jnp.float64) if "qd0" in p else qd0
        y0 = initial_vector(rob, q0, qd0, model)
        drive = DisplacementDrive(displacements=prof, rest_lengths=rest_lengths(
            rob, pretension_argument(rob, pretension))) if displaced else prof
        sol = integrate(rob, drive, model, y0, prep.times, jump_ts, prep.settings)
        reached = jnp.all(jnp.isfinite(sol.ys), axis=-1)
        ys = jnp.where(reached[:, None], sol.ys, y0)
        positions = jax.vmap(lambda y: forward_kinematics(
            unpack_state(rob, y)[0], rob.segment_length).positions[index])(ys)
        return jnp.where(reached[:, None], positions, jnp.nan)

    return fn, params
