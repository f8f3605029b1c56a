"""Test helpers: independent reference formulas (numpy), finite differences, a small Newton
minimiser, and module-level jitted wrappers so that every test module shares one compilation.

Nothing here reuses cr_jax's solver; the references are written from the paper and docs/model.md.
"""

from __future__ import annotations

import functools
import importlib.util
import math
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

import cr_jax
from cr_jax.model import friction_sign

# ---------------------------------------------------------------------------------------------
# Shared compiled functions (jax.jit caches per input structure, so all robots of the same size
# share a compilation). The friction mode is always passed as the array s (N-1, C) so that the
# three modes share one compiled function.

fk = jax.jit(cr_jax.model.forward_kinematics)
partial_velocities = jax.jit(cr_jax.model.partial_velocities)
local_transform = jax.jit(cr_jax.model.local_transform)


@jax.jit
def cable_forces(robot, q, tensions, s):
    kin = cr_jax.model.forward_kinematics(q, robot.segment_length)
    return cr_jax.model.cable_forces(robot, kin, tensions, friction=s)


@jax.jit
def generalized_forces(robot, q, tensions, s):
    return cr_jax.model.generalized_forces(robot, q, tensions, friction=s)


def sign(robot, mode):
    return friction_sign(robot, mode)


tensions_exact = jax.jit(cr_jax.model.segment_tensions_exact)
tensions_iterated = jax.jit(cr_jax.model.segment_tensions_iterated, static_argnums=4)


@jax.jit
def geometry(robot, q):
    """Hole positions (N+1, C, 3), directions f (N, C, 3), segment lengths d (N, C), contact
    angles η (N-1, C) and cable lengths ℓ (C,) at coordinates q."""
    kin = cr_jax.model.forward_kinematics(q, robot.segment_length)
    f, d = cr_jax.model.cable_segments(robot, kin)
    return (
        cr_jax.model.hole_positions(robot, kin),
        f,
        d,
        cr_jax.model.contact_angles(f),
        cr_jax.model.cable_lengths(robot, kin),
    )


@jax.jit
def segment_tensions(robot, q, applied, s):
    kin = cr_jax.model.forward_kinematics(q, robot.segment_length)
    return cr_jax.model.segment_tensions(robot, kin, applied, friction=s)


# ---------------------------------------------------------------------------------------------
# Rotations and closed forms (numpy, float64).


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(a: float) -> np.ndarray:
    """Right-handed rotation about y: Ry(θ) ẑ = (sin θ, 0, cos θ)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def vee_np(m: np.ndarray) -> np.ndarray:
    return 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def arc_closed_form(beta: float, gamma: float, eps: float, length: float):
    """Eq. (8) (position) and Rz(φ) Ry(θ) Rz(ε − φ) (eq. 9 with a right-handed Ry), for k > 0."""
    k = math.hypot(beta, gamma)
    phi = math.atan2(gamma, beta)
    theta = k * length
    p = np.array(
        [
            math.cos(phi) * (1.0 - math.cos(theta)) / k,
            math.sin(phi) * (1.0 - math.cos(theta)) / k,
            math.sin(theta) / k,
        ]
    )
    rot = rot_z(phi) @ rot_y(theta) @ rot_z(eps - phi)
    tangent = np.array(
        [math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)]
    )
    return p, rot, tangent


def chain_closed_form(q: np.ndarray, lengths: np.ndarray):
    """Disk poses by eqs. (13)-(14) from the closed-form local transforms (numpy)."""
    rots = [np.eye(3)]
    pos = [np.zeros(3)]
    for (b, g, e), length in zip(np.asarray(q), np.asarray(lengths)):
        p, r, _ = arc_closed_form(b, g, e, length)
        pos.append(pos[-1] + rots[-1] @ p)
        rots.append(rots[-1] @ r)
    return np.array(rots), np.array(pos)


def arc_series(x: float, derivative: int = 0, terms: int = 40):
    """s, a, b of `arc_coefficients` (and their derivatives d^m/dx^m, x = θ²) as power series.

    s = Σ (-x)^n/(2n+1)!, a = Σ (-x)^n/(2n+2)!, b = Σ (-x)^n/(2n+3)!. For x <= ~10 the terms are
    bounded by ~2 and the sum is accurate to a few ulp in float64; exact (math.factorial) integer
    coefficients make it an independent high-precision reference.
    """
    out = []
    for offset in (1, 2, 3):
        total = 0.0
        for n in range(derivative, terms):
            falling = math.prod(range(n - derivative + 1, n + 1))  # n!/(n-m)!
            total += (-1) ** n * falling * x ** (n - derivative) / math.factorial(2 * n + offset)
        out.append(total)
    return tuple(out)


# ---------------------------------------------------------------------------------------------
# Finite differences.


def central_jacobian(fun, x: np.ndarray, h: float) -> np.ndarray:
    """∂fun/∂x by central differences, shape fun(x).shape + x.shape. Error O(h²)."""
    x = np.asarray(x, dtype=np.float64)
    f0 = np.asarray(fun(x))
    jac = np.zeros(f0.shape + x.shape)
    for idx in np.ndindex(x.shape):
        e = np.zeros_like(x)
        e[idx] = h
        jac[(Ellipsis, *idx)] = (np.asarray(fun(x + e)) - np.asarray(fun(x - e))) / (2.0 * h)
    return jac


def random_q(rng: np.random.Generator, n: int, curvature: float = 20.0, twist: float = 0.4):
    """Random coordinates: curvatures uniform in ±curvature 1/m, twists in ±twist rad."""
    q = rng.uniform(-1.0, 1.0, (n, 3))
    return q * np.array([curvature, curvature, twist])


# ---------------------------------------------------------------------------------------------
# Potential energy and an independent minimiser (damped Newton on autodiff derivatives).


def potential(robot, q, tensions):
    """V(q) + Σ_j T_j ℓ_j(q): elastic + gravity + constant-tension cables (frictionless)."""
    kin = cr_jax.model.forward_kinematics(q, robot.segment_length)
    return (
        cr_jax.model.elastic_energy(robot, q)
        + cr_jax.model.gravity_energy(robot, kin)
        + jnp.dot(tensions, cr_jax.model.cable_lengths(robot, kin))
    )


@jax.jit
def potential_and_gradient(robot, q_flat, tensions):
    n = robot.n_disks
    return jax.value_and_grad(lambda x: potential(robot, x.reshape(n, 3), tensions))(q_flat)


def potential_hessian(robot, q_flat, tensions, h=1e-4):
    """Hessian of V + T·ℓ by central differences of the autodiff gradient (symmetrised).

    Step h = 1e-4 in units of q (1e-4 1/m of curvature ≈ 3e-6 rad per subsegment): truncation
    ~h² relative, round-off ~1e-16 |g| / h; eigenvalues are good to ~1e-8 relative.
    """
    q_flat = np.asarray(q_flat, dtype=np.float64)
    tensions = jnp.asarray(tensions, dtype=jnp.float64)
    m = q_flat.size
    hess = np.zeros((m, m))
    for k in range(m):
        e = np.zeros(m)
        e[k] = h
        gp = np.asarray(potential_and_gradient(robot, jnp.asarray(q_flat + e), tensions)[1])
        gm = np.asarray(potential_and_gradient(robot, jnp.asarray(q_flat - e), tensions)[1])
        hess[:, k] = (gp - gm) / (2 * h)
    return 0.5 * (hess + hess.T)


def minimise_potential(robot, tensions, q0=None, max_iter=100):
    """Minimise V + T·ℓ by damped Newton (finite-difference Hessian of the autodiff gradient)
    with an Armijo line search: independent of cr_jax's solver. Stops when the Newton step is
    below 1e-13 rad of bend/twist per subsegment (the FD Hessian only slows the final
    convergence from quadratic to fast linear; the fixed point is the exact stationary point)."""
    n = robot.n_disks
    tensions = jnp.asarray(tensions, dtype=jnp.float64)
    angle = angle_scale(robot).reshape(-1)
    q = np.zeros(3 * n) if q0 is None else np.asarray(q0, dtype=np.float64).reshape(-1)
    for _ in range(max_iter):
        val, grad = (np.asarray(a) for a in potential_and_gradient(robot, jnp.asarray(q),
                                                                   tensions))
        hess = potential_hessian(robot, q, tensions)
        eig = np.linalg.eigvalsh(hess)
        shift = 0.0 if eig[0] > 0 else 1.1 * (-eig[0]) + 1e-12 * eig[-1]
        step = -np.linalg.solve(hess + shift * np.eye(3 * n), grad)
        size = np.max(np.abs(step * angle))
        if size > 0.2:  # at most 0.2 rad of bend/twist per subsegment per step
            step *= 0.2 / size
            size = 0.2
        if size < 1e-13:
            return q.reshape(n, 3)
        alpha = 1.0
        if size > 1e-6:  # line search while V differences are above round-off
            for _ in range(30):
                trial = float(potential_and_gradient(robot, jnp.asarray(q + alpha * step),
                                                     tensions)[0])
                if trial <= val + 1e-4 * alpha * np.dot(grad, step):
                    break
                alpha *= 0.5
        q = q + alpha * step
    raise RuntimeError("independent minimiser did not converge")


# ---------------------------------------------------------------------------------------------
# Statics on the paper robot, cached (one compilation of solve_statics for all 8-disk robots).


@functools.cache
def paper_solution(tensions=(0.0, 0.0, 0.0), friction="loading", gravity=True):
    robot = cr_jax.paper_robot() if gravity else cr_jax.paper_robot(gravity=(0.0, 0.0, 0.0))
    return cr_jax.solve_statics(
        robot, jnp.asarray(tensions, dtype=jnp.float64), friction_bound=friction
    )


def statics_tip(robot, tensions, s):
    """Tip position of the equilibrium (default throw=True: it must also work under jit/AD)."""
    return cr_jax.solve_statics(robot, tensions, friction_bound=s).tip_position


# One forward-mode program gives the derivatives w.r.t. every Robot leaf and the tensions.
statics_tip_jacfwd = jax.jit(jax.jacfwd(statics_tip, argnums=(0, 1)))


def angle_scale(robot) -> np.ndarray:
    """(N, 3) factors turning coordinates into radians: (L0, L0, 1)."""
    length = np.asarray(robot.segment_length)
    return np.stack([length, length, np.ones_like(length)], -1)


def load_script(name: str):
    """The module `scripts/<name>.py` (the scripts are not a package), for tests that use the
    code of a script: the notebook runner, the convergence study."""
    path = pathlib.Path(__file__).resolve().parents[1] / "scripts" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
