"""Kane's equations of motion (paper eqs. 42-48, corrected as in docs/model.md).

For coordinates q (N, 3) = (β [1/m], γ [1/m], ε [rad]) per subsegment and rates q̇ (N, 3),

    M_wgt(q) q̈ = V_wgt(q, q̇),

    M_kl = Σ_i m_i v_{i,k}·v_{i,l} + ω_{i,k}·I_i ω_{i,l},       I_i = R_i diag(Ixx, Ixx, Izz) R_iᵀ,
    V_k  = Σ_i ω_{i,k}·(M_i − I_i α⁰_i − ω_i × I_i ω_i) + v_{i,k}·(F_i − m_i a⁰_i),

with a⁰, α⁰ the disk accelerations at q̈ = 0 (the velocity-product terms of eq. 43): the second
directional derivative of the pose chain along q̇, a⁰ = p̈ and α⁰ = vee(R̈ Rᵀ) at q̈ = 0, computed
by the serial velocity/acceleration recursion of `chain_motion`. The partial velocities are the
true ones of `partial_velocities` (not eq. 12), which makes these equations identical to
Lagrange's for conservative loads (tested). `kane_state` forms M from composite inertias
(`mass_matrix_composite`, equal to the sum above) and never the O(N²) partial velocities: the
vector field of `simulate` is dominated by the number of small XLA kernels, not by flops.

Active loads (N, 3 generalized or as disk wrenches):

- elastic −K q (`Robot.stiffness`, the gradient of the strain energy, docs/model.md);
- Kelvin–Voigt damping −(C_b L0 β̇, C_b L0 γ̇, C_t ε̇) (Rayleigh function
  ½ C_b L0 (β̇² + γ̇²) + ½ C_t ε̇²; equals eqs. 52-54 in the plane);
- gravity m g at the disk centres; external loads (`ExternalLoad`);
- cables with dynamic belt friction: across contact i of cable j the tension changes as
  T_{i+1} = T_i (1 + s t)/(1 − s t), t = tanh(μη/2), with s = sat(ḋ_dsk,i,j / ḋ_sat)
  (eqs. 34-38 with the sign of eq. 37 corrected, docs/model.md). ḋ_dsk,i,j is the rate of
  change of cable j's length distal of disk i, the sum of ḋ over segments i+1..tie (eq. 36);
  it is negative while the cable is pulled in, which gives s < 0 ("loading", tension falls
  toward the tip) — the convention of the statics. sat(x) = clip(x, −1, 1) as in eq. 38.

Power bookkeeping (all in W, exact identities of the model, used by the energy outputs):

- actuator power P_cable = −Σ_j T_app,j ℓ̇_j (ℓ_j the cable's path length base→tie);
- the power of the cable wrenches on the disks is Q_cable·q̇ = −Σ_{i,j} T_ij ḋ_ij, so the
  friction power P_fric = Q_cable·q̇ − P_cable = −Σ_{contacts} ΔT · ḋ_dsk ≤ 0 (ΔT = s |F_fr| has
  the sign of ḋ_dsk);
- damping power P_damp = Q_damp·q̇ ≤ 0; external power P_ext = Σ F_ext·ṗ + M_ext·ω.

Then d/dt (T_kin + V_elastic + V_gravity) = P_cable + P_fric + P_damp + P_ext.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from . import _vec3 as v3
from ._cables import cable_segments, cable_wrenches, contact_angles
from ._forces import disk_wrenches, elastic_energy, gravity_energy
from ._friction import sliding_rates
from ._inertia import disk_inertias, mass_matrix_composite
from ._kinematics import (
    Kinematics,
    forward_kinematics,
    generalized_forces_from_wrenches,
    vee,
)
from ._linalg import cholesky_solve, cholesky_upper
from ._motion import chain_motion, disk_velocities, segment_rates_from
from ._options import ModelOptions, model_options
from ._robot import Robot


def kinetic_energy(robot: Robot, q: jax.Array, qd: jax.Array) -> jax.Array:
    """T = ½ Σ m_i |v_i|² + ½ ω_i·I_i ω_i, J."""
    kin = forward_kinematics(q, robot.segment_length)
    vel, omega = disk_velocities(kin, qd)
    inertia = disk_inertias(robot, kin)
    return 0.5 * jnp.sum(robot.disk_mass * jnp.sum(vel * vel, -1)) + 0.5 * jnp.einsum(
        "ia,iab,ib->", omega, inertia, omega
    )


def potential_energy(robot: Robot, q: jax.Array) -> jax.Array:
    """Elastic plus gravitational potential energy, J."""
    kin = forward_kinematics(q, robot.segment_length)
    return elastic_energy(robot, q) + gravity_energy(robot, kin)


class KaneState(eqx.Module):
    """Everything the equations of motion compute at one state (q, q̇, applied tensions).

    - `mass_matrix` (3N, 3N); `forcing` (N, 3): V_wgt (eq. 48), generalized-force units.
    - `kinematics`: the `Kinematics` at q; `disk_velocities`, `disk_angular_velocities` (N, 3).
    - `segment_tensions` (N, C) N; `friction_factor` s (N-1, C) in [-1, 1] (0 where no contact);
      `sliding_rate` ḋ_dsk (N-1, C) m/s; `segment_rates` ḋ (N, C) m/s.
    - `kinetic` J; `power_cable`, `power_friction`, `power_damping`, `power_external` W.
    - `friction_state_rate` ζ̇ (N-1, C) 1/s of the "stiction" law (None for the other laws);
      `presliding_energy` E_b J (0 for the other laws); `power_dissipation` W >= 0, the part
      of −P_fric turned into heat (−P_fric − Ė_b; = −P_fric for the memoryless laws).
    """

    mass_matrix: jax.Array
    forcing: jax.Array
    kinematics: Kinematics
    disk_velocities: jax.Array
    disk_angular_velocities: jax.Array
    segment_tensions: jax.Array
    friction_factor: jax.Array
    sliding_rate: jax.Array
    segment_rates: jax.Array
    kinetic: jax.Array
    power_cable: jax.Array
    power_friction: jax.Array
    power_damping: jax.Array
    power_external: jax.Array
    friction_state_rate: jax.Array | None
    presliding_energy: jax.Array
    power_dissipation: jax.Array

    def accelerations(self) -> jax.Array:
        """q̈ = M⁻¹ V, (N, 3) (Cholesky: M is symmetric positive definite)."""
        n3 = self.mass_matrix.shape[0]
        return spd_solve(self.mass_matrix, self.forcing.reshape(n3)).reshape(self.forcing.shape)


@jax.custom_jvp
def spd_solve(a: jax.Array, b: jax.Array) -> jax.Array:
    """x = a⁻¹ b for symmetric positive definite a (n, n) and b (n,), by Cholesky."""
    return cholesky_solve(cholesky_upper(a), b)


@spd_solve.defjvp
def _spd_solve_jvp(primals, tangents):
    # dx = a⁻¹ (db − da x) reuses the factorization of the primal a. JAX's own rule
    # differentiates the factorization, and under `jacfwd` (the implicit solvers' Jacobians)
    # that becomes a batch of triangular solves, far slower on CPU than one solve with many
    # right-hand sides.
    a, b = primals
    da, db = tangents
    factor = cholesky_upper(a)
    x = cholesky_solve(factor, b)
    return x, cholesky_solve(factor, db - da @ x)


def damping_forces(robot: Robot, qd: jax.Array) -> jax.Array:
    """Kelvin–Voigt generalized damping −(C_b L0 β̇, C_b L0 γ̇, C_t ε̇), (N, 3)."""
    cb = robot.bending_damping * robot.segment_length
    ct = jnp.broadcast_to(robot.torsion_damping, cb.shape)
    return -jnp.stack([cb, cb, ct], -1) * qd



def dynamic_tensions(robot: Robot, applied: jax.Array, f: jax.Array, seg_rates: jax.Array,
                     options: ModelOptions, friction_state: jax.Array | None = None):
    """Segment tensions with dynamic belt friction (eqs. 33-38) of the friction law
    `options.friction` (`AbstractFrictionLaw.contact_friction`).

    `applied` (C,) N at the base; `f` (N, C, 3) segment directions; `seg_rates` ḋ (N, C) m/s;
    `friction_state` the law's state (the "stiction" law's ζ (N-1, C); default zeros:
    unstressed contacts; ignored by the laws without a state).
    Returns (ḋ_dsk (N-1, C) m/s, s (N-1, C), tensions (N, C) N, `FrictionStateRates` or None).
    """
    slide = sliding_rates(robot, seg_rates)
    eta = contact_angles(f)
    law = options.friction
    state = check_friction_state(robot, law, friction_state, slide.dtype) if law.state_size \
        else None
    s, seg, rates = law.contact_friction(robot, applied, eta, slide, state,
                                         options.friction_iterations)
    return slide, s, seg, rates


def check_friction_state(robot: Robot, law, friction_state, dtype) -> jax.Array:
    """The state of the friction law `law` (`AbstractFrictionLaw.state_shape`, the "stiction"
    law's ζ (N-1, C)): zeros for None, else the array (shape checked)."""
    shape = law.state_shape(robot)
    if friction_state is None:
        return jnp.zeros(shape, dtype)
    zeta = jnp.asarray(friction_state, dtype)
    if zeta.shape != shape:
        raise ValueError(f"friction_state must have shape {shape}, got {zeta.shape}")
    return zeta


def kane_state(
    robot: Robot,
    q: jax.Array,
    qd: jax.Array,
    tensions: jax.Array,
    options: ModelOptions | None = None,
    *,
    friction_state: jax.Array | None = None,
) -> KaneState:
    """Mass matrix, forcing vector and power terms at (q, q̇) for applied tensions (C,) N.

    **Arguments:**
    - `q`, `qd` (N, 3); `tensions` (C,) N at the base (negative values count as a slack cable).
    - `options`: a `ModelOptions` — the friction law (an `AbstractFrictionLaw`:
      `SaturatedFriction` "sat", dynamic belt friction with sat(ḋ_dsk/ḋ_sat), eqs. 33-38;
      `SmoothFriction` "smooth", the same with the C¹ `smooth_saturation`; `Stiction`
      "stiction"; `NoFriction` "none"), Kelvin–Voigt damping on/off, `friction_iterations`
      (None for the exact limit of the friction fixed point, or the paper's number of rounds)
      and an optional `ExternalLoad` (base-frame forces at the disk centres, moments). Default
      `ModelOptions()`.
    - `friction_state`: the friction law's state, ζ (N-1, C) of the "stiction" law (default
      zeros); ignored by the laws without a state.
    """
    options = model_options(options)
    damping, load = options.damping, options.load
    length = robot.segment_length
    applied = jnp.maximum(jnp.asarray(tensions, dtype=q.dtype), 0.0)

    # Velocities (ṗ, ω) and the accelerations at q̈ = 0 (p̈⁰, α⁰): the velocity-product terms
    # of eq. 43, by the O(N) recursion of `chain_motion` (never the O(N²) partial velocities).
    kin, vel, omega, acc0, alpha0 = chain_motion(q, qd, length)
    f, _ = cable_segments(robot, kin)
    d_rate = segment_rates_from(robot, kin, f, vel, omega)  # ḋ (eq. 35)

    mass = mass_matrix_composite(robot, kin)
    # I_i x = R_i diag(I) R_iᵀ x, as 3-vector products (no tiny dot kernels).
    inertia_diag = jnp.stack(
        [robot.disk_inertia_radial, robot.disk_inertia_radial, robot.disk_inertia_axial], -1)

    def inertia_times(x):
        return v3.matvec(rot, inertia_diag * v3.tmatvec(rot, x))

    rot = kin.rotations[1:]
    i_omega = inertia_times(omega)

    # Cable tensions with the dynamic friction factor.
    slide, s, seg, law = dynamic_tensions(robot, applied, f, d_rate, options, friction_state)
    fc, mc = cable_wrenches(robot, kin, f, seg)

    # All disk wrenches at q̈ = 0: inertial (eq. 45), gravity (eq. 27), cables, external.
    inertial = (-robot.disk_mass[:, None] * acc0, -inertia_times(alpha0) - v3.cross(omega, i_omega))
    forces, moments = disk_wrenches(robot, fc, mc, load, inertial)
    if load is not None:
        p_ext = jnp.sum(load.forces * vel) + jnp.sum(load.moments * omega)
    else:
        p_ext = jnp.zeros((), q.dtype)
    q_damp = damping_forces(robot, qd) if damping else jnp.zeros_like(q)
    forcing = (generalized_forces_from_wrenches(kin, forces, moments) + q_damp
               - robot.stiffness * q)

    kinetic = 0.5 * jnp.sum(robot.disk_mass * jnp.sum(vel * vel, -1)) + 0.5 * jnp.sum(
        omega * i_omega
    )
    # Power of the cable wrenches on the disks (= Q_cable·q̇ by virtual power) minus the power
    # the actuators put in, −Σ T_app ℓ̇: what friction takes out.
    p_on_disks = jnp.sum(fc * vel) + jnp.sum(mc * omega)
    length_rate = jnp.sum(d_rate * robot.segment_mask, axis=0)
    p_cable = -jnp.sum(applied * length_rate)
    p_friction = p_on_disks - p_cable
    return KaneState(
        mass_matrix=mass,
        forcing=forcing,
        kinematics=kin,
        disk_velocities=vel,
        disk_angular_velocities=omega,
        segment_tensions=seg,
        friction_factor=s,
        sliding_rate=slide,
        segment_rates=d_rate,
        kinetic=kinetic,
        power_cable=p_cable,
        power_friction=p_friction,
        power_damping=jnp.sum(q_damp * qd),
        power_external=p_ext,
        friction_state_rate=None if law is None else law.rate,
        presliding_energy=jnp.zeros((), q.dtype) if law is None else law.stored,
        power_dissipation=-p_friction if law is None else law.dissipation,
    )


class Observables(eqx.Module):
    """What an output sample reports, without the equations of motion (cheap to evaluate).

    `positions` (N, 3) m, `rotations` (N, 3, 3); `segment_tensions` (N, C) N; `friction_factor`
    (N-1, C); `kinetic`, `elastic`, `gravity` J; `power_cable`, `power_friction`,
    `power_damping` W (as in `KaneState`, with P_fric = −Σ (T_ij − T_app,j) ḋ_ij, the same
    quantity as Q_cable·q̇ − P_cable); `presliding_energy` J (the "stiction" law's stored E_b,
    else 0).
    """

    positions: jax.Array
    rotations: jax.Array
    segment_tensions: jax.Array
    friction_factor: jax.Array
    kinetic: jax.Array
    elastic: jax.Array
    gravity: jax.Array
    power_cable: jax.Array
    power_friction: jax.Array
    power_damping: jax.Array
    presliding_energy: jax.Array


def observables(robot: Robot, q: jax.Array, qd: jax.Array, tensions: jax.Array,
                options: ModelOptions | None = None, *, friction_state: jax.Array | None = None
                ) -> Observables:
    """Poses, tensions, energies and powers at (q, q̇) — one first-order forward-mode pass.
    `options` and `friction_state` as in `kane_state` (its load is not used: no external power
    is reported)."""
    options = model_options(options)
    damping = options.damping
    length = robot.segment_length
    applied = jnp.maximum(jnp.asarray(tensions, dtype=q.dtype), 0.0)

    def geometry(x):
        kin = forward_kinematics(x, length)
        f, d = cable_segments(robot, kin)
        return kin, f, d

    (kin, f, _), (dkin, _, d_rate) = jax.jvp(geometry, (q,), (qd,))
    rot = kin.rotations[1:]
    vel = dkin.positions[1:]
    omega = vee(jnp.einsum("nab,ncb->nac", dkin.rotations[1:], rot))
    _, s, seg, law = dynamic_tensions(robot, applied, f, d_rate, options, friction_state)
    inertia = disk_inertias(robot, kin)
    kinetic = 0.5 * jnp.sum(robot.disk_mass * jnp.sum(vel * vel, -1)) + 0.5 * jnp.einsum(
        "ia,iab,ib->", omega, inertia, omega)
    masked_rate = d_rate * robot.segment_mask
    q_damp = damping_forces(robot, qd) if damping else jnp.zeros_like(q)
    return Observables(
        positions=kin.positions[1:],
        rotations=rot,
        segment_tensions=seg,
        friction_factor=s,
        kinetic=kinetic,
        elastic=elastic_energy(robot, q),
        gravity=gravity_energy(robot, kin),
        power_cable=-jnp.sum(applied * jnp.sum(masked_rate, axis=0)),
        power_friction=-jnp.sum((seg - applied[None, :] * robot.segment_mask) * masked_rate),
        power_damping=jnp.sum(q_damp * qd),
        presliding_energy=jnp.zeros((), q.dtype) if law is None else law.stored,
    )



def forcing_vector(robot: Robot, q, qd, tensions, options: ModelOptions | None = None
                   ) -> jax.Array:
    """V_wgt(q, q̇) (N, 3) of eq. 48; `options` as in `kane_state`."""
    return kane_state(robot, q, qd, tensions, options).forcing


def accelerations(robot: Robot, q, qd, tensions, options: ModelOptions | None = None
                  ) -> jax.Array:
    """q̈ (N, 3) solving M_wgt q̈ = V_wgt; `options` as in `kane_state`."""
    return kane_state(robot, q, qd, tensions, options).accelerations()

