"""Everything of cr_jax that relies on diffrax's private structures, in one place.

diffrax (pinned >=0.7.2,<0.8 in pyproject.toml) does not document these; a diffrax upgrade may
change them, and `check_compatibility` (run by tests/test_dynamics.py, public as
`KaneChord.check_diffrax`) then fails with a message naming the diffrax version:

- `diffrax._root_finder._verychord._VeryChordState`: the state of `VeryChord`, which
  `KaneChord.init` builds itself (with its own Newton matrix) — `chord_state`;
- the layout of the `args` tuple that diffrax's implicit Runge–Kutta step hands to the root
  finder for the stage equations (its `_implicit_relation_f` / `_implicit_relation_k`) —
  `stage_equation`;
- the bar hooks `_init_bar` / `_step_bar` / `_close_bar` of `diffrax.TextProgressMeter`,
  overridden to print to stderr — `StderrProgressMeter`.

`result_code` turns a `diffrax.RESULTS` item into cr_jax's own status code (`RESULTS`) by
public comparisons only.

Where a structure is not recognised at run time, `KaneChord` falls back to diffrax's own
`VeryChord` (exact Jacobian: correct, only slower), so a user is never given wrong numbers.
"""

from __future__ import annotations

import dataclasses
import sys
from typing import NamedTuple

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._status import CODES

try:  # private; `None` makes KaneChord fall back to VeryChord's exact Newton matrix.
    from diffrax._root_finder._verychord import _VeryChordState as VeryChordState
except ImportError:  # pragma: no cover
    VeryChordState = None

#: The fields of `_VeryChordState` that `chord_state` sets and `KaneChord.terminate` reads.
CHORD_STATE_FIELDS = ("linear_state", "diff", "diffsize", "diffsize_prev", "result", "step")
#: Length of the root-finding `args` of a stage equation in f-space and in k-space.
F_SPACE_ARGS = 8
K_SPACE_ARGS = 7


class StageEquation(NamedTuple):
    """A stage equation r(x) = x − F(ti, yi_partial + diagonal · increment(x)) · [control] of an
    implicit Runge–Kutta step, x being the stage's f (f-space) or k = Δt f (k-space)."""

    diagonal: jax.Array
    ti: jax.Array
    yi_partial: jax.Array
    ode_args: object
    control: jax.Array
    increment: jax.Array  # the state increment per unit `diagonal` at the point x


def stage_equation(args, x) -> StageEquation | None:
    """The stage data in diffrax's root-finding `args` at the iterate `x`, or None if `args`
    do not have a layout this adapter knows."""
    if isinstance(args, tuple) and len(args) == F_SPACE_ARGS:
        _, diagonal, _, prod, ti, yi_partial, ode_args, control = args
        return StageEquation(diagonal, ti, yi_partial, ode_args, control, prod(x, control))
    if isinstance(args, tuple) and len(args) == K_SPACE_ARGS:
        _, diagonal, _, ti, yi_partial, ode_args, control = args
        return StageEquation(diagonal, ti, yi_partial, ode_args, control, x)
    return None


def chord_state(linear_state, y: jax.Array):
    """A fresh `VeryChord` state around a given (operator, linear-solver state)."""
    return VeryChordState(
        linear_state=linear_state,
        diff=jnp.full(y.shape, jnp.inf, y.dtype),
        diffsize=jnp.array(jnp.inf, dtype=y.dtype),
        diffsize_prev=jnp.array(1.0, dtype=y.dtype),
        result=optx.RESULTS.successful,
        step=jnp.array(0),
    )


def result_code(result) -> jax.Array:
    """The `RESULTS` code of an integration's `diffrax.RESULTS` item: successful, step limit
    reached, else integration failed (diffrax's own message says why)."""
    ok = result == diffrax.RESULTS.successful
    budget = result == diffrax.RESULTS.max_steps_reached
    return jnp.where(ok, CODES["successful"], jnp.where(
        budget, CODES["max_steps_reached"], CODES["integration_failed"])).astype(jnp.int32)


class StderrProgressMeter(diffrax.TextProgressMeter):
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


def _fail(what: str) -> None:
    raise RuntimeError(
        f"diffrax {diffrax.__version__} changed {what}, on which cr_jax relies (see "
        "cr_jax/_dynamics/_diffrax_adapter.py); KaneChord would fall back to the slow exact "
        "Jacobian: update the adapter or pin diffrax to a tested version (0.7.2)")


def _check_stage_equations() -> None:
    """diffrax's stage residuals, evaluated on known data laid out as `stage_equation`
    reads it, equal the residual it reconstructs."""
    from diffrax._solver.runge_kutta import _implicit_relation_f, _implicit_relation_k

    def vf(t, y, args):
        return args * y + t

    x, yi, diag, t, a, dt = jnp.array([0.3, -0.2]), jnp.array([1.0, 2.0]), 0.25, 0.5, 3.0, 0.1
    f_args = (0, diag, vf, lambda f, c: f * c, t, yi, a, dt)
    k_args = (0, diag, lambda t_, y_, a_, c: vf(t_, y_, a_) * c, t, yi, a, dt)
    for name, relation, args, scale in (("_implicit_relation_f", _implicit_relation_f, f_args, 1),
                                        ("_implicit_relation_k", _implicit_relation_k, k_args, dt)):
        eq = stage_equation(args, x)
        if eq is None:
            _fail(f"the argument tuple of {name}")
        expected = x - scale * vf(eq.ti, eq.yi_partial + eq.diagonal * eq.increment, eq.ode_args)
        if not np.allclose(np.asarray(relation(x, args)), np.asarray(expected), rtol=1e-14,
                           atol=1e-14):
            _fail(f"the argument layout of {name}")


def _check_solver_passes_stage_arguments() -> None:
    """An implicit diffrax solver hands its root finder arguments that `stage_equation`
    reads (traced only, nothing is compiled)."""
    seen: list[bool] = []

    class Probe(diffrax.VeryChord):
        def init(self, fn, y, args, options, f_struct, aux_struct, tags):
            seen.append(stage_equation(args, y) is not None)
            return super().init(fn, y, args, options, f_struct, aux_struct, tags)

    root_finder = diffrax.with_stepsize_controller_tols(Probe)()
    jax.eval_shape(lambda y0: diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, args: -y), diffrax.Kvaerno3(root_finder=root_finder), 0.0,
        1.0, 0.1, y0, stepsize_controller=diffrax.PIDController(rtol=1e-3, atol=1e-6),
        max_steps=4).ys, jnp.ones(2))
    if not seen or not all(seen):
        _fail("the arguments its implicit Runge-Kutta step passes to the root finder")


def check_compatibility() -> None:
    """Raise `RuntimeError` (naming the diffrax version) if the diffrax internals this module
    relies on are not as expected."""
    if VeryChordState is None:
        _fail("diffrax._root_finder._verychord._VeryChordState (it is gone)")
    names = tuple(f.name for f in dataclasses.fields(VeryChordState))
    if names != CHORD_STATE_FIELDS:
        _fail(f"the fields of _VeryChordState ({names}, expected {CHORD_STATE_FIELDS})")
    for hook in ("_init_bar", "_step_bar", "_close_bar"):
        if not callable(getattr(diffrax.TextProgressMeter, hook, None)):
            _fail(f"diffrax.TextProgressMeter.{hook}")
    _check_stage_equations()
    _check_solver_passes_stage_arguments()
