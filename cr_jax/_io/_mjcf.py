"""Export a `Robot` as a MuJoCo model (MJCF XML): a rigid-link approximation of the continuum.

The XML is written with the standard library only: MuJoCo is an optional dependency
(`pip install "cr_jax[mujoco]"`) needed to load the model, not to write it.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from .._model import Robot, check_robot, damping_forces
from .._validation import any_tracer

#: MuJoCo's integrators, as its `<option integrator=...>` spells them.
MJCF_INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")

#: The hinges of subsegment i, in the order of its coordinates (β, γ, ε): name prefix and axis in
#: the disk frame. R_lcl = exp(hat(L0 (-γ, β, 0))) Rz(ε) (`local_transform`): β turns about +y,
#: γ about -x, ε about the distal z axis, each through the angle (L0 β, L0 γ, ε).
_HINGES = (("bend_beta", "0 1 0"), ("bend_gamma", "-1 0 0"), ("twist", "0 0 1"))


def _num(x) -> str:
    """A float as MJCF text, to full precision (the shortest repr that round-trips)."""
    return repr(float(x))


def _vec(values) -> str:
    return " ".join(_num(v) for v in np.ravel(values))


def _check_arguments(robot, timestep, integrator, name) -> Robot:
    robot = check_robot(robot)
    if any_tracer(robot):
        raise ValueError("to_mjcf: the robot has traced fields (under jit/vmap/grad); "
                         "export a concrete robot")
    if (isinstance(timestep, bool) or not isinstance(timestep, (int, float, np.floating))
            or not math.isfinite(timestep) or timestep <= 0):
        raise ValueError(f"timestep must be a positive number of seconds, got {timestep!r}")
    if integrator not in MJCF_INTEGRATORS:
        raise ValueError(f"integrator must be one of {MJCF_INTEGRATORS}, got {integrator!r}")
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    return robot


def _hinge_gains(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """Joint stiffness (N, 3) N m/rad and damping (N, 3) N m s/rad of the hinges (β, γ, ε).

    A hinge angle is φ = (L0 β, L0 γ, ε), so a coordinate gain k_q (energy ½ k_q q²) is the
    hinge gain k_q / (dφ/dq)²: E J L0 -> E J / L0, G Jzz / L0 unchanged; Kelvin–Voigt C_b L0 ->
    C_b / L0, C_t unchanged. The gains are read from the model's own terms
    (`Robot.stiffness`, `damping_forces`), so the two cannot drift apart.
    """
    length = np.asarray(robot.segment_length)
    scale = np.stack([length, length, np.ones_like(length)], axis=-1) ** 2
    stiffness = np.asarray(robot.stiffness) / scale
    damping = -np.asarray(damping_forces(robot, np.ones((robot.n_disks, 3)))) / scale
    return stiffness, damping


def _sizes(robot: Robot) -> tuple[float, float]:
    """Radii (m) of the visual disks and core (drawn only: geoms carry no mass or contact).
    The core's is that of a solid round rod with the area moment Jxx."""
    disk = 1.25 * float(np.max(np.asarray(robot.hole_radius)))
    core = float(np.mean((4.0 * np.asarray(robot.area_moment) / math.pi) ** 0.25))
    return disk, core


def _add_holes(body: ET.Element, robot: Robot, disk: int, holes: np.ndarray) -> None:
    """A site at each hole of `disk` (0 = base) that a cable passes through or is tied to."""
    for j, tie in enumerate(robot.tie_disk):
        if disk <= tie:
            ET.SubElement(body, "site", name=f"hole_{disk}_{j + 1}", pos=_vec(holes[j]))


def _add_chain(world: ET.Element, robot: Robot) -> None:
    """The base's holes, then disks 1..N as nested bodies, each turned by its three hinges."""
    length = np.asarray(robot.segment_length)
    holes = np.asarray(robot.hole_vectors)
    stiffness, damping = _hinge_gains(robot)
    disk_radius, core_radius = _sizes(robot)
    parent = world
    _add_holes(parent, robot, 0, holes)
    for i in range(robot.n_disks):
        half = 0.5 * length[i]
        # The proximal half of the core belongs to the parent, the distal half to this disk.
        ET.SubElement(parent, "geom", type="capsule", size=_num(core_radius),
                      fromto=_vec([0.0, 0.0, 0.0, 0.0, 0.0, half]))
        body = ET.SubElement(parent, "body", name=f"disk_{i + 1}", pos=_vec([0.0, 0.0, length[i]]))
        ET.SubElement(body, "inertial", pos="0 0 0", mass=_num(robot.disk_mass[i]),
                      diaginertia=_vec([robot.disk_inertia_radial[i],
                                        robot.disk_inertia_radial[i],
                                        robot.disk_inertia_axial[i]]))
        for c, (prefix, axis) in enumerate(_HINGES):
            ET.SubElement(body, "joint", name=f"{prefix}_{i + 1}", type="hinge", axis=axis,
                          pos=_vec([0.0, 0.0, -half]), stiffness=_num(stiffness[i, c]),
                          damping=_num(damping[i, c]))
        ET.SubElement(body, "geom", type="cylinder",
                      size=_vec([disk_radius, 0.05 * length[i]]))
        ET.SubElement(body, "geom", type="capsule", size=_num(core_radius),
                      fromto=_vec([0.0, 0.0, -half, 0.0, 0.0, 0.0]))
        _add_holes(body, robot, i + 1, holes)
        parent = body


def _add_cables(root: ET.Element, robot: Robot) -> None:
    """Each cable a spatial tendon from its base hole to its tie disk, pulled by a motor."""
    _, core_radius = _sizes(robot)
    tendons = ET.SubElement(root, "tendon")
    actuators = ET.SubElement(root, "actuator")
    for j, tie in enumerate(robot.tie_disk):
        cable = ET.SubElement(tendons, "spatial", name=f"cable_{j + 1}",
                              width=_num(0.5 * core_radius))
        for disk in range(tie + 1):
            ET.SubElement(cable, "site", site=f"hole_{disk}_{j + 1}")
        # gear -1: the tendon force is -u along the length, a tension u >= 0 that shortens it.
        ET.SubElement(actuators, "motor", name=f"tension_{j + 1}", tendon=f"cable_{j + 1}",
                      gear="-1", ctrllimited="true", ctrlrange="0 1e6")


def to_mjcf(robot: Robot, *, timestep: float = 5e-4, integrator: str = "RK4",
            name: str = "cr_jax_robot") -> str:
    """The robot as a MuJoCo model: MJCF XML for `mujoco.MjModel.from_xml_string`.

    A rigid-link approximation: each subsegment i (length L0_i) is two rigid halves joined at
    its midpoint by three hinges, two bending and one twist. MuJoCo is not needed to write
    the XML (it is an optional dependency, `pip install "cr_jax[mujoco]"`).

    **Arguments:**
    - `robot`: a `Robot` with concrete (not traced) fields.
    - `timestep`: the integration step, s (default 5e-4). RK4 is explicit: it is stable only
      while ω_max·timestep < 2.8 or so (ω_max = 2π `modal_analysis(robot).frequencies[-1]`,
      the stiffest mode). For the paper robot f_max ≈ 604 Hz (ζ ≈ 0.16): 7e-4 s is stable,
      8e-4 s is not (at rest a small disturbance grows 23 % per step).
    - `integrator`: one of `MJCF_INTEGRATORS` ("Euler", "RK4", "implicit", "implicitfast");
      default "RK4".
    - `name`: the model's name.

    **Returns:** the MJCF XML, a `str`. In it (SI units, angles in rad):

    - bodies `disk_1`..`disk_N`, each a child of the previous one (`disk_1` of the world,
      which is the base disk 0 and the base frame of cr_jax: robot axis +z, straight at
      qpos = 0). Disk i's body frame is cr_jax's disk frame i; its mass `disk_mass[i-1]` and
      inertia diag(`disk_inertia_radial`, `disk_inertia_radial`, `disk_inertia_axial`) sit at
      its origin, the disk centre, as in cr_jax.
    - per disk i, three hinges at the midpoint (0, 0, -L0/2) of subsegment i, in this order:
      `bend_beta_i` (axis +y), `bend_gamma_i` (axis -x), `twist_i` (axis +z of the distal
      half). qpos (3N,) reshaped to (N, 3) and divided by (L0, L0, 1) is cr_jax's q (β, γ [1/m],
      ε [rad]) to first order in the angles. Joint stiffness E·Jxx/L0, E·Jxx/L0, G·Jzz/L0
      (N m/rad) and damping C_b/L0, C_b/L0, C_t (N m s/rad): the same elastic energy and
      Kelvin–Voigt dissipation as cr_jax at small angles.
    - sites `hole_{i}_{j}` at the hole of cable j (1..C) in disk i (0..tie disk of j); tendons
      `cable_j`, spatial, straight from hole to hole as cr_jax's cable segments.
    - actuators `tension_j` (motors on `cable_j`, gear -1): the control `data.ctrl[j-1]` is the
      tension in cable j, N, as cr_jax's `tensions[j-1]`; positive pulls the cable in, and the
      range [0, 1e6] N keeps a cable from pushing.
    - gravity `robot.gravity` (m/s², base frame); geoms are drawn only (no mass, no contact).

    **How the model differs from cr_jax:**

    - *Hinge instead of arc.* cr_jax bends each subsegment as a constant-curvature arc; here
      the two halves are straight and meet at a hinge at the midpoint. The disk frames agree to
      first order in the bend angle θ = L0 |κ| (the arc's virtual displacements are rotations
      about its midpoint), so stiffness, mass matrix, natural frequencies and small gravity
      sags agree; at finite θ the disk sits closer to the base (its axial offset is
      L0 (1 + cos θ)/2 instead of L0 sin θ/θ, a shortening of L0 θ²/12 per subsegment) and
      the hinge angles are not the arc's rotation exp(hat(L0 (-γ, β, 0))) but the product of
      two rotations (the same to first order).
    - *Cable moment arm.* The cable runs along straight chords between the holes in both
      models, but the holes sit on disks placed by the hinge, so the chord's length changes
      differently with the bend: its moment arm about the hinge, r cos(θ/2) + (L0/2) sin(θ/2)
      ≈ r + L0 θ/4 for a hole at radius r on the inside of the bend, against the arc's
      r + L0 θ/12. A tension bends the hinge model more, by a relative moment of about
      L0 θ/(6 r): for the paper robot under 5 N in cable 1 (θ ≈ 7-9° per subsegment) the
      cable's moments are 5-6 % larger and the tip lies 9.6 mm from cr_jax's frictionless
      equilibrium (its tip moves 150 mm).
    - *No friction.* MuJoCo's tendons have no belt friction where the cable wraps over a disk:
      the tension is the same along the whole cable (cr_jax with `friction_bound="none"`, a
      frictionless robot); cr_jax's static friction bounds and dynamic friction (sat(ḋ/ḋ_sat))
      have no counterpart here.
    - *Tension as the input*, in both: no cable stretch. The actuator's range clamps a
      negative control to 0, where cr_jax counts a negative tension as a slack cable.
    """
    robot = _check_arguments(robot, timestep, integrator, name)
    root = ET.Element("mujoco", model=name)
    ET.SubElement(root, "compiler", angle="radian", inertiafromgeom="false", autolimits="true")
    ET.SubElement(root, "option", timestep=_num(timestep), integrator=integrator,
                  gravity=_vec(robot.gravity))
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "geom", contype="0", conaffinity="0", rgba="0.7 0.7 0.75 1")
    ET.SubElement(default, "site", size="0.0005")
    world = ET.SubElement(root, "worldbody")
    _add_chain(world, robot)
    _add_cables(root, robot)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")
