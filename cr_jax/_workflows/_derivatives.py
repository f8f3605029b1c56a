"""Derivatives of static equilibria: the tip Jacobian with respect to the cable tensions, and the
sensitivities of every disk pose to the robot's physical parameters.

All derivatives come from the implicit function theorem built into `solve_statics` (its
`custom_jvp`: dq* = -J_Q⁻¹ ∂Q/∂θ dθ at the equilibrium), never from unrolling the solver, so they
are exact up to the solver tolerance and cost one factorisation of the 3N x 3N Jacobian plus one
back-substitution per input direction.

- `tip_jacobian(robot, tensions)`: position (3, C) m/N and orientation (3, C) rad/N Jacobians at
  one equilibrium (forward mode over the C tensions; pure, works under `jit`/`vmap`/`grad`).
  The orientation Jacobian is the spatial angular-velocity Jacobian: a tension change dT turns
  the tip by the rotation vector `orientation @ dT` (base frame), i.e. dR = hat(orientation dT) R.
- `tip_jacobians(robot, tensions (B, C))`, `parameter_jacobian(robot, tensions)`,
  `parameter_jacobians(robot, tensions (B, C))`: one compiled kernel (`vmap` over chunks of
  `KERNEL_CHUNK` equilibria of `jacfwd` with respect to the tensions and the parameter leaves of
  `PARAMETER_LEAVES`), shared with the identification (`_identify.py`).
- `manipulability(J)`: Yoshikawa's measure sqrt(det(J Jᵀ)).

`jax.jacrev` / `jax.grad` also work through `solve_statics` directly (reverse mode: the implicit
JVP is linear in the tangents, so JAX transposes it); they pay off for scalar objectives of many
parameters.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._batching import as_batching, chunked_map
from .._model import Robot, check_robot, friction_sign
from .._statics import (
    StaticsSolution,
    StaticsSolver,
    check_converged,
    resolve_solver,
    solve_tensioned,
)
from .._validation import any_tracer, check_friction_iterations, check_tension_batch, check_tensions
from ._paths import per_step_friction

#: Robot leaves whose derivatives `parameter_jacobian` returns, with their units.
PARAMETER_LEAVES = {
    "youngs_modulus": "Pa",
    "shear_modulus": "Pa",
    "friction_coefficient": "1",
    "disk_mass": "kg",
    "hole_radius": "m",
    "gravity": "m/s^2",
}
#: Equilibria per call of the parameter-derivative kernel (one compilation for any batch).
KERNEL_CHUNK = 16


def _vee_rate(d_rot: jax.Array, rot: jax.Array) -> jax.Array:
    """Spatial angular rates (..., 3, K) from dR (..., 3, 3, K) and R (..., 3, 3): vee(dR Rᵀ)."""
    w = jnp.einsum("...abk,...db->...adk", d_rot, rot)
    return 0.5 * jnp.stack([w[..., 2, 1, :] - w[..., 1, 2, :], w[..., 0, 2, :] - w[..., 2, 0, :],
                            w[..., 1, 0, :] - w[..., 0, 1, :]], axis=-2)


class TipJacobian(eqx.Module):
    """Tip Jacobians with respect to the inputs u at an equilibrium: the tensions T (C,) N
    under `Tensions`, the base displacements Δ (C,) m under `Displacements`.

    - `position` (3, C) m/N or m/m: ∂p_tip/∂u (base frame).
    - `orientation` (3, C) rad/N or rad/m: spatial angular-velocity Jacobian, dR_tip =
      hat(orientation du) R_tip (rotation vector of the change, base frame).
    - `rotation` (3, 3, C) 1/N or 1/m: ∂R_tip/∂u, the full matrix derivative.
    - `solution`: the `StaticsSolution` they were evaluated at.
    - `stiffness_position` (3, C) m/N and `stiffness_orientation` (3, C) rad/N, under
      `Displacements` only (else None): the same with respect to each cable's axial stiffness
      E_t A_t (0 for an inextensible cable: the limit of the derivative as the stiffness
      grows without bound).

    Batched results (from `tip_jacobians`) have a leading batch axis on every field.
    """

    position: jax.Array
    orientation: jax.Array
    rotation: jax.Array
    solution: StaticsSolution
    stiffness_position: jax.Array | None = None
    stiffness_orientation: jax.Array | None = None

    @property
    def full(self) -> jax.Array:
        """(6, C): position rows on top of orientation rows."""
        return jnp.concatenate([self.position, self.orientation], axis=-2)


def manipulability(jacobian, rows=None) -> jax.Array:
    """Yoshikawa's manipulability sqrt(det(J Jᵀ)) of a Jacobian (..., m, C) (m <= C).

    `rows` selects rows first (e.g. `(0, 1)` for the lateral x0-y0 motion of the tip). A 3-cable
    robot of fixed length moves its tip on a surface, so the 3x3 position Jacobian is nearly
    singular and its measure is ~0; the lateral 2 x C block is the informative one.
    Units: the product of the selected singular values (e.g. m²/N² for two position rows).
    """
    j = jnp.asarray(jacobian)
    if rows is not None:
        j = j[..., tuple(rows), :]
    m, c = j.shape[-2], j.shape[-1]
    if m > c:
        raise ValueError(f"manipulability: need rows <= columns, got a {m} x {c} Jacobian")
    gram = j @ jnp.swapaxes(j, -1, -2)
    return jnp.sqrt(jnp.maximum(jnp.linalg.det(gram), 0.0))


# -- the tip Jacobian (forward mode over the tensions) ------------------------------------------
def tip_derivatives(solve, inputs) -> TipJacobian:
    """`TipJacobian` of the equilibrium `solve(inputs)` (anything with `tip_position` and
    `tip_rotation`) with respect to `inputs` (K,), by forward mode through its implicit
    derivatives: position (3, K), orientation (3, K), rotation (3, 3, K)."""
    def f(x):
        sol = solve(x)
        return (sol.tip_position, sol.tip_rotation), sol

    (d_pos, d_rot), sol = jax.jacfwd(f, has_aux=True)(inputs)
    return TipJacobian(position=d_pos, orientation=_vee_rate(d_rot, sol.tip_rotation),
                       rotation=d_rot, solution=sol)


def _tip_jacobian(robot, tensions, s, load, q0, iterations, solver):
    return tip_derivatives(
        lambda t: solve_tensioned(robot, t, s, iterations, load, q0, solver, False), tensions)


tip_jacobian_tensioned = eqx.filter_jit(_tip_jacobian)

#: Appended to the error of a derivative at an equilibrium that was not found.
AT_NON_EQUILIBRIUM = "; derivatives at a non-equilibrium are meaningless"


# -- the parameter-derivative kernel ------------------------------------------------------------
class ParameterJacobian(eqx.Module):
    """Derivatives of every disk pose at an equilibrium.

    - `solution`: the `StaticsSolution`.
    - `positions[name]` (N, 3, *shape) and `rotations[name]` (N, 3, 3, *shape): derivatives of the
      disk positions (m per unit) and rotations with respect to `name`, which is "tensions"
      (shape (C,), N) or a robot leaf of `PARAMETER_LEAVES` (its own shape and unit).

    Batched results carry a leading batch axis everywhere.
    """

    solution: StaticsSolution
    positions: dict
    rotations: dict

    def tip(self, name: str) -> jax.Array:
        """∂p_tip/∂name, (3, *shape) (leading batch axis if batched)."""
        batch = self.solution.disk_positions.ndim - 2
        return self.positions[name][(slice(None),) * batch + (-1,)]

    def relative(self, robot: Robot, name: str) -> jax.Array:
        """Sensitivity to a relative change of a leaf: Σ θ_k ∂p/∂θ_k, (..., N, 3) m (m per 100 %
        change of every entry of `name` at once, e.g. of all Young's moduli)."""
        value = jnp.asarray(getattr(robot, name))
        d = self.positions[name]
        axes = tuple(range(d.ndim - value.ndim, d.ndim))
        return jnp.sum(d * value, axis=axes) if axes else d * value


def _leaf_list(robot: Robot):
    return [getattr(robot, name) for name in PARAMETER_LEAVES]


def _full_derivatives(robot, tensions, s, iterations, solver):
    """One equilibrium and jacfwd of all disk poses w.r.t. (tensions, PARAMETER_LEAVES)."""
    names = tuple(PARAMETER_LEAVES)

    def f(z):
        t, leaves = z
        r = eqx.tree_at(_leaf_list, robot, list(leaves))
        sol = solve_tensioned(r, t, s, iterations, None, None, solver, False)
        return (sol.disk_positions, sol.disk_rotations), sol

    leaves = tuple(_leaf_list(robot))
    (d_pos, d_rot), sol = jax.jacfwd(f, has_aux=True)((tensions, leaves))
    positions = {"tensions": d_pos[0], **dict(zip(names, d_pos[1]))}
    rotations = {"tensions": d_rot[0], **dict(zip(names, d_rot[1]))}
    return ParameterJacobian(solution=sol, positions=positions, rotations=rotations)


@eqx.filter_jit
def _kernel(robot, tensions, s, iterations, solver):
    return jax.vmap(lambda t, f: _full_derivatives(robot, t, f, iterations, solver))(tensions, s)


def derivative_kernel(robot: Robot, tensions, s, friction_iterations=None, progress=None,
                      solver: StaticsSolver | None = None) -> ParameterJacobian:
    """The shared kernel: `ParameterJacobian` for a batch (B, C) of tensions with per-sample
    friction factors s (B, N-1, C), evaluated in chunks of `KERNEL_CHUNK` (numpy results), with
    the statics solver settings `solver` (a `StaticsSolver`, default `StaticsSolver()`).

    Runs eagerly (host loop over chunks); under a trace use `jax.vmap` of `tip_jacobian` or of
    `jax.jacfwd` of `solve_statics` directly."""
    if any_tracer(robot, tensions, s, solver):
        raise ValueError("the batched derivative helpers run eagerly; under jit/vmap/grad use "
                         "jax.vmap(tip_jacobian) or jax.jacfwd(solve_statics) directly")
    check_robot(robot)
    iterations = check_friction_iterations(friction_iterations)
    solver = resolve_solver(solver)
    t = np.asarray(tensions, dtype=np.float64)
    both = np.concatenate([t, np.asarray(s, dtype=np.float64).reshape(t.shape[0], -1)], axis=1)
    c = robot.n_cables
    shape = (robot.n_disks - 1, c)

    def run(chunk):
        return _kernel(robot, chunk[:, :c], chunk[:, c:].reshape(-1, *shape), iterations, solver)

    return chunked_map(run, both, KERNEL_CHUNK, progress, "derivatives")


def parameter_jacobians(
    robot: Robot, tensions, *, friction_bound="loading", friction_iterations: int | None = None,
    solver: StaticsSolver | None = None, batching=None, throw: bool = True,
) -> ParameterJacobian:
    """`ParameterJacobian` for a batch of tensions (B, C) N (leading batch axis B).

    `friction_bound`: one friction bound for all, or one per sample (a list of B mode names,
    or (B,) factors); `friction_iterations`, `solver`: as in `solve_statics`; `batching`: a
    `Batching` whose `progress` asks for a progress bar on stderr (default: for B >= 20,000;
    the chunks are `KERNEL_CHUNK` equilibria); `throw`: raise `NonConvergenceError` if an
    equilibrium was not found (False: read `result.solution.status`).
    """
    t = check_tension_batch(robot, tensions)
    s = np.asarray(per_step_friction(robot, friction_bound, t.shape[0]), dtype=np.float64)
    out = derivative_kernel(robot, t, s, friction_iterations, as_batching(batching).progress,
                            solver)
    if throw:
        check_converged(out, out.solution, "parameter_jacobians", AT_NON_EQUILIBRIUM)
    return out


def parameter_jacobian(
    robot: Robot, tensions, *, friction_bound="loading", friction_iterations: int | None = None,
    solver: StaticsSolver | None = None, throw: bool = True,
) -> ParameterJacobian:
    """Derivatives of all disk positions (N, 3) and rotations at the equilibrium for tensions (C,)
    N with respect to the tensions and to `PARAMETER_LEAVES`: Young's and shear moduli (N,) Pa,
    friction coefficient (), disk masses (N,) kg, hole radii (C,) m and gravity (3,) m/s².

    The arguments as in `solve_statics` (`friction_bound`, `friction_iterations`, `solver`,
    `throw`).

    Example: `parameter_jacobian(robot, T).tip("youngs_modulus")` is (3, N) m/Pa.
    """
    s = np.asarray(friction_sign(robot, friction_bound), dtype=np.float64)
    out = parameter_jacobians(robot, np.asarray(check_tensions(robot, tensions))[None],
                              friction_bound=s[None], friction_iterations=friction_iterations,
                              solver=solver, throw=throw)
    return jax.tree_util.tree_map(lambda x: x[0], out)


def tip_jacobians(
    robot: Robot, tensions, *, friction_bound="loading", friction_iterations: int | None = None,
    solver: StaticsSolver | None = None, batching=None, throw: bool = True,
) -> TipJacobian:
    """`TipJacobian`s for a batch of tensions (B, C) N (e.g. a workspace map), leading axis B.

    Evaluated by the shared derivative kernel (chunks of `KERNEL_CHUNK`); the arguments as in
    `parameter_jacobians` (with `throw=False`, read `result.solution.status`).
    """
    out = parameter_jacobians(robot, tensions, friction_bound=friction_bound,
                              friction_iterations=friction_iterations, solver=solver,
                              batching=batching, throw=throw)
    rot = out.solution.disk_rotations[:, -1]
    d_rot = out.rotations["tensions"][:, -1]
    return TipJacobian(position=out.positions["tensions"][:, -1],
                       orientation=np.asarray(_vee_rate(jnp.asarray(d_rot), jnp.asarray(rot))),
                       rotation=d_rot, solution=out.solution)
