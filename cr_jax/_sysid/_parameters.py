"""The parameters `fit_recording` can identify, how the unknowns u map onto them, and what the
model of a recording holds fixed.

Every unknown is of order one: positive quantities are log-factors of their starting value
(value = start × e^u), lengths are in mm, angles in rad. A `Block` is one named group of unknowns.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model import Robot

#: The parameter blocks `fit_recording(params=...)` accepts, and what they are.
RECORDING_PARAMETERS = {
    "bending_stiffness": "backbone E J of segments 2.. (N m^2; E and G scaled together; segment "
                         "1 holds its config value: shapes under motor inputs do not change "
                         "when every force scales together, so one force sets the scale)",
    "tendon_stiffness": "tendon axial stiffness E_t A_t per segment (N)",
    "pretension": "pre-tension per segment (N; >= 0, free to reach 0)",
    "servo_zero": "each motor's zero offset (m; added to the recorded displacement), but for "
                  "the first cable of each segment (a common offset of a segment's motors is "
                  "its pre-tension)",
    "tendon_angles": "each cable's hole angle (rad; the registration holds no turn about the "
                     "base axis, which a common turn of all angles is)",
    "friction": "cable-disk friction coefficient mu (1)",
    "presliding": "presliding displacement of the friction state (m; friction='history' only)",
    "registration": "camera frame: rotation about the base x and y axes (rad) and translation (m)",
    "marker": "the marker's distance beyond the tip disk along the tip axis (m)",
    "gravity": "gravity in the base frame (m/s^2; with the disks' mass from the config)",
}
#: The default choice: everything but friction.
DEFAULT_RECORDING_PARAMETERS = ("bending_stiffness", "tendon_stiffness", "pretension",
                                "servo_zero", "tendon_angles", "registration", "marker",
                                "gravity")
#: Starting values of the quantities a config does not give: μ and the presliding displacement
#: (m).
START_FRICTION, START_PRESLIDING = 0.05, 5e-4
#: The pre-tension is fitted as T = ½ (x + sqrt(x² + ε²)), x = start + u N: smooth, >= 0, and
#: free to reach 0 (a log-factor cannot), with ε (N) this.
PRETENSION_SMOOTHING = 0.01
#: The fit keeps x >= −this (N): there T = 2.5e-4 N, 0 in effect, and T is flat in x.
PRETENSION_FLOOR = 0.1
MM = 1e-3


class Block(NamedTuple):
    """One group of unknowns: `name`, `labels` and `units` (one per unknown, of the reported
    value), `log` (value = start e^u) or linear (value = start + step u, `steps` one per
    unknown: 1e-3 for lengths in mm, 1 for angles and accelerations)."""

    name: str
    labels: tuple[str, ...]
    units: tuple[str, ...]
    log: bool
    steps: tuple[float, ...]


def _block(name, labels, unit, log, step=1.0) -> Block:
    units = (unit,) * len(labels) if isinstance(unit, str) else tuple(unit)
    steps = (step,) * len(labels) if isinstance(step, float) else tuple(step)
    return Block(name, tuple(labels), units, log, steps)


class RecordingModel(eqx.Module):
    """What the model of a recording holds: the robot, its segments, the start of every
    parameter, and the friction model.

    - `robot`: the robot (its stiffness, angles, gravity and friction are the start).
    - `cable_segment` (C,) int, `segment_disks` (S,) int: which segment each cable drives, the
      last disk of each segment (`OpenCRRobot`).
    - `pretension` (C,) N: the start (one value per segment is fitted).
    - `marker_offset` m: the start of the marker's distance beyond the tip disk.
    - `friction`: "none" (no friction: s = 0), "memoryless" (the friction bound of each cable
      from its last displacement step, s = −tanh(Δd/δ)), or "history" (the friction state of
      each cable carried from row to row: z ← clip(z − Δd/δ, −1, 1), a play operator: a
      cable pulled in by more than δ slides into the loading bound, one paid out into the
      unloading bound, and in between it sticks).
    """

    robot: Robot
    cable_segment: np.ndarray = eqx.field(static=True, converter=lambda x: tuple(map(int, x)))
    segment_disks: np.ndarray = eqx.field(static=True, converter=lambda x: tuple(map(int, x)))
    pretension: jax.Array = eqx.field(converter=lambda x: jnp.asarray(x, jnp.float64))
    marker_offset: float = 0.0
    friction: str = eqx.field(default="none", static=True)

    def __check_init__(self):
        c = self.robot.n_cables
        if len(self.cable_segment) != c or jnp.shape(self.pretension) != (c,):
            raise ValueError(f"RecordingModel: cable_segment and pretension must have one entry "
                             f"per cable ({c}), got {len(self.cable_segment)} and shape "
                             f"{jnp.shape(self.pretension)}")

    @property
    def n_segments(self) -> int:
        return len(self.segment_disks)

    @property
    def disk_segment(self) -> np.ndarray:
        ends = np.asarray(self.segment_disks)
        return np.searchsorted(ends, np.arange(1, self.robot.n_disks + 1))


def recording_blocks(model: RecordingModel, params) -> list[Block]:
    """The unknowns of the chosen `params`, in order."""
    s = model.n_segments
    per_seg = tuple(f"{k + 1}" for k in range(s))
    per_cable = tuple(f"{k}" for k in range(model.robot.n_cables))
    zeroed = tuple(f"{k}" for k in free_zero_cables(model))
    table = {
        "bending_stiffness": _block("bending_stiffness", per_seg[1:], "N m^2", True),
        "tendon_stiffness": _block("tendon_stiffness", per_seg, "N", True),
        "pretension": _block("pretension", per_seg, "N", False),
        "servo_zero": _block("servo_zero", zeroed, "m", False, MM),
        "tendon_angles": _block("tendon_angles", per_cable, "rad", False),
        "friction": _block("friction", ("mu",), "1", True),
        "presliding": _block("presliding", ("delta",), "m", True),
        "registration": _block("registration", ("rx", "ry", "tx", "ty", "tz"),
                               ("rad",) * 2 + ("m",) * 3, False, (1.0,) * 2 + (MM,) * 3),
        "marker": _block("marker", ("offset",), "m", False, MM),
        "gravity": _block("gravity", ("x", "y", "z"), "m/s^2", False),
    }
    unknown = [p for p in params if p not in table]
    if unknown or len(set(params)) != len(params) or not params:
        raise ValueError(f"fit_recording: params must be distinct names from "
                         f"{sorted(RECORDING_PARAMETERS)}, got {list(params)}")
    if "presliding" in params and model.friction == "none":
        raise ValueError("fit_recording: 'presliding' needs a friction model ('memoryless' or "
                         "'history')")
    return [table[p] for p in params]


def free_zero_cables(model: RecordingModel) -> list[int]:
    """The cables whose motor zero is fitted: all but the first of each segment."""
    seg = list(model.cable_segment)
    return [j for j in range(len(seg)) if seg.index(seg[j]) != j]


def offsets(chosen: list[Block]) -> dict[str, tuple[int, int]]:
    out, k = {}, 0
    for b in chosen:
        out[b.name] = (k, k + len(b.labels))
        k += len(b.labels)
    return out


class Quantities(NamedTuple):
    """The physical quantities of unknowns u: the robot, the pre-tension (C,) N, the motors'
    zero offsets (C,) m, the presliding displacement δ m, the camera rotation (3, 3) and
    translation (3,) m, and the marker offset m."""

    robot: Robot
    pretension: jax.Array
    servo_zero: jax.Array
    presliding: jax.Array
    rotation: jax.Array
    translation: jax.Array
    marker_offset: jax.Array


def rotation_matrix(v) -> jax.Array:
    """Rotation (3, 3) of a rotation vector v (3,) rad (Rodrigues), smooth at v = 0."""
    t2 = v @ v
    small = t2 < 1e-12
    t = jnp.sqrt(jnp.where(small, 1.0, t2))
    a = jnp.where(small, 1.0 - t2 / 6.0, jnp.sin(t) / t)
    b = jnp.where(small, 0.5 - t2 / 24.0, (1.0 - jnp.cos(t)) / jnp.where(small, 1.0, t2))
    k = jnp.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return jnp.eye(3) + a * k + b * (k @ k)


def quantities(model: RecordingModel, chosen: list[Block], u, translation0) -> Quantities:
    """`Quantities` of unknowns u (P,); `translation0` (3,) m the registration's start."""
    where = offsets(chosen)
    s, c = model.n_segments, model.robot.n_cables

    def part(name, size):
        if name not in where:
            return jnp.zeros(size)
        i, j = where[name]
        return u[i:j]

    r = model.robot
    seg, disk_seg = np.asarray(model.cable_segment), model.disk_segment
    bend = jnp.exp(jnp.concatenate([jnp.zeros(1), part("bending_stiffness", s - 1)]))[disk_seg]
    compliance = r.tendon_compliance * jnp.exp(-part("tendon_stiffness", s))[seg]
    pre = model.pretension
    if "pretension" in where:
        x = pre + part("pretension", s)[seg]
        pre = 0.5 * (x + jnp.sqrt(x * x + PRETENSION_SMOOTHING**2))
    mu = r.friction_coefficient
    if "friction" in where:
        mu = jnp.maximum(mu, START_FRICTION) * jnp.exp(part("friction", 1)[0])
    gravity = r.gravity + part("gravity", 3)
    robot = eqx.tree_at(
        lambda x: (x.youngs_modulus, x.shear_modulus, x.tendon_compliance, x.hole_angle,
                   x.friction_coefficient, x.gravity), r,
        (r.youngs_modulus * bend, r.shear_modulus * bend, compliance,
         r.hole_angle + part("tendon_angles", c), mu, gravity))
    reg = part("registration", 5)
    free = free_zero_cables(model)
    zero = jnp.zeros(c).at[jnp.asarray(free, dtype=int)].set(part("servo_zero", len(free)))
    return Quantities(robot, pre, MM * zero,
                      START_PRESLIDING * jnp.exp(part("presliding", 1)[0]),
                      rotation_matrix(jnp.array([reg[0], reg[1], 0.0])),
                      translation0 + MM * reg[2:], model.marker_offset + MM * part("marker", 1)[0])


def recording_values(model: RecordingModel, chosen: list[Block], u, translation0) -> np.ndarray:
    """The reported value (P,) of each unknown, in the block's unit (per segment: the first
    disk's E J, the first cable's E_t A_t and pre-tension of the segment)."""
    q = quantities(model, chosen, jnp.asarray(u), translation0)
    where = offsets(chosen)
    first_cable = [model.cable_segment.index(k) for k in range(model.n_segments)]
    first_disk = [0] + list(model.segment_disks[:-1])
    values = {
        "bending_stiffness": np.asarray(q.robot.bending_stiffness)[first_disk[1:]],
        "tendon_stiffness": np.asarray(q.robot.tendon_stiffness)[first_cable],
        "pretension": np.asarray(q.pretension)[first_cable],
        "servo_zero": np.asarray(q.servo_zero)[free_zero_cables(model)],
        "tendon_angles": np.asarray(q.robot.hole_angle),
        "friction": np.atleast_1d(np.asarray(q.robot.friction_coefficient)),
        "presliding": np.atleast_1d(np.asarray(q.presliding)),
        "registration": np.concatenate([np.asarray(u)[where["registration"][0]:][:2]
                                        if "registration" in where else np.zeros(2),
                                        np.asarray(q.translation)]),
        "marker": np.atleast_1d(np.asarray(q.marker_offset)),
        "gravity": np.asarray(q.robot.gravity),
    }
    return np.concatenate([values[b.name] for b in chosen])
