"""The fit's model (`FitModel`): for unknowns u, the predicted marker positions (in the
measurement frame) and, with displacement data and measured tensions, the predicted tensions,
with their exact Jacobian, from one derivative kernel per evaluation:

- tension inputs: `derivative_kernel` (the tension solve's implicit derivatives);
- displacement inputs: `displacement_derivative_kernel` (those of the displacement solve);
- a tension history (`history=True`): `history_derivative_kernel` (the friction state carried
  along the rows, `solve_statics_history`).

The least-squares rows (`FitModel.__call__`) are the position residuals of the present
markers (m) and, with measured tensions, one row per tension, (T_model − T_meas) x
`tension_weight` (m/N: a tension error of one tension noise counts as one position noise),
each scaled by the square root of its robust weight (`marker_weights`, `tension_weights`; 1
for the l2 loss); a missing marker's rows are 0.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._io import Measurements
from .._statics import StaticsSolver
from ._derivatives import derivative_kernel
from ._displacement_jacobian import displacement_derivative_kernel
from ._fit_history import history_derivative_kernel
from ._fit_registration import Frame
from ._fit_specs import Unknowns, apply_unknowns, parameter_columns


class Prediction(NamedTuple):
    """One evaluation: `positions` (S, D, 3) m in the measurement frame and their Jacobian
    `positions_jac` (S, D, 3, P); `base` (S, D, 3) m the same in the base frame; `tensions`
    (S, C) N and `tensions_jac` (S, C, P) (None without measured tensions as data); `ok` (S,)
    converged; the `unknowns` and the `frame`."""

    positions: np.ndarray
    positions_jac: np.ndarray
    base: np.ndarray
    tensions: np.ndarray | None
    tensions_jac: np.ndarray | None
    ok: np.ndarray
    unknowns: Unknowns
    frame: Frame


class FitModel:
    """The fit's model (module docstring). `model(u)` gives the weighted residual rows (M,),
    their Jacobian (M, P), which samples converged (S,), the robot and the translation (3,) m
    (host-side; counts its kernel `evaluations`; the last kernel output is reused for the same
    u, e.g. when only the weights changed)."""

    def __init__(self, robot, data: Measurements, specs, friction_iterations,
                 solver: StaticsSolver, *, pretension=None, tension_weight: float = 0.0,
                 history: bool = False):
        self.robot, self.data, self.specs = robot, data, specs
        self.iterations, self.solver = friction_iterations, solver
        self.pretension = pretension
        self.history = history
        self.disk_index = np.asarray(data.disks) - 1
        shape = (robot.n_disks - 1, robot.n_cables)
        self.s = np.broadcast_to(np.asarray(data.friction, dtype=np.float64)[:, None, None],
                                 (data.n_samples, *shape))
        self.present = data.present_mask
        # Measured tensions are data (rows) only under displacement control.
        self.tension_data = data.displacements is not None and data.tensions is not None
        self.tension_weight = tension_weight
        self.marker_weights = self.present.astype(np.float64)
        self.tension_weights = (np.ones_like(data.tensions) if self.tension_data else None)
        self.measured = np.where(self.present[..., None], data.positions, 0.0)
        self.start = (np.eye(3), np.zeros(3))
        self.rotated = any(spec.kind == "rotation" for _, spec in specs)
        self.evaluations = 0
        self._last = None

    def _kernel(self, unknowns: Unknowns):
        robot = unknowns.robot
        if self.data.displacements is not None:
            return displacement_derivative_kernel(robot, self.data.displacements, self.s,
                                                  unknowns.pretension, self.iterations,
                                                  self.solver)
        if self.history:
            leaves = dict.fromkeys(spec.leaf for _, spec in self.specs if spec.log_factor)
            return history_derivative_kernel(robot, self.data.tensions,
                                             float(self.data.friction[0]), tuple(leaves))
        return derivative_kernel(robot, self.data.tensions, self.s, self.iterations,
                                 solver=self.solver)

    def predict(self, u) -> Prediction:
        """The `Prediction` at unknowns u (P,)."""
        u = np.asarray(u, dtype=np.float64)
        unknowns = apply_unknowns(self.robot, self.specs, u, self.pretension)
        key = u.tobytes()
        if self._last is not None and self._last[0] == key:
            out = self._last[1]
        else:
            out = self._kernel(unknowns)
            self.evaluations += 1
            self._last = (key, out)
        robot, pre = unknowns.robot, unknowns.pretension
        base = np.asarray(out.solution.disk_positions)[:, self.disk_index]
        cols = parameter_columns(robot, pre, self.specs, out.positions, self.disk_index,
                                 base.shape)
        frame = Frame.at(self.start, unknowns.rotation, unknowns.shift, self.rotated)
        tensions = tensions_jac = None
        if self.tension_data:
            tensions = np.asarray(out.solution.tensions)
            tensions_jac = parameter_columns(robot, pre, self.specs, out.tensions,
                                             slice(None), tensions.shape)
        ok = np.asarray(out.solution.status) == 0
        return Prediction(frame.positions(base), frame.jacobian(base, cols, self.specs), base,
                          tensions, tensions_jac, ok, unknowns, frame)

    def residuals(self, pred: Prediction):
        """Unweighted residuals: positions (S, D, 3) m (0 at missing markers) and tensions
        (S, C) N (or None)."""
        res = np.where(self.present[..., None], pred.positions - self.measured, 0.0)
        if not self.tension_data:
            return res, None
        return res, pred.tensions - self.data.tensions

    def __call__(self, u):
        pred = self.predict(u)
        res, res_t = self.residuals(pred)
        w = np.sqrt(self.marker_weights)[..., None]
        p = pred.positions_jac.shape[-1]
        r, j = (w * res).reshape(-1), (w[..., None] * pred.positions_jac).reshape(-1, p)
        if res_t is not None:
            wt = self.tension_weight * np.sqrt(self.tension_weights)
            r = np.concatenate([r, (wt * res_t).reshape(-1)])
            j = np.concatenate([j, (wt[..., None] * pred.tensions_jac).reshape(-1, p)])
        return r, j, pred.ok, pred.unknowns.robot, pred.frame.translation
