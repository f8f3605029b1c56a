"""Robot description: geometry, inertia, stiffness, cable routing, friction, damping, gravity.

Sizes and routing (number of disks, which disk each cable is tied to) are static; every physical
parameter is a float64 array leaf, so `jax.grad` with respect to stiffness, friction or masses works
on a `Robot` directly.
"""

from __future__ import annotations

import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

# Per-subsegment (length N) and per-cable (length C) fields, and scalar fields, with their units.
_PER_DISK = {
    "segment_length": "m",
    "disk_mass": "kg",
    "disk_inertia_radial": "kg m^2",
    "disk_inertia_axial": "kg m^2",
    "youngs_modulus": "Pa",
    "shear_modulus": "Pa",
    "area_moment": "m^4",
    "polar_moment": "m^4",
}
_PER_CABLE = {"hole_radius": "m", "hole_angle": "rad"}
_SCALARS = {
    "friction_coefficient": "1",
    "saturation_speed": "m/s",
    "presliding_length": "m",
    "stick_fraction": "1",
    "bending_damping": "N m^2 s",
    "torsion_damping": "N m s",
}
# Fields that must be strictly positive / non-negative.
_POSITIVE = (
    "segment_length",
    "disk_mass",
    "disk_inertia_radial",
    "disk_inertia_axial",
    "youngs_modulus",
    "shear_modulus",
    "area_moment",
    "polar_moment",
    "hole_radius",
    "saturation_speed",
    "presliding_length",
)
_NON_NEGATIVE = ("friction_coefficient", "bending_damping", "torsion_damping")
# Fields that must lie in [0, 1).
_FRACTIONS = ("stick_fraction",)


def _tendon_compliance(stiffness, c: int) -> jax.Array:
    """The tendon compliance 1/(E_t A_t) (C,) 1/N from the axial stiffness E_t A_t (a scalar or
    (C,) N, `inf` = inextensible, also given as None or "inf" in a file): 0 for an inextensible
    tendon, so that every leaf of a `Robot` stays finite (no inf or NaN under `jax.grad`)."""
    if isinstance(stiffness, (list, tuple)):
        stiffness = [math.inf if k is None else k for k in stiffness]
    k = _as_array("tendon_stiffness", math.inf if stiffness is None else stiffness, (c,))
    if _is_concrete(k) and not np.all(np.asarray(k) > 0):  # NaN fails this too
        raise ValueError(f"Robot.tendon_stiffness must be > 0 N (inf = inextensible), got "
                         f"{np.asarray(k)}")
    inextensible = jnp.isinf(k)
    return jnp.where(inextensible, 0.0, 1.0 / jnp.where(inextensible, 1.0, k))


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _as_array(name: str, value, shape: tuple[int, ...]) -> jax.Array:
    """Broadcast a scalar or array to `shape` as float64, with a clear error on a wrong shape."""
    if isinstance(value, jax.core.Tracer):
        arr = value
    else:
        try:
            arr = jnp.asarray(np.asarray(value, dtype=np.float64))
        except (TypeError, ValueError) as err:
            raise ValueError(f"Robot.{name}: expected numbers, got {value!r}") from err
    if arr.ndim == 0:
        arr = jnp.broadcast_to(arr, shape)
    if arr.shape != shape:
        raise ValueError(f"Robot.{name}: expected a scalar or shape {shape}, got shape {arr.shape}")
    return arr.astype(jnp.float64)


def _tie_disks(value, n: int) -> tuple[int, ...]:
    """`tie_disk` as a tuple of ints; anything but integers (a float such as 7.6, a string such
    as "8", a bool) is a `ValueError`, not silently truncated or parsed."""
    entries = np.atleast_1d(np.asarray(value, dtype=object))
    if entries.ndim != 1:
        raise ValueError(f"Robot.tie_disk: expected one disk number per cable, got {value!r}")
    for t in entries:
        if isinstance(t, (bool, np.bool_)) or not isinstance(t, (int, np.integer)):
            raise ValueError(f"Robot.tie_disk: expected integers (disk numbers 1..{n}), "
                             f"got {t!r}")
    return tuple(int(t) for t in entries)


class Robot(eqx.Module):
    """A cable-driven continuum robot: N disks on an elastic core, C cables.

    Disk 0 is the fixed base (identity pose). Disk i (1..N) sits at the distal end of subsegment i.
    Cable j runs through holes at radius `hole_radius[j]` and angle `hole_angle[j]` (measured in
    each disk's frame from its x axis) and is tied to disk `tie_disk[j]` (1-based).

    **Fields** (float64 arrays; `(N,)` per subsegment/disk, `(C,)` per cable):

    - `segment_length` (N,) m — subsegment length L0 (disk spacing).
    - `disk_mass` (N,) kg; `disk_inertia_radial` (N,), `disk_inertia_axial` (N,) kg m².
    - `youngs_modulus`, `shear_modulus` (N,) Pa; `area_moment` (Jxx), `polar_moment` (Jzz) (N,) m⁴.
    - `hole_radius` (C,) m; `hole_angle` (C,) rad; `tie_disk` static tuple of C ints in 1..N.
    - `friction_coefficient` μ (); `saturation_speed` ḋ_sat () m/s (the paper's dynamic
      friction law); `presliding_length` δ () m and `stick_fraction` r_ba () in [0, 1) (the
      "stiction" law: F_c/δ is the stiffness of a stuck contact, δ the slide at which it
      would carry the capstan limit F_c, and the contact is purely elastic up to r_ba F_c;
      see `ModelOptions`).
    - `bending_damping` C_b () N m² s; `torsion_damping` C_t () N m s.
    - `gravity` (3,) m/s², base frame (default: 9.81 along −x0; the robot axis is +z0).
    - `tendon_compliance` (C,) 1/N: 1/(E_t A_t) of each cable, 0 for an inextensible one (the
      default). The constructor and robot files take the axial stiffness `tendon_stiffness`
      E_t A_t (C,) N instead (`inf` = inextensible; the property `tendon_stiffness` gives it
      back); the leaf is the compliance so that an inextensible cable is a finite 0, not an
      `inf` that would turn derivatives into NaN. Only displacement-controlled statics
      (`solve_statics` of `Displacements`) uses it.
    """

    segment_length: jax.Array
    disk_mass: jax.Array
    disk_inertia_radial: jax.Array
    disk_inertia_axial: jax.Array
    youngs_modulus: jax.Array
    shear_modulus: jax.Array
    area_moment: jax.Array
    polar_moment: jax.Array
    hole_radius: jax.Array
    hole_angle: jax.Array
    friction_coefficient: jax.Array
    saturation_speed: jax.Array
    presliding_length: jax.Array
    stick_fraction: jax.Array
    bending_damping: jax.Array
    torsion_damping: jax.Array
    gravity: jax.Array
    tendon_compliance: jax.Array
    tie_disk: tuple[int, ...] = eqx.field(static=True)

    def __init__(
        self,
        *,
        n_disks: int,
        segment_length,
        disk_mass,
        disk_inertia_radial,
        disk_inertia_axial,
        youngs_modulus,
        shear_modulus,
        area_moment,
        polar_moment,
        hole_radius,
        hole_angle,
        tie_disk=None,
        friction_coefficient=0.0,
        saturation_speed=0.05,
        presliding_length=1e-4,
        stick_fraction=0.97,
        bending_damping=0.0,
        torsion_damping=0.0,
        gravity=(-9.81, 0.0, 0.0),
        tendon_stiffness=math.inf,
    ):
        if not isinstance(n_disks, (int, np.integer)) or isinstance(n_disks, bool) or n_disks < 1:
            raise ValueError(f"Robot: n_disks must be a positive integer, got {n_disks!r}")
        n = int(n_disks)
        angles = jnp.atleast_1d(_as_array("hole_angle", hole_angle, np.shape(hole_angle)))
        c = angles.shape[0]
        if angles.ndim != 1 or c < 1:
            raise ValueError("Robot.hole_angle: expected a 1-D array with one angle per cable")
        if tie_disk is None:
            tie_disk = (n,) * c
        tie = _tie_disks(tie_disk, n)
        if len(tie) != c:
            raise ValueError(f"Robot.tie_disk: expected {c} entries (one per cable), "
                             f"got {len(tie)}")
        for j, t in enumerate(tie):
            if not 1 <= t <= n:
                raise ValueError(
                    f"Robot.tie_disk[{j}] = {t} is out of range: cables are tied to disks 1..{n}"
                )
        local = dict(locals())
        for name in _PER_DISK:
            setattr(self, name, _as_array(name, local[name], (n,)))
        self.hole_radius = _as_array("hole_radius", hole_radius, (c,))
        self.hole_angle = angles.astype(jnp.float64)
        for name in _SCALARS:
            setattr(self, name, _as_array(name, local[name], ()))
        self.gravity = _as_array("gravity", gravity, (3,))
        self.tendon_compliance = _tendon_compliance(tendon_stiffness, c)
        self.tie_disk = tie
        self.check()

    def check(self) -> Robot:
        """Raise `ValueError` for a field of the wrong shape, or non-physical or non-finite
        parameters (concrete values only). `Robot(...)` runs it; a robot changed with
        `eqx.tree_at` is checked where it enters the statics API (`check_robot`)."""
        expected = {name: (self.n_disks,) for name in _PER_DISK}
        expected.update({name: (len(self.tie_disk),) for name in _PER_CABLE})
        expected.update({name: () for name in _SCALARS}, gravity=(3,),
                        tendon_compliance=(len(self.tie_disk),))
        for name, shape in expected.items():
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"Robot.{name}: expected shape {shape}, got "
                                 f"{np.shape(getattr(self, name))}")
        for name in (_POSITIVE + _NON_NEGATIVE + _FRACTIONS
                     + ("hole_angle", "gravity", "tendon_compliance")):
            value = getattr(self, name)
            if not _is_concrete(value):
                continue
            v = np.asarray(value)
            if not np.all(np.isfinite(v)):
                raise ValueError(f"Robot.{name} must be finite, got {v}")
            if name in _POSITIVE and np.any(v <= 0):
                raise ValueError(f"Robot.{name} must be > 0, got {v}")
            if name in _NON_NEGATIVE + ("tendon_compliance",) and np.any(v < 0):
                raise ValueError(f"Robot.{name} must be >= 0, got {v}")
            if name in _FRACTIONS and not np.all((v >= 0) & (v < 1)):
                raise ValueError(f"Robot.{name} must lie in [0, 1), got {v}")
        return self

    # -- sizes and derived quantities -------------------------------------------------------
    @property
    def n_disks(self) -> int:
        """Number of moving disks N (= number of subsegments)."""
        return self.segment_length.shape[0]

    @property
    def n_cables(self) -> int:
        return self.hole_angle.shape[0]

    @property
    def n_coordinates(self) -> int:
        return 3 * self.n_disks

    @property
    def bending_stiffness(self) -> jax.Array:
        """E·Jxx per subsegment, (N,) N m²."""
        return self.youngs_modulus * self.area_moment

    @property
    def torsional_stiffness(self) -> jax.Array:
        """G·Jzz per subsegment, (N,) N m²."""
        return self.shear_modulus * self.polar_moment

    @property
    def stiffness(self) -> jax.Array:
        """Diagonal of the generalized stiffness, (N, 3): (E Jxx L0, E Jxx L0, G Jzz / L0).

        Units: N m³ for the two curvature coordinates (1/m), N m for the twist (rad).
        """
        eb = self.bending_stiffness * self.segment_length
        gt = self.torsional_stiffness / self.segment_length
        return jnp.stack([eb, eb, gt], axis=-1)

    @property
    def tendon_stiffness(self) -> jax.Array:
        """Axial stiffness E_t A_t of each cable (C,) N, `inf` for an inextensible one (from
        `tendon_compliance`; for derivatives use the compliance leaf, which stays finite)."""
        c = self.tendon_compliance
        return jnp.where(c > 0, 1.0 / jnp.where(c > 0, c, 1.0), jnp.inf)

    @property
    def hole_vectors(self) -> jax.Array:
        """Hole positions in each disk's own frame, (C, 3) m (eq. 28 generalized)."""
        r = self.hole_radius
        a = self.hole_angle
        return jnp.stack([r * jnp.cos(a), r * jnp.sin(a), jnp.zeros_like(r)], axis=-1)

    @property
    def segment_mask(self) -> np.ndarray:
        """(N, C) bool: subsegment i (row i-1) carries cable j iff i <= tie_disk[j]. Static."""
        idx = np.arange(1, self.n_disks + 1)[:, None]
        return idx <= np.asarray(self.tie_disk)[None, :]

    @property
    def contact_mask(self) -> np.ndarray:
        """(N-1, C) bool: the cable rubs on disk i (row i-1) iff i < tie_disk[j]. Static."""
        idx = np.arange(1, self.n_disks)[:, None]
        return idx < np.asarray(self.tie_disk)[None, :]

    # -- serialisation ----------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Plain-Python description (lists and floats), the inverse of `Robot.from_dict`.
        `tendon_stiffness` (N, `inf` for an inextensible cable) is there only when some cable is
        extensible (it round-trips as 1/(1/c): to the last bit or one unit of it)."""
        out: dict[str, Any] = {"n_disks": self.n_disks}
        for name in (*_PER_DISK, *_PER_CABLE):
            out[name] = np.asarray(getattr(self, name)).tolist()
        out["tie_disk"] = list(self.tie_disk)
        for name in _SCALARS:
            out[name] = float(getattr(self, name))
        out["gravity"] = np.asarray(self.gravity).tolist()
        if np.any(np.asarray(self.tendon_compliance) > 0):  # absent: inextensible cables
            out["tendon_stiffness"] = np.asarray(self.tendon_stiffness).tolist()
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Robot:
        """Build a robot from a dict; keys as in the constructor, scalars broadcast per disk."""
        data = dict(data)
        known = {"n_disks", "tie_disk", "gravity", "tendon_stiffness", *_PER_DISK, *_PER_CABLE,
                 *_SCALARS}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"Robot description: unknown keys {unknown}; known keys: "
                             f"{sorted(known)}")
        missing = sorted({"n_disks", *_PER_DISK, *_PER_CABLE} - set(data))
        if missing:
            raise ValueError(f"Robot description: missing keys {missing}")
        return cls(**data)


#: The last robots that passed `check_robot`, by id. Holding each robot keeps its id from being
#: reused by another object while it is here, so a hit is the same (immutable) robot.
_CHECKED: dict[int, Robot] = {}
_CHECKED_SIZE = 16


def check_robot(robot) -> Robot:
    """`robot`, checked by `Robot.check` where it enters the statics API (a `ValueError` for a
    non-physical field): `Robot(...)` checks when it is made, but `eqx.tree_at` makes a new
    robot without `__init__`. Called once per solve in control loops, so each robot object is
    checked once: a hit in the cache of the last 16 checked robots costs a dict lookup (a
    `Robot` is immutable; a numpy leaf changed in place afterwards is not seen). Robots with
    traced leaves are checked (their shapes) but not cached."""
    if _CHECKED.get(id(robot)) is robot:
        return robot
    if not isinstance(robot, Robot):
        raise ValueError(f"robot: expected a Robot, got {type(robot).__name__}")
    robot.check()
    if all(_is_concrete(leaf) for leaf in jax.tree_util.tree_leaves(robot)):
        _CHECKED[id(robot)] = robot
        if len(_CHECKED) > _CHECKED_SIZE:
            del _CHECKED[next(iter(_CHECKED))]
    return robot


def paper_robot(**overrides) -> Robot:
    """The robot of Rone & Ben-Tzvi (2014), Table I: 8 disks, 3 cables at 0/120/240 deg.

    Keyword overrides replace any constructor argument (e.g. `friction_coefficient=0.0`).
    """
    params: dict[str, Any] = dict(
        n_disks=8,
        segment_length=0.030,
        disk_mass=1.669e-3,
        disk_inertia_radial=9.821e-8,
        disk_inertia_axial=1.654e-7,
        youngs_modulus=2.1e11,
        shear_modulus=8.0e10,
        area_moment=5.743e-14,
        polar_moment=1.149e-13,
        hole_radius=0.0125,
        hole_angle=[0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0],
        friction_coefficient=0.15,
        saturation_speed=0.05,
        bending_damping=1e-6,
        torsion_damping=1e-5,
        gravity=(-9.81, 0.0, 0.0),
    )
    params.update(overrides)
    return Robot(**params)
