"""Import a robot from an OpenCR-MuJoCo generation config (ContinuumRoboticsLab/opencr-mujoco,
`configs/generation/*.json`, tendon-driven robots with `"actuation_mode": "parallel_tendons"`).

OpenCR-MuJoCo builds a chain of rigid links joined by spring joints; cr_jax's model is the paper's
chain of disks on an elastic core. The mapping, field by field (SI units in both):

- segments and links: segment s gets `links_per_segment[s]` disks spaced
  `segment_lengths[s] / links` (modular configs: each module `num_links` disks spaced
  `length / num_links`, with its own material);
- core: E, G = E / 2(1 + ν), J = π/4 (r_o⁴ − r_i⁴) and 2J from `material_properties` (or
  `material_properties_per_segment[s]`, or the module's); `joint_config_mode: "direct"`: E from
  the joint stiffness k = E J / spacing;
- disks: mass = `density` × core area × spacing (OpenCR's link mass), thin-disk inertia of
  radius `radius`; damping: `bending_damping` = joint damping × mean spacing;
- cables: `number_of_tendons` per segment at `distance_to_backbone`, tied to the segment's last
  disk, at angles `seg_offsets[s]` + 2π i / n + `tendon_angle_deltas[s][i]`;
- tendon stiffness: E_t A_t = kp × rest length (OpenCR's position servo of gain kp, with
  `tendon_kp_array` or `inverse_length` scaling, on a cable of that length);
- `tendon_pretension` → `OpenCRRobot.pretension`; `gravity` rotated into the base frame by
  `mounting.world_euler`.

The table with every field is in docs/guide/real_robot.md.

No counterpart (listed in `OpenCRRobot.dropped` when the config sets them): joint limits
(`joint_range`, `vert_joint_range`: cr_jax bends freely), `joint_deadband`, `tendon_frictionloss`
(MuJoCo's dry friction on the tendon length; cr_jax's friction is belt friction at each disk,
`friction_coefficient`), the tendon force range (cr_jax cables never push and are unbounded in
pull), contacts, collisions and visuals, `joints_per_link: 2` (OpenCR's links cannot twist;
cr_jax's core has the torsion stiffness G J), `independent_segments`, the Franka mount.
"""

from __future__ import annotations

import json
import math
import pathlib
from typing import NamedTuple

import numpy as np

from .._model import Robot

#: Keys without a counterpart in cr_jax, reported in `OpenCRRobot.dropped` when set.
_NO_COUNTERPART = {
    "joint_range": "joint limits (cr_jax bends freely)",
    "vert_joint_range": "joint limits (cr_jax bends freely)",
    "joint_deadband": "joint deadband",
    "tendon_frictionloss": "MuJoCo tendon frictionloss (use friction_coefficient)",
    "joint_frictionloss": "MuJoCo joint frictionloss",
    "independent_segments": "independently routed segments",
    "mounting": "the mount (the base frame is the robot's own)",
}


class OpenCRRobot(NamedTuple):
    """A robot imported from an OpenCR-MuJoCo config (`read_opencr_config`).

    - `robot`: the cr_jax `Robot` (N disks, C cables).
    - `pretension` (C,) N: OpenCR's `tendon_pretension` per cable.
    - `cable_segment` (C,) int: the segment (0-based) each cable drives, in OpenCR's tendon order
      (segment by segment, tendon i of segment s at angle offset + 2π i / n + delta).
    - `segment_disks` (S,) int: the last disk (1-based) of each segment.
    - `dropped`: the config's settings that have no counterpart in cr_jax (what and why).
    - `name`: the config's `description`, or the file name.
    """

    robot: Robot
    pretension: np.ndarray
    cable_segment: np.ndarray
    segment_disks: np.ndarray
    dropped: tuple[str, ...]
    name: str


def _load(config) -> tuple[dict, str]:
    if isinstance(config, dict):
        return config, str(config.get("description", "OpenCR config"))
    path = pathlib.Path(config)
    try:
        data = json.loads(path.read_text(encoding="utf-8-sig"))
    except OSError as err:
        raise ValueError(f"OpenCR config {path}: cannot read it: {err}") from err
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"OpenCR config {path} is not valid JSON: {err}") from err
    if not isinstance(data, dict):
        raise ValueError(f"OpenCR config {path}: expected a JSON object at the top level")
    return data, str(data.get("description", path.stem))


def _number(cfg: dict, key: str, default=None, where: str = "") -> float:
    value = cfg.get(key, default)
    try:
        out = float(value)
    except (TypeError, ValueError):
        out = math.nan
    if not math.isfinite(out):
        raise ValueError(f"OpenCR config: {where}{key} must be a number, got {value!r}")
    return out


def _per_segment(cfg: dict, key: str, s: int):
    table = cfg.get(key)
    if isinstance(table, dict):
        value = table.get(str(s + 1))
    elif isinstance(table, list) and s < len(table):
        value = table[s]
    else:
        value = None
    if value is None:
        raise ValueError(f"OpenCR config: {key} has no entry for segment {s + 1}")
    return value


def _section(material: dict, fallback_radius: float, where: str) -> dict[str, float]:
    """Core section and material of one block of `material_properties`."""
    r_o = _number(material, "outer_radius", fallback_radius, where)
    r_i = _number(material, "inner_radius", 0.0, where)
    e = _number(material, "youngs_modulus", None, where)
    nu = _number(material, "poisson_ratio", 0.3, where)
    if not (r_o > r_i >= 0 and e > 0 and -1 < nu <= 0.5):
        raise ValueError(f"OpenCR config: {where}needs outer_radius > inner_radius >= 0, "
                         f"youngs_modulus > 0 and poisson_ratio in (-1, 0.5]")
    j = math.pi / 4 * (r_o**4 - r_i**4)
    return dict(E=e, G=e / (2 * (1 + nu)), J=j, area=math.pi * (r_o**2 - r_i**2),
                density=_number(material, "density", 0.0, where),
                damping=float(material.get("damping", 0.0) or 0.0))


def _blocks(cfg: dict) -> list[list[tuple[float, int, dict]]]:
    """Per segment, its blocks (length m, links, section): one per module, else one."""
    n_seg = int(_number(cfg, "num_segments"))
    if n_seg < 1:
        raise ValueError("OpenCR config: num_segments must be >= 1")
    radius = _number(cfg, "radius", 0.005)
    if cfg.get("modular"):
        library, segments = cfg.get("module_library", {}), cfg.get("segments", [])
        if len(segments) != n_seg:
            raise ValueError(f"OpenCR config: {len(segments)} segments listed, "
                             f"num_segments = {n_seg}")
        out = []
        for s, seg in enumerate(segments):
            blocks = []
            for name in seg.get("modules", []):
                if name not in library:
                    raise ValueError(f"OpenCR config: segment {s + 1} uses the unknown module "
                                     f"{name!r}")
                mod, where = library[name], f"module {name}: "
                blocks.append((_number(mod, "length", None, where),
                               int(_number(mod, "num_links", None, where)),
                               _section(mod.get("material_properties", {}),
                                        _number(mod, "radius", radius, where), where)))
            out.append(blocks)
        return out
    per_segment = cfg.get("material_properties_per_segment")
    out = []
    for s in range(n_seg):
        material = per_segment[s] if per_segment else cfg.get("material_properties", {})
        if cfg.get("joint_config_mode", "material") == "direct":
            material = _direct_material(cfg, s)
        out.append([(float(_per_segment(cfg, "segment_lengths", s)),
                     int(_per_segment(cfg, "links_per_segment", s)),
                     _section(material, 0.0005, f"segment {s + 1}: "))])
    return out


def _direct_material(cfg: dict, s: int) -> dict:
    """`joint_config_mode: "direct"`: the joint stiffness k (N m/rad) as E = k × spacing / J."""
    links = int(_per_segment(cfg, "links_per_segment", s))
    spacing = float(_per_segment(cfg, "segment_lengths", s)) / links
    r_o = _number(cfg.get("material_properties", {}), "outer_radius", 0.0005)
    j = math.pi / 4 * r_o**4
    total_links = sum(int(_per_segment(cfg, "links_per_segment", k))
                      for k in range(int(_number(cfg, "num_segments"))))
    length = sum(float(_per_segment(cfg, "segment_lengths", k))
                 for k in range(int(_number(cfg, "num_segments"))))
    area = math.pi * r_o**2
    return dict(youngs_modulus=_number(cfg, "stiffness", 100.0) * spacing / j, outer_radius=r_o,
                poisson_ratio=0.3, density=_number(cfg, "mass", 0.05) / total_links
                / (area * length / total_links), damping=_number(cfg, "damping", 0.0))


def _tendon_kp(props: dict, s: int, i: int, flat: int, n_seg: int) -> float:
    """OpenCR's position-servo gain kp (N/m) of tendon i of segment s (flat index `flat`)."""
    kp_array = props.get("tendon_kp_array")
    if isinstance(kp_array, (list, tuple)) and kp_array:
        return float(kp_array[min(flat, len(kp_array) - 1)])
    kp = float(props.get("tendon_kp", 1000.0))
    if props.get("tendon_kp_scaling", "none") == "inverse_length" and n_seg > 1:
        factor = float(props.get("tendon_kp_scale_factor", 1.0))
        kp *= 1.0 + (factor - 1.0) * (n_seg - 1 - s) / (n_seg - 1)
    return kp


def _euler_xyz(angles) -> np.ndarray:
    """Rotation matrix of MuJoCo's default `euler` (intrinsic x, y, z, rad)."""
    out = np.eye(3)
    for axis, a in zip(range(3), angles):
        c, s = math.cos(a), math.sin(a)
        r = np.eye(3)
        i, j = [k for k in range(3) if k != axis]
        r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
        out = out @ r
    return out


def _gravity(cfg: dict, override) -> np.ndarray:
    if override is not None:
        return np.broadcast_to(np.asarray(override, dtype=np.float64), (3,)).copy()
    g = np.array([float(v) for v in str(cfg.get("gravity", "0 0 -9.81")).split()])
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise ValueError(f"OpenCR config: gravity must be three numbers, got "
                         f"{cfg.get('gravity')!r}")
    euler = str(cfg.get("mounting", {}).get("world_euler", "0 0 0")).split()
    return _euler_xyz([float(a) for a in euler]).T @ g


def read_opencr_config(config, *, gravity=None) -> OpenCRRobot:
    """A cr_jax robot from an OpenCR-MuJoCo generation config (a path to its JSON or the dict).

    The mapping of every field is in this module's docstring (and docs/guide/real_robot.md);
    `gravity` (3,) m/s² in the base frame overrides the config's. Bad configs raise a one-line
    `ValueError`.
    """
    cfg, name = _load(config)
    if cfg.get("actuation_mode", "parallel_tendons") != "parallel_tendons":
        raise ValueError(f"OpenCR config {name}: only tendon-driven robots "
                         f"(actuation_mode 'parallel_tendons') import, got "
                         f"{cfg.get('actuation_mode')!r}")
    blocks = _blocks(cfg)
    spacing, e, g, j, mass, damping, seg_end, lengths = [], [], [], [], [], [], [], []
    for seg in blocks:
        for length, links, sec in seg:
            if links < 1 or not length > 0:
                raise ValueError(f"OpenCR config {name}: every segment/module needs links >= 1 "
                                 f"and length > 0")
            spacing += [length / links] * links
            e += [sec["E"]] * links
            g += [sec["G"]] * links
            j += [sec["J"]] * links
            mass += [sec["density"] * sec["area"] * length / links] * links
            damping.append(sec["damping"])
        seg_end.append(len(spacing))
        lengths.append(sum(length for length, _, _ in seg))
    return _assemble(cfg, name, blocks, np.array(spacing), e, g, j, mass, damping, seg_end,
                     lengths, gravity)


def _assemble(cfg, name, blocks, spacing, e, g, j, mass, damping, seg_end, lengths,
              gravity) -> OpenCRRobot:
    n_seg = len(blocks)
    details = (cfg.get("segments", [{}] * n_seg) if cfg.get("modular") else
               cfg.get("actuation_details", {}).get("segments", []))
    if len(details) != n_seg:
        raise ValueError(f"OpenCR config {name}: actuation given for {len(details)} segments, "
                         f"the robot has {n_seg}")
    props = cfg.get("actuator_properties", {})
    offsets = cfg.get("seg_offsets") or [0.0] * n_seg
    deltas = cfg.get("tendon_angle_deltas")
    radius, angle, tie, stiffness, segment = [], [], [], [], []
    for s, detail in enumerate(details):
        act = detail.get("actuation", detail)
        n = int(_number(act, "number_of_tendons", None, f"segment {s + 1}: "))
        for i in range(n):
            delta = float(deltas[s][i]) if deltas and s < len(deltas) else 0.0
            radius.append(_number(act, "distance_to_backbone", None, f"segment {s + 1}: "))
            angle.append(float(offsets[s]) + 2 * math.pi * i / n + delta)
            tie.append(seg_end[s])
            stiffness.append(_tendon_kp(props, s, i, len(segment), n_seg) * sum(lengths[:s + 1]))
            segment.append(s)
    c = len(segment)
    pre = props.get("tendon_pretension", 0.0)
    pre = np.asarray([pre[min(k, len(pre) - 1)] for k in range(c)] if isinstance(pre, list)
                     else [pre] * c, dtype=np.float64)
    m = np.asarray(mass)
    disk_radius = _number(cfg, "radius", 0.005)
    mean_spacing = float(np.mean(spacing))
    robot = Robot(
        n_disks=len(spacing), segment_length=spacing,
        disk_mass=np.maximum(m, 1e-9), disk_inertia_radial=np.maximum(m, 1e-9) * disk_radius**2 / 4,
        disk_inertia_axial=np.maximum(m, 1e-9) * disk_radius**2 / 2,
        youngs_modulus=e, shear_modulus=g, area_moment=j, polar_moment=2 * np.asarray(j),
        hole_radius=radius, hole_angle=angle, tie_disk=tie,
        bending_damping=float(np.mean(damping)) * mean_spacing,
        torsion_damping=float(np.mean(damping)) / mean_spacing,
        gravity=_gravity(cfg, gravity), tendon_stiffness=stiffness,
    )
    dropped = tuple(f"{key}: {why}" for key, why in _NO_COUNTERPART.items() if cfg.get(key))
    if cfg.get("joints_per_link", 2) == 2:
        dropped += ("joints_per_link 2: OpenCR's links cannot twist; cr_jax's core twists with "
                    "G J",)
    return OpenCRRobot(robot, pre, np.asarray(segment), np.asarray(seg_end), dropped, name)


def read_opencr_marker(pipeline) -> float:
    """The mocap marker's distance (m) beyond the tip disk along the tip axis, from an OpenCR
    sysid pipeline config (`data.marker_transform.translation`, m, in the tip frame; OpenCR
    applies it in the camera frame, where with a mean-offset metric it cancels out)."""
    cfg, name = _load(pipeline)
    try:
        t = [float(v) for v in cfg["data"]["marker_transform"]["translation"]]
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"OpenCR pipeline {name}: no data.marker_transform.translation "
                         f"(three numbers, m)") from None
    if len(t) != 3 or not all(map(math.isfinite, t)) or abs(t[0]) + abs(t[1]) > 0:
        raise ValueError(f"OpenCR pipeline {name}: the marker translation {t} is not an offset "
                         f"along the tip axis (0, 0, z)")
    return t[2]


def opencr_example_dir() -> pathlib.Path:
    """The shipped OpenCR FTDCR v4 session (configs, recordings, LICENSE and SOURCE.md:
    ContinuumRoboticsLab/opencr-mujoco, MIT)."""
    return pathlib.Path(__file__).resolve().parents[1] / "_data" / "opencr_ftdcr_v4"
