"""Modal analysis: small oscillations about a static equilibrium.

Linearising M(q) q̈ = V(q, q̇) about an equilibrium q* at rest gives M* δq̈ + C δq̇ + K δq = 0
with M* = M(q*), K = −∂Q_static/∂q at q* (elastic, gravity, cables at their applied tensions,
external loads; velocity products are quadratic in q̇ and drop out) and C the Kelvin–Voigt
damping. The natural frequencies and mode shapes solve K φ = ω² M* φ. K is symmetric when the
loads are conservative (no friction: V + T·ℓ is a potential); with a frozen friction factor it is
not, and the general eigenproblem is solved instead.

Each mode is classified by where its strain energy lives: φᵀ K_el φ split into the β (bending in
the x0–z0 plane of the base frame, the plane of gravity and of cable 1), γ (bending out of that
plane) and ε (twist) coordinates; the largest share names it. Dynamic friction (sat(ḋ/ḋ_sat))
is zero at rest, so it does not change the frequencies; near rest it acts as a strong viscous
damper (see `damping_ratios`, which leaves it out).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model import (
    ExternalLoad,
    Robot,
    check_robot,
    damping_forces,
    friction_sign,
    mass_matrix,
    static_forces,
)
from .._statics import StaticsSolver, solve_statics
from .._validation import check_configuration, check_tensions

MODE_KINDS = ("in-plane bending", "out-of-plane bending", "torsion")


class ModalResult(eqx.Module):
    """Natural modes about the equilibrium `q` (N, 3), sorted by frequency.

    - `frequencies` (3N,) Hz (undamped natural frequencies ω/2π).
    - `mode_shapes` (3N, N, 3): φ_n in coordinate units (β, γ [1/m], ε [rad]), mass-normalised
      (φᵀ M φ = 1).
    - `energy_fractions` (3N, 3): shares of φᵀ K_el φ in (β, γ, ε).
    - `damping_ratios` (3N,): Kelvin–Voigt damping ratios φᵀ C φ / (2 ω) of each mode.
    - `kinds`: tuple of 3N strings from `MODE_KINDS`.
    - `mass_matrix`, `stiffness_matrix` (3N, 3N).
    """

    q: jax.Array
    frequencies: jax.Array
    mode_shapes: jax.Array
    energy_fractions: jax.Array
    damping_ratios: jax.Array
    mass_matrix: jax.Array
    stiffness_matrix: jax.Array
    kinds: tuple[str, ...] = eqx.field(static=True)

    def of_kind(self, kind: str) -> jax.Array:
        """Frequencies (Hz) of the modes of one kind, ascending."""
        if kind not in MODE_KINDS:
            raise ValueError(f"kind must be one of {MODE_KINDS}, got {kind!r}")
        idx = [i for i, k in enumerate(self.kinds) if k == kind]
        return self.frequencies[np.asarray(idx, dtype=int)]


def static_stiffness(robot: Robot, q: jax.Array, tensions: jax.Array, friction_bound="none",
                     load: ExternalLoad | None = None) -> jax.Array:
    """K = −∂Q_static/∂q (3N, 3N) at q (N, 3) for tensions (C,) N, with the friction bound
    `friction_bound` (as in `solve_statics`: a mode name or the factor s) held fixed; units of Q per
    unit of each coordinate."""
    s = friction_sign(robot, friction_bound)

    def force(x):
        return static_forces(robot, x, tensions, s, None, load)[0]

    n3 = q.size
    return -jax.jacfwd(force)(q).reshape(n3, n3)


@eqx.filter_jit
def _linearise(robot, q, tensions, s, load):
    return mass_matrix(robot, q), static_stiffness(robot, q, tensions, s, load)


def modal_analysis(
    robot: Robot,
    tensions=None,
    *,
    q=None,
    friction_bound="none",
    load: ExternalLoad | None = None,
    solver: StaticsSolver | None = None,
) -> ModalResult:
    """Natural frequencies and mode shapes about a static equilibrium.

    **Arguments:**
    - `tensions` (C,) N applied at the base (default zero).
    - `q`: the equilibrium (N, 3) or a `StaticsSolution`; default: `solve_statics(robot,
      tensions, friction_bound=friction_bound, load=load, solver=solver)`. Any q is accepted (the
      linearisation is then about a non-equilibrium point, which the caller vouches for).
    - `friction_bound`: the friction bound (as in `solve_statics`: "none", "loading", "unloading" or
      a factor s), frozen in the stiffness; default "none" — the dynamics' own equilibrium,
      since dynamic friction vanishes at rest.
    - `load`: optional `ExternalLoad`.
    - `solver`: the `StaticsSolver` settings of the equilibrium solve (when `q` is not given).

    **Returns:** a `ModalResult`.
    """
    check_robot(robot)
    if tensions is None:
        tensions = np.zeros(robot.n_cables)
    tensions = check_tensions(robot, tensions)
    if q is None:
        q = solve_statics(robot, tensions, friction_bound=friction_bound, load=load,
                          solver=solver).q
    q = check_configuration(robot, q, "q")
    s = friction_sign(robot, friction_bound)
    mass, stiff = (np.asarray(a) for a in _linearise(robot, q, tensions, s, load))
    n3 = mass.shape[0]
    # Cholesky reduction: L⁻¹ K L⁻ᵀ has the same eigenvalues ω² and is symmetric when K is.
    chol = np.linalg.cholesky(mass)
    linv = np.linalg.inv(chol)
    reduced = linv @ stiff @ linv.T
    asym = np.max(np.abs(reduced - reduced.T)) / max(np.max(np.abs(reduced)), 1e-300)
    if asym < 1e-8:
        lam, vec = np.linalg.eigh(0.5 * (reduced + reduced.T))
    else:  # non-conservative (frozen friction): general eigenproblem, real parts
        lam, vec = np.linalg.eig(reduced)
        lam, vec = lam.real, vec.real
    order = np.argsort(lam)
    lam, vec = lam[order], vec[:, order]
    if lam[0] <= 0:
        raise ValueError(
            "modal_analysis: the linearised stiffness is not positive definite at q "
            f"(smallest eigenvalue {lam[0]:.3e}): q is not a stable equilibrium"
        )
    phi = linv.T @ vec  # back to coordinates; φᵀ M φ = I
    phi = phi / np.sqrt(np.einsum("in,ij,jn->n", phi, mass, phi))[None, :]
    omega = np.sqrt(lam)
    k_el = np.asarray(robot.stiffness).reshape(n3)
    strain = (k_el[:, None] * phi**2).reshape(robot.n_disks, 3, n3).sum(axis=0)  # (3, 3N)
    fractions = (strain / strain.sum(axis=0, keepdims=True)).T
    c_diag = np.asarray(-damping_forces(robot, jnp.ones((robot.n_disks, 3)))).reshape(n3)
    zeta = np.einsum("in,i,in->n", phi, c_diag, phi) / (2.0 * omega)
    kinds = tuple(MODE_KINDS[int(np.argmax(f))] for f in fractions)
    # Sign convention: the largest component of each mode shape is positive.
    big = np.argmax(np.abs(phi), axis=0)
    phi = phi * np.sign(phi[big, np.arange(n3)])[None, :]
    return ModalResult(
        q=q,
        frequencies=jnp.asarray(omega / (2.0 * np.pi)),
        mode_shapes=jnp.asarray(phi.T.reshape(n3, robot.n_disks, 3)),
        energy_fractions=jnp.asarray(fractions),
        damping_ratios=jnp.asarray(zeta),
        mass_matrix=jnp.asarray(mass),
        stiffness_matrix=jnp.asarray(stiff),
        kinds=kinds,
    )
