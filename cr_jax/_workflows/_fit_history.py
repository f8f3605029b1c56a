"""The identification's kernel for a tension history (`fit_parameters(..., history=True)`): the
measurement rows are one quasi-static sequence (e.g. loading then unloading), solved by
`solve_statics_history` (Newton per row in (q, ζ), the "stiction" law's memory carried from
row to row in one `lax.scan`), and differentiated by forward mode through it.

`jax.jacfwd` goes through the scan as it is: each row's Newton loop is a `while_loop`, whose
forward-mode derivative is the derivative of the iterates; Newton's iterates converge
quadratically and their tangents with them, so at the converged rows (residual below
`HISTORY_TOLERANCE`, 1e-10) the tangent is the implicit derivative to about that accuracy (no
implicit-derivative wrapper was needed). Row 0 is `solve_statics` (implicit derivatives).
Only the fitted leaves are differentiated (the tangents cost one forward pass each)."""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import numpy as np

from .._model import Robot
from .._statics import solve_statics_history


class HistoryKernelSolution(NamedTuple):
    """The rows' disk positions (K, N, 3) m and status (K,) (0 converged, 1 not)."""

    disk_positions: np.ndarray
    status: np.ndarray


class HistoryDerivatives(NamedTuple):
    """`solution` and `positions[leaf]` (K, N, 3, *leaf_shape): the kernel output, as
    `ParameterJacobian` has it for independent equilibria."""

    solution: HistoryKernelSolution
    positions: dict


def history_derivative_kernel(robot: Robot, tensions, initial_friction, leaves=()
                              ) -> HistoryDerivatives:
    """Disk positions along the tension sequence `tensions` (K, C) N (rows in the order they
    were applied) and their derivatives with respect to the robot leaves `leaves` (names,
    e.g. "friction_coefficient", "presliding_length"); `initial_friction` is the first row's
    friction factor (as `solve_statics_history`)."""
    names = tuple(leaves)
    t = np.asarray(tensions, dtype=np.float64)

    def positions(values):
        r = eqx.tree_at(lambda x: [getattr(x, n) for n in names], robot, list(values))
        out = solve_statics_history(r, t, initial_friction=initial_friction)
        return out.disk_positions, out.converged

    def positions_and_aux(values):
        pos, converged = positions(values)
        return pos, (pos, converged)

    values = [getattr(robot, n) for n in names]
    if not names:
        pos, converged = positions(values)
        return HistoryDerivatives(
            HistoryKernelSolution(np.asarray(pos), np.where(np.asarray(converged), 0, 1)), {})
    # jacfwd's has_aux gives the primal from the same forward pass as the tangents.
    d_pos, (pos, converged) = jax.jacfwd(positions_and_aux, has_aux=True)(values)
    status = np.where(np.asarray(converged), 0, 1)
    return HistoryDerivatives(HistoryKernelSolution(np.asarray(pos), status),
                              {n: np.asarray(d) for n, d in zip(names, d_pos)})
