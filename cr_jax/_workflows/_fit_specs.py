"""The parameters `fit_parameters` can fit (`FIT_PARAMETERS`), how unknowns u map onto a robot
(log-factors of positive leaves, the offset in mm), and the fit's model: residuals and exact
Jacobian columns from the shared derivative kernel of `_derivatives.py`."""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._io import Measurements
from .._model import Robot
from .._statics import StaticsSolver
from ._derivatives import derivative_kernel


@dataclasses.dataclass(frozen=True)
class ParameterSpec:
    """One fitted unknown: the robot leaf it scales (None: the offset), its unit, and its kind:
    "scale" (all entries by one factor), "entry" (entry `index`) or "offset" (axis `index`)."""

    leaf: str | None
    unit: str
    kind: str
    index: int | None = None


#: Names accepted by `fit_parameters(params=...)`.
FIT_PARAMETERS = {
    "E": "Young's modulus of every subsegment, one common factor (Pa; reported as the mean)",
    "EJ": "bending stiffness E*Jxx, one common factor (N m^2; Jxx fixed, E fitted)",
    "E_segments": "Young's modulus per subsegment (names E1..EN, Pa)",
    "G": "shear modulus of every subsegment, one common factor (Pa)",
    "G_segments": "shear modulus per subsegment (names G1..GN, Pa)",
    "mu": "cable-disk friction coefficient (1)",
    "hole_radius": "radius of every cable hole, one common factor (m; reported as the mean)",
    "mass": "mass of every disk, one common factor (kg; reported as the mean)",
    "offset": "base-frame offset of the measured positions (offset_x/y/z, m)",
}
#: Parameters fitted as one common factor of a robot leaf: name -> (leaf, unit).
_SCALED = {"E": ("youngs_modulus", "Pa"), "EJ": ("youngs_modulus", "N m^2"),
           "G": ("shear_modulus", "Pa"), "mu": ("friction_coefficient", "1"),
           "hole_radius": ("hole_radius", "m"), "mass": ("disk_mass", "kg")}
#: Parameters fitted entry by entry (one unknown per subsegment): name -> leaf.
_PER_SEGMENT = {"E_segments": "youngs_modulus", "G_segments": "shear_modulus"}
#: Parameters of which at most one may be chosen (they scale the same leaf).
_EXCLUSIVE = ({"E", "EJ", "E_segments"}, {"G", "G_segments"})

OFFSET_SCALE = 1e-3  # the offset is fitted in mm (keeps the unknowns of order one)
#: Bound on the log-factors |u| of the positive parameters: a factor e^50 ~ 5e21 from the start
#: is no estimate (the data do not bound the parameter), and exp overflows at ~709.
MAX_LOG_FACTOR = 50.0


def _chosen(params) -> list[str]:
    if isinstance(params, str):
        params = [p.strip() for p in params.split(",") if p.strip()]
    params = list(params)
    if not params:
        raise ValueError("fit: choose at least one parameter")
    unknown = [p for p in params if p not in FIT_PARAMETERS]
    if unknown:
        raise ValueError(f"fit: unknown parameters {unknown}; choose from {sorted(FIT_PARAMETERS)}")
    if len(set(params)) != len(params):
        raise ValueError(f"fit: repeated parameters in {params}")
    for members in _EXCLUSIVE:
        if len(members & set(params)) > 1:
            raise ValueError(f"fit: choose only one of {sorted(members)}")
    return params


def expand_parameters(params, robot: Robot) -> list[tuple[str, ParameterSpec]]:
    """The unknowns (name, spec) of the chosen `params` (names of `FIT_PARAMETERS`, a list or
    "E,mu"), in order; a bad choice or a starting value <= 0 raises `ValueError`."""
    specs = []
    for p in _chosen(params):
        if p in _SCALED:
            specs.append((p, ParameterSpec(*_SCALED[p], "scale")))
        elif p in _PER_SEGMENT:
            specs += [(f"{p[0]}{i + 1}", ParameterSpec(_PER_SEGMENT[p], "Pa", "entry", i))
                      for i in range(robot.n_disks)]
        else:  # "offset"
            specs += [(f"offset_{a}", ParameterSpec(None, "m", "offset", i))
                      for i, a in enumerate("xyz")]
    for name, spec in specs:
        if spec.leaf is not None:
            v = np.asarray(getattr(robot, spec.leaf))
            v = v if spec.index is None else v[spec.index]
            if np.any(v <= 0):
                raise ValueError(f"fit: the starting value of {name} must be > 0 (it is fitted "
                                 f"on a log scale), got {v}")
    return specs


def reported_value(robot: Robot, name: str, spec: ParameterSpec) -> float:
    """The physical value reported for a parameter of `robot`."""
    if spec.kind == "offset":
        raise AssertionError
    v = np.asarray(getattr(robot, spec.leaf), dtype=np.float64)
    if spec.kind == "entry":
        return float(v[spec.index])
    if name == "EJ":
        return float(np.mean(v * np.asarray(robot.area_moment)))
    return float(np.mean(v))


def log_factor_mask(specs) -> np.ndarray:
    """(P,) bool: which unknowns are log-factors (bounded by `MAX_LOG_FACTOR`), not offsets."""
    return np.array([spec.kind != "offset" for _, spec in specs])


def bounded_step(specs, u: np.ndarray, step: np.ndarray) -> np.ndarray:
    """`step` cut so that every log-factor of u + step stays within ±`MAX_LOG_FACTOR` (the
    entries that stay inside are left bit for bit)."""
    trial = u + step
    over = log_factor_mask(specs) & (np.abs(trial) > MAX_LOG_FACTOR)
    if not over.any():
        return step
    return np.where(over, np.sign(trial) * MAX_LOG_FACTOR - u, step)


def at_bound(specs, u: np.ndarray) -> list[str]:
    """Names of the log-factors of u at their bound ±`MAX_LOG_FACTOR`."""
    hit = log_factor_mask(specs) & (np.abs(u) >= MAX_LOG_FACTOR * (1.0 - 1e-12))
    return [name for (name, _), h in zip(specs, hit) if h]


def apply_unknowns(robot: Robot, specs, u: np.ndarray):
    """Robot and offset (3,) m for unknowns u (log-factors relative to `robot`, each within
    ±`MAX_LOG_FACTOR`, else a `ValueError`; offset in mm)."""
    outside = log_factor_mask(specs) & ~(np.abs(u) <= MAX_LOG_FACTOR)
    if outside.any():
        raise ValueError(f"fit: log-factors {u[outside].tolist()} outside ±{MAX_LOG_FACTOR:g}")
    leaves = {}
    offset = np.zeros(3)
    for (_, spec), uk in zip(specs, u):
        if spec.kind == "offset":
            offset[spec.index] = OFFSET_SCALE * uk
            continue
        base = leaves.get(spec.leaf, np.asarray(getattr(robot, spec.leaf), dtype=np.float64))
        factor = np.ones_like(base)
        if spec.kind == "scale":
            factor = factor * math.exp(uk)
        else:
            factor[spec.index] = math.exp(uk)
        leaves[spec.leaf] = base * factor
    out = robot
    for leaf, value in leaves.items():
        out = eqx.tree_at(lambda r, leaf=leaf: getattr(r, leaf), out, jnp.asarray(value))
    return out, offset


def jacobian_columns(robot: Robot, specs, kernel, disk_index):
    """Jacobian columns (S, D, 3, P) of the predicted positions w.r.t. the unknowns u."""
    cols = []
    for _, spec in specs:
        if spec.kind == "offset":
            col = np.zeros(kernel.positions["tensions"].shape[:1] + (len(disk_index), 3))
            col[..., spec.index] = OFFSET_SCALE
            cols.append(col)
            continue
        d = np.asarray(kernel.positions[spec.leaf])[:, disk_index]  # (S, D, 3, *leaf_shape)
        value = np.asarray(getattr(robot, spec.leaf), dtype=np.float64)
        if spec.kind == "scale":
            col = d * value if value.ndim == 0 else np.sum(d * value, axis=-1)
        else:
            col = d[..., spec.index] * value[spec.index]
        cols.append(col)
    return np.stack(cols, axis=-1)


class FitModel:
    """The fit's model: for unknowns u (P,), `model(u)` gives the residuals (S, D, 3) m, their
    Jacobian (S, D, 3, P), which samples converged (S,), the robot and the offset (3,) m
    (host-side; counts its `evaluations`). `s` holds each sample's friction bound."""

    def __init__(self, robot, data: Measurements, specs, friction_iterations,
                 solver: StaticsSolver):
        self.robot, self.data, self.specs = robot, data, specs
        self.iterations, self.solver = friction_iterations, solver
        self.disk_index = np.asarray(data.disks) - 1
        shape = (robot.n_disks - 1, robot.n_cables)
        self.s = np.broadcast_to(np.asarray(data.friction, dtype=np.float64)[:, None, None],
                                 (data.n_samples, *shape))
        self.evaluations = 0

    def __call__(self, u):
        robot, offset = apply_unknowns(self.robot, self.specs, np.asarray(u, dtype=np.float64))
        out = derivative_kernel(robot, self.data.tensions, self.s, self.iterations,
                                solver=self.solver)
        self.evaluations += 1
        pos = np.asarray(out.solution.disk_positions)[:, self.disk_index] + offset
        res = pos - self.data.positions
        jac = jacobian_columns(robot, self.specs, out, self.disk_index)
        ok = np.asarray(out.solution.status) == 0
        return res, jac, ok, robot, offset
