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

from .._batching import chunked_map
from .._model import ExternalLoad, Robot, friction_sign
from .._statics import NonConvergenceError, StaticsSolution, solve_statics
from .._validation import (
    any_tracer,
    check_configuration,
    check_friction_iterations,
    check_tension_batch,
    check_tensions,
)
from ._sweep import per_step_friction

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
    """Tip Jacobians with respect to the applied tensions at an equilibrium.

    - `position` (3, C) m/N: ∂p_tip/∂T (base frame).
    - `orientation` (3, C) rad/N: spatial angular-velocity Jacobian, dR_tip = hat(orientation dT)
      R_tip (rotation vector of the change, base frame).
    - `rotation` (3, 3, C) 1/N: ∂R_tip/∂T, the full matrix derivative.
    - `solution`: the `StaticsSolution` they were evaluated at.

    Batched results (from `tip_jacobians`) have a leading batch axis on every field.
    """

    position: jax.Array
    orientation: jax.Array
    rotation: jax.Array
    solution: StaticsSolution

    @property
    def full(self) -> jax.Array:
        """(6, C): position rows on top of orientation rows (m/N, rad/N)."""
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
def _tip_jacobian(robot, tensions, s, load, q0, iterations):
    def f(t):
        sol = solve_statics(robot, t, friction=s, friction_iterations=iterations, load=load,
                            q0=q0, throw=False)
        return (sol.tip_position, sol.tip_rotation), sol

    (d_pos, d_rot), sol = jax.jacfwd(f, has_aux=True)(tensions)
    return TipJacobian(position=d_pos, orientation=_vee_rate(d_rot, sol.tip_rotation),
                       rotation=d_rot, solution=sol)


_tip_jacobian_jit = eqx.filter_jit(_tip_jacobian)


def _raise_if_failed(status, residual, what: str):
    if isinstance(status, jax.core.Tracer):
        return
    st = np.asarray(status)
    if np.any(st != 0):
        worst = float(np.max(np.asarray(residual)))
        raise NonConvergenceError(
            f"{what}: the statics solve did not converge (status {int(np.max(st))}, residual "
            f"{worst:.3e} N m); derivatives at a non-equilibrium are meaningless")


def tip_jacobian(
    robot: Robot,
    tensions,
    *,
    friction="loading",
    friction_iterations: int | None = None,
    load: ExternalLoad | None = None,
    q0=None,
    throw: bool = True,
) -> TipJacobian:
    """Jacobians of the tip position (3, C) m/N and orientation (3, C) rad/N with respect to the
    applied tensions (C,) N, at the equilibrium `solve_statics` finds (implicit differentiation).

    Arguments as in `solve_statics`. With `throw=True` a failed solve raises
    `NonConvergenceError`; with `throw=False` read `result.solution.status`.
    Pure: usable under `jit`, `vmap` (use `throw=False`) and differentiable again.
    """
    tensions = check_tensions(robot, tensions)
    iterations = check_friction_iterations(friction_iterations)
    s = jnp.asarray(friction_sign(robot, friction), dtype=jnp.float64)
    q0 = check_configuration(robot, q0)
    out = _tip_jacobian_jit(robot, jnp.asarray(tensions, dtype=jnp.float64), s, load, q0,
                            iterations)
    if throw:
        if isinstance(out.solution.status, jax.core.Tracer):
            out = eqx.error_if(out, out.solution.status != 0,
                               "tip_jacobian: the statics solve did not converge")
        else:
            _raise_if_failed(out.solution.status, out.solution.residual, "tip_jacobian")
    return out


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


def _full_derivatives(robot, tensions, s, iterations):
    """One equilibrium and jacfwd of all disk poses w.r.t. (tensions, PARAMETER_LEAVES)."""
    names = tuple(PARAMETER_LEAVES)

    def f(z):
        t, leaves = z
        r = eqx.tree_at(_leaf_list, robot, list(leaves))
        sol = solve_statics(r, t, friction=s, friction_iterations=iterations, throw=False)
        return (sol.disk_positions, sol.disk_rotations), sol

    leaves = tuple(_leaf_list(robot))
    (d_pos, d_rot), sol = jax.jacfwd(f, has_aux=True)((tensions, leaves))
    positions = {"tensions": d_pos[0], **dict(zip(names, d_pos[1]))}
    rotations = {"tensions": d_rot[0], **dict(zip(names, d_rot[1]))}
    return ParameterJacobian(solution=sol, positions=positions, rotations=rotations)


@eqx.filter_jit
def _kernel(robot, tensions, s, iterations):
    return jax.vmap(lambda t, f: _full_derivatives(robot, t, f, iterations))(tensions, s)


def derivative_kernel(robot: Robot, tensions, s, friction_iterations=None, progress=None):
    """The shared kernel: `ParameterJacobian` for a batch (B, C) of tensions with per-sample
    friction factors s (B, N-1, C), evaluated in chunks of `KERNEL_CHUNK` (numpy results).

    Runs eagerly (host loop over chunks); under a trace use `jax.vmap` of `tip_jacobian` or of
    `jax.jacfwd` of `solve_statics` directly."""
    if any_tracer(robot, tensions, s):
        raise ValueError("the batched derivative helpers run eagerly; under jit/vmap/grad use "
                         "jax.vmap(tip_jacobian) or jax.jacfwd(solve_statics) directly")
    iterations = check_friction_iterations(friction_iterations)
    t = np.asarray(tensions, dtype=np.float64)
    both = np.concatenate([t, np.asarray(s, dtype=np.float64).reshape(t.shape[0], -1)], axis=1)
    c = robot.n_cables
    shape = (robot.n_disks - 1, c)

    def run(chunk):
        return _kernel(robot, chunk[:, :c], chunk[:, c:].reshape(-1, *shape), iterations)

    return chunked_map(run, both, KERNEL_CHUNK, progress, "derivatives")


def _batch_inputs(robot, tensions, friction):
    t = check_tension_batch(robot, tensions)
    s = np.asarray(per_step_friction(robot, friction, t.shape[0]), dtype=np.float64)
    return t, s


def parameter_jacobians(
    robot: Robot, tensions, *, friction="loading", friction_iterations: int | None = None,
    throw: bool = True, progress=None,
) -> ParameterJacobian:
    """`ParameterJacobian` for a batch of tensions (B, C) N (leading batch axis B).

    `friction`: one mode for all, or one per sample (list of B modes, or (B,) factors).
    """
    t, s = _batch_inputs(robot, tensions, friction)
    out = derivative_kernel(robot, t, s, friction_iterations, progress)
    if throw:
        _raise_if_failed(out.solution.status, out.solution.residual, "parameter_jacobians")
    return out


def parameter_jacobian(
    robot: Robot, tensions, *, friction="loading", friction_iterations: int | None = None,
    throw: bool = True,
) -> ParameterJacobian:
    """Derivatives of all disk positions (N, 3) and rotations at the equilibrium for tensions (C,)
    N with respect to the tensions and to `PARAMETER_LEAVES`: Young's and shear moduli (N,) Pa,
    friction coefficient (), disk masses (N,) kg, hole radii (C,) m and gravity (3,) m/s².

    Example: `parameter_jacobian(robot, T).tip("youngs_modulus")` is (3, N) m/Pa.
    """
    s = np.asarray(friction_sign(robot, friction), dtype=np.float64)
    out = parameter_jacobians(robot, np.asarray(check_tensions(robot, tensions))[None],
                              friction=s[None], friction_iterations=friction_iterations,
                              throw=throw)
    return jax.tree_util.tree_map(lambda x: x[0], out)


def tip_jacobians(
    robot: Robot, tensions, *, friction="loading", friction_iterations: int | None = None,
    throw: bool = False, progress=None,
) -> TipJacobian:
    """`TipJacobian`s for a batch of tensions (B, C) N (e.g. a workspace map), leading axis B.

    Evaluated by the shared derivative kernel (chunks of `KERNEL_CHUNK`); default `throw=False`:
    read `result.solution.status`.
    """
    out = parameter_jacobians(robot, tensions, friction=friction,
                              friction_iterations=friction_iterations, throw=throw,
                              progress=progress)
    rot = out.solution.disk_rotations[:, -1]
    d_rot = out.rotations["tensions"][:, -1]
    return TipJacobian(position=out.positions["tensions"][:, -1],
                       orientation=np.asarray(_vee_rate(jnp.asarray(d_rot), jnp.asarray(rot))),
                       rotation=d_rot, solution=out.solution)
