"""The parameters `fit_parameters` can fit (`FIT_PARAMETERS`), how unknowns u map onto a robot
(log-factors of positive leaves and of the pre-tension, of the margin 1 - r of a fraction r in
[0, 1), the offset or the registration's translation in mm, the registration's rotation vector
in rad), and the Jacobian columns of the
physical parameters from a derivative kernel's output (`parameter_columns`)."""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._model import Robot


@dataclasses.dataclass(frozen=True)
class ParameterSpec:
    """One fitted unknown: the robot leaf it scales (or "pretension"; None: a frame unknown), its
    unit, and its kind: "scale" (all entries by one factor e^(power u)), "entry" (entry `index`),
    "margin" (a fraction r in [0, 1) whose margin 1 - r is scaled by e^(power u)), "offset" or
    "translation" (axis `index`, in mm) or "rotation" (rotation-vector component `index`, rad).
    `lower`, `upper`: the smallest and largest values of the unknown (a fit's steps stop there),
    e.g. where a smooth non-negative map of it is 0 in effect and flat, so that Gauss-Newton
    would step without bound, or where a fraction would leave [0, 1)."""

    leaf: str | None
    unit: str
    kind: str
    index: int | None = None
    power: float = 1.0
    lower: float = -math.inf
    upper: float = math.inf

    @property
    def log_factor(self) -> bool:
        """A log-factor of a robot leaf (or of the pre-tension, or of a fraction's margin)."""
        return self.kind in ("scale", "entry", "margin")

    def value(self, base: np.ndarray, u: float) -> np.ndarray:
        """The leaf at the unknown u from its value `base` at u = 0 (kinds "scale", "margin";
        "entry" scales entry `index` by e^u)."""
        if self.kind == "margin":
            return 1.0 - (1.0 - base) * math.exp(self.power * u)
        if self.kind == "scale":
            return base * math.exp(self.power * u)
        factor = np.ones_like(base)
        factor[self.index] = math.exp(u)
        return base * factor

    def slope(self, value: np.ndarray) -> np.ndarray:
        """d leaf / d u at the leaf's `value` (the entry's for "entry")."""
        if self.kind == "margin":
            return -self.power * (1.0 - value)
        return self.power * value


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
    "tendon_stiffness": "axial stiffness E_t A_t of every cable, one common factor (N; reported "
                        "as the mean; displacement data; the start must be finite)",
    "pretension": "pre-tension of every cable, one common factor (N; reported as the mean; "
                  "displacement data; start from fit_parameters(pretension=...) > 0)",
    "presliding_length": "presliding length δ of the contacts' stiction law (m; history=True "
                         "only)",
    "stick_fraction": "stick fraction r_ba of the contacts' stiction law (1, in [0, 1), fitted "
                      "as log(1 - r_ba); history=True only)",
    "registration": "rigid transform from the base frame to the measurement frame: rotation "
                    "vector rotation_x/y/z (rad) and translation translation_x/y/z (m), "
                    "started from a Kabsch fit of the data",
}
#: Parameters fitted as one common factor of a robot leaf: name -> (leaf, unit).
_SCALED = {"E": ("youngs_modulus", "Pa"), "EJ": ("youngs_modulus", "N m^2"),
           "G": ("shear_modulus", "Pa"), "mu": ("friction_coefficient", "1"),
           "hole_radius": ("hole_radius", "m"), "mass": ("disk_mass", "kg"),
           "pretension": ("pretension", "N"), "presliding_length": ("presliding_length", "m")}
#: The tendon stiffness k = 1/c is fitted as the compliance leaf c scaled by e^(-u).
_INVERSE = {"tendon_stiffness": ("tendon_compliance", "N")}
#: Fractions r in [0, 1) fitted as their margin 1 - r scaled by e^(-u): name -> (leaf, unit).
_FRACTIONS = {"stick_fraction": ("stick_fraction", "1")}
#: The smallest margin 1 - r of a fitted fraction (its unknown's upper bound).
MIN_MARGIN = 1e-6
#: Parameters that only the displacement model has (not leaves of the tension solve).
DISPLACEMENT_ONLY = ("pretension", "tendon_stiffness")
#: Parameters fitted entry by entry (one unknown per subsegment): name -> leaf.
_PER_SEGMENT = {"E_segments": "youngs_modulus", "G_segments": "shear_modulus"}
#: Parameters of which at most one may be chosen (they scale the same leaf).
_EXCLUSIVE = ({"E", "EJ", "E_segments"}, {"G", "G_segments"}, {"offset", "registration"})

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


def _axes(prefix: str, kind: str, unit: str):
    return [(f"{prefix}_{a}", ParameterSpec(None, unit, kind, i)) for i, a in enumerate("xyz")]


def leaf_value(robot: Robot, pretension, leaf: str) -> np.ndarray:
    """The value of a fitted leaf: a robot leaf, or the pre-tension (C,) N."""
    value = pretension if leaf == "pretension" else getattr(robot, leaf)
    return np.asarray(value, dtype=np.float64)


def expand_parameters(params, robot: Robot, pretension=None) -> list[tuple[str, ParameterSpec]]:
    """The unknowns (name, spec) of the chosen `params` (names of `FIT_PARAMETERS`, a list or
    "E,mu"), in order; a bad choice or a starting value <= 0 raises `ValueError`."""
    specs = []
    for p in _chosen(params):
        if p in _SCALED:
            specs.append((p, ParameterSpec(*_SCALED[p], "scale")))
        elif p in _INVERSE:
            specs.append((p, ParameterSpec(*_INVERSE[p], "scale", power=-1.0)))
        elif p in _FRACTIONS:
            specs.append((p, _fraction_spec(robot, *_FRACTIONS[p])))
        elif p in _PER_SEGMENT:
            specs += [(f"{p[0]}{i + 1}", ParameterSpec(_PER_SEGMENT[p], "Pa", "entry", i))
                      for i in range(robot.n_disks)]
        elif p == "offset":
            specs += _axes("offset", "offset", "m")
        else:  # "registration"
            specs += _axes("rotation", "rotation", "rad") + _axes("translation", "translation",
                                                                  "m")
    for name, spec in specs:
        if spec.leaf is not None:
            v = leaf_value(robot, np.zeros(robot.n_cables) if pretension is None else pretension,
                           spec.leaf)
            v = v if spec.index is None else v[spec.index]
            if spec.kind != "margin" and np.any(v <= 0):  # a margin: Robot checks r < 1
                what = ("finite (a finite tendon_stiffness of the robot)"
                        if spec.power < 0 else "> 0")
                shown = v if spec.power > 0 else "inf (inextensible)"
                raise ValueError(f"fit: the starting value of {name} must be {what} (it is "
                                 f"fitted on a log scale), got {shown}")
    return specs


def _fraction_spec(robot: Robot, leaf: str, unit: str) -> ParameterSpec:
    """The unknown of a fraction r in [0, 1): u with 1 - r = (1 - r_0) e^(-u), bounded so that
    r stays >= 0 (u >= log(1 - r_0)) and 1 - r >= `MIN_MARGIN`."""
    margin = 1.0 - float(leaf_value(robot, None, leaf))
    return ParameterSpec(leaf, unit, "margin", power=-1.0, lower=math.log(margin),
                         upper=math.log(margin / MIN_MARGIN))


def reported_value(robot: Robot, name: str, spec: ParameterSpec, pretension=None) -> float:
    """The physical value reported for a parameter of `robot` (and its pre-tension)."""
    if not spec.log_factor:
        raise AssertionError
    v = leaf_value(robot, pretension, spec.leaf)
    if spec.kind == "margin":
        return float(v)
    if spec.kind == "entry":
        return float(v[spec.index])
    if name == "EJ":
        return float(np.mean(v * np.asarray(robot.area_moment)))
    return float(np.mean(v**spec.power))


def log_factor_mask(specs) -> np.ndarray:
    """(P,) bool: which unknowns are log-factors (bounded by `MAX_LOG_FACTOR`), not frame
    unknowns (offset, registration)."""
    return np.array([spec.log_factor for _, spec in specs])


def step_bounds(specs) -> tuple[np.ndarray, np.ndarray]:
    """(P,) the smallest and largest values of the unknowns: each spec's `lower` and `upper`,
    within ±`MAX_LOG_FACTOR` for log-factors."""
    log = log_factor_mask(specs)
    lower = np.array([spec.lower for _, spec in specs])
    upper = np.array([spec.upper for _, spec in specs])
    return (np.where(log, np.maximum(lower, -MAX_LOG_FACTOR), lower),
            np.where(log, np.minimum(upper, MAX_LOG_FACTOR), upper))


def bounded_step(specs, u: np.ndarray, step: np.ndarray) -> np.ndarray:
    """`step` cut so that u + step stays within `step_bounds` (the entries that stay inside are
    left bit for bit)."""
    lo, hi = step_bounds(specs)
    trial = u + step
    outside = (trial < lo) | (trial > hi)
    if not outside.any():
        return step
    return np.where(outside, np.clip(trial, lo, hi) - u, step)


def held_at_bound(specs, u: np.ndarray, gradient: np.ndarray) -> np.ndarray:
    """(P,) bool: the unknowns at a bound of `step_bounds` that the descent direction −gradient
    pushes outward. A bounded Gauss-Newton step holds them and solves for the others."""
    lo, hi = step_bounds(specs)
    return ((u <= lo) & (gradient > 0)) | ((u >= hi) & (gradient < 0))


def at_bound(specs, u: np.ndarray) -> list[str]:
    """Names of the log-factors of u at their bound ±`MAX_LOG_FACTOR`."""
    hit = log_factor_mask(specs) & (np.abs(u) >= MAX_LOG_FACTOR * (1.0 - 1e-12))
    return [name for (name, _), h in zip(specs, hit) if h]


class Unknowns(NamedTuple):
    """What unknowns u stand for: the robot, the pre-tension (C,) N, the rotation vector (3,) rad
    of the registration's correction (applied before its initial rotation) and the shift (3,) m
    of the offset or of the registration's translation from its initial value."""

    robot: Robot
    pretension: np.ndarray
    rotation: np.ndarray
    shift: np.ndarray


def apply_unknowns(robot: Robot, specs, u: np.ndarray, pretension=None) -> Unknowns:
    """`Unknowns` for u (log-factors relative to `robot` and `pretension`, each within
    ±`MAX_LOG_FACTOR`, else a `ValueError`; offset and translation in mm)."""
    outside = log_factor_mask(specs) & ~(np.abs(u) <= MAX_LOG_FACTOR)
    if outside.any():
        raise ValueError(f"fit: log-factors {u[outside].tolist()} outside ±{MAX_LOG_FACTOR:g}")
    pretension = np.zeros(robot.n_cables) if pretension is None else pretension
    leaves = {}
    shift, rotation = np.zeros(3), np.zeros(3)
    for (_, spec), uk in zip(specs, u):
        if spec.kind in ("offset", "translation"):
            shift[spec.index] = OFFSET_SCALE * uk
            continue
        if spec.kind == "rotation":
            rotation[spec.index] = uk
            continue
        base = leaves.get(spec.leaf, leaf_value(robot, pretension, spec.leaf))
        leaves[spec.leaf] = spec.value(base, uk)
    pretension = leaves.pop("pretension", pretension)
    out = robot
    for leaf, value in leaves.items():
        out = eqx.tree_at(lambda r, leaf=leaf: getattr(r, leaf), out, jnp.asarray(value))
    return Unknowns(out, np.asarray(pretension, dtype=np.float64), rotation, shift)


def parameter_columns(robot: Robot, pretension, specs, derivatives: dict, select,
                      shape) -> np.ndarray:
    """Jacobian columns (*shape, P) of a model output of `shape` w.r.t. the unknowns u, from its
    derivatives `derivatives[leaf]` (S, K, ..., *leaf_shape) (a derivative kernel's output),
    rows `select` of axis 1 (e.g. the measured disks); the frame unknowns' columns are 0 here
    (the registration fills them in)."""
    cols = []
    for _, spec in specs:
        if not spec.log_factor:
            cols.append(np.zeros(shape))
            continue
        d = np.asarray(derivatives[spec.leaf])[:, select]
        slope = spec.slope(leaf_value(robot, pretension, spec.leaf))
        if spec.kind == "entry":
            col = d[..., spec.index] * slope[spec.index]
        else:
            axes = tuple(range(d.ndim - slope.ndim, d.ndim))
            col = np.sum(d * slope, axis=axes) if axes else d * slope
        cols.append(col)
    return np.stack(cols, axis=-1)
