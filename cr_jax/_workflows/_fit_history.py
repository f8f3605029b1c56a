"""The identification's kernel for a tension history (`FitOptions(history=True)`): the
measurement rows are one quasi-static sequence (e.g. loading then unloading), solved by
`solve_statics_history` (Newton per row in (q, ζ), the "stiction" law's memory carried from
row to row in one `lax.scan`), and differentiated by forward mode through it.

`jax.jacfwd` goes through the scan: each row's derivative is implicit (one linear solve with
the row's Jacobian, `solve_statics_history`), row 0 is `solve_statics` (implicit derivatives).
The whole kernel is one compiled program (eager jacfwd would compile every small operation
outside the scan on its own). Only the fitted leaves are differentiated (the tangents cost
one forward pass each)."""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import numpy as np

from .._model import Robot
from .._statics import solve_statics_history
from .._validation import check_tension_batch


class HistoryKernelSolution(NamedTuple):
    """The rows' disk positions (K, N, 3) m and status (K,) (0 converged, 1 not)."""

    disk_positions: np.ndarray
    status: np.ndarray


class HistoryDerivatives(NamedTuple):
    """`solution` and `positions[leaf]` (K, N, 3, *leaf_shape): the kernel output, as
    `ParameterJacobian` has it for independent equilibria."""

    solution: HistoryKernelSolution
    positions: dict


@eqx.filter_jit
def _positions_and_derivatives(robot: Robot, tensions, initial_friction, names: tuple):
    """(disk positions (K, N, 3), converged (K,), their derivatives w.r.t. the leaves `names`),
    one compiled program (the leaves' values are traced: a fit's iterations reuse it)."""

    def positions(values):
        r = eqx.tree_at(lambda x: [getattr(x, n) for n in names], robot, list(values))
        out = solve_statics_history(r, tensions, initial_friction=initial_friction)
        return out.disk_positions, (out.disk_positions, out.success)

    values = [getattr(robot, n) for n in names]
    if not names:
        _, (pos, converged) = positions(values)
        return pos, converged, []
    # jacfwd's has_aux gives the primal from the same forward pass as the tangents.
    d_pos, (pos, converged) = jax.jacfwd(positions, has_aux=True)(values)
    return pos, converged, d_pos


def history_derivative_kernel(robot: Robot, tensions, initial_friction, leaves=()
                              ) -> HistoryDerivatives:
    """Disk positions along the tension sequence `tensions` (K, C) N (rows in the order they
    were applied) and their derivatives with respect to the robot leaves `leaves` (names,
    e.g. "friction_coefficient", "presliding_length", "stick_fraction"); `initial_friction` is
    the first row's friction factor (as `solve_statics_history`)."""
    names = tuple(leaves)
    t = check_tension_batch(robot, tensions)
    pos, converged, d_pos = _positions_and_derivatives(robot, t, initial_friction, names)
    status = np.where(np.asarray(converged), 0, 1)
    return HistoryDerivatives(HistoryKernelSolution(np.asarray(pos), status),
                              {n: np.asarray(d) for n, d in zip(names, d_pos)})
