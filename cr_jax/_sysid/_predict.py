"""The model of a recording as two compiled programs: the marker positions of chosen rows (a
batch of displacement statics), and
their exact Jacobian with respect to the unknowns (the implicit function theorem on the joint
residual at the solutions, with no solve inside).

Rows are independent equilibria given their friction states, and the friction states are a
function of the displacement history alone (`friction_states`), so a history is a batch: no
row waits for the one before it.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from .._batching import map_chunks
from .._inputs import Displacements
from .._model import forward_kinematics, lu_factor, lu_solve
from .._statics import StaticsSolver, joint_residual, solve_statics
from ._parameters import RecordingModel, quantities

#: The statics settings of a prediction (the defaults).
ROW_SOLVER = StaticsSolver()
#: The statics settings of a fit's rows: a step budget of 40 (rows converge from straight in
#: ≤ 12 steps at plausible parameters), so that a trial step of the fit into implausible
#: parameters, which it rejects anyway, fails fast instead of running every row of its
#: batch through the continuation fallback. Only traced values differ from `ROW_SOLVER`:
#: both settings run one compiled program.
FIT_ROW_SOLVER = StaticsSolver(max_steps=40)
#: Rows per compiled call: every call has one of these shapes (the last chunk padded), so each
#: program compiles at most twice whatever the number of rows: `SMALL_CHUNK` when all the rows
#: fit in it (half the padding of a few dozen rows), else `CHUNK` (a replay of 1,620 rows
#: takes 7.0 s in chunks of 128 and 7.4-8.0 s in chunks of 64, one core, 2026-12-25).
CHUNK = 128
SMALL_CHUNK = 64


def friction_states(friction: str, displacements, presliding) -> jax.Array:
    """The friction factor s (K, C) of every row (−1 loading, +1 unloading) from the
    displacement history (K, C) m (`RecordingModel.friction`); the first row starts at s = 0."""
    steps = jnp.diff(displacements, axis=0, prepend=displacements[:1])
    if friction == "none":
        return jnp.zeros_like(displacements)
    if friction == "memoryless":
        return -jnp.tanh(steps / presliding)

    def play(z, step):
        z = jnp.clip(z - step / presliding, -1.0, 1.0)
        return z, z

    return jax.lax.scan(play, jnp.zeros(displacements.shape[1]), steps)[1]


def _marker(q_flat, robot, rotation, translation, offset) -> jax.Array:
    q = q_flat[:robot.n_coordinates].reshape(robot.n_disks, 3)
    kin = forward_kinematics(q, robot.segment_length)
    tip = kin.positions[-1] + kin.rotations[-1][:, 2] * offset
    return rotation @ tip + translation


def _row_inputs(model, chosen, u, translation0, history, rows):
    qs = quantities(model, chosen, u, translation0)
    s = friction_states(model.friction, history, qs.presliding)[rows]
    return qs, history[rows] + qs.servo_zero, s


def _row_params(qs, dk, sk):
    shape = (qs.robot.n_disks - 1, qs.robot.n_cables)
    return (qs.robot, dk, qs.pretension, jnp.broadcast_to(sk, shape), None)


@partial(jax.jit, static_argnums=(1,))
def solve_rows(model: RecordingModel, chosen, u, translation0, history, rows,
               solver=ROW_SOLVER):
    """Markers (R, 3) m in the camera frame, the joint unknowns (q, tensions) (R, 3N + C) and
    whether each row converged (R,), for unknowns u at the rows `rows` (R,) of the
    displacement history (K, C) m, each solved with the `StaticsSolver` `solver`. Every row
    starts straight with the pre-tension: there the quasi-Newton model of the solve is the
    same for every row of one friction state, so without friction the batch builds it once
    (a warm start would build one per row)."""
    qs, d, s = _row_inputs(model, chosen, u, translation0, history, rows)

    def one(dk, sk):
        sol = solve_statics(qs.robot, Displacements(dk, pretension=qs.pretension),
                            friction_bound=sk, solver=solver, throw=False)
        x = jnp.concatenate([sol.q.reshape(-1), sol.tensions])
        return (_marker(x, qs.robot, qs.rotation, qs.translation, qs.marker_offset), x,
                sol.status == 0)

    if model.friction == "none":
        # One friction state for every row (s = 0): the solve's Jacobian model, which depends
        # on it, is then built once for the batch instead of once per row.
        return jax.vmap(one, in_axes=(0, None))(d, s[0])
    return jax.vmap(one)(d, s)


@partial(jax.jit, static_argnums=(1,))
def row_jacobians(model: RecordingModel, chosen, u, translation0, history, rows, x):
    """d marker / d u (R, 3, P) at the joint solutions x (R, 3N + C) (q, tensions) of the rows:
    ∂m/∂u − ∂m/∂x (∂F/∂x)⁻¹ ∂F/∂u, with F the joint residual of displacement statics."""
    def residuals(u_):
        qs, d, s = _row_inputs(model, chosen, u_, translation0, history, rows)

        def one(xk, dk, sk):
            params = _row_params(qs, dk, sk)
            return (joint_residual(xk, params, None),
                    _marker(xk, qs.robot, qs.rotation, qs.translation, qs.marker_offset))

        return jax.vmap(one)(x, d, s)

    f_u, m_u = jax.jacfwd(residuals)(u)
    qs, d, s = _row_inputs(model, chosen, u, translation0, history, rows)

    def solve_adjoint(xk, dk, sk, fu, mu):
        params = _row_params(qs, dk, sk)
        f_x = jax.jacfwd(lambda y: joint_residual(y, params, None))(xk)
        m_x = jax.jacfwd(lambda y: _marker(y, qs.robot, qs.rotation, qs.translation,
                                           qs.marker_offset))(xk)
        # (LU one member at a time: LAPACK's batched kernels stall two chunks in flight.)
        lam = lu_solve(lu_factor(f_x), m_x.T, transpose=True)
        return mu - lam.T @ fu

    return jax.vmap(solve_adjoint)(x, d, s, f_u, m_u)


def chunk_size(n_rows: int) -> int:
    """The rows per compiled call for `n_rows` rows: `SMALL_CHUNK` if they fit, else `CHUNK`."""
    return SMALL_CHUNK if n_rows <= SMALL_CHUNK else CHUNK


def chunks(rows: np.ndarray):
    """(indices (`chunk_size`,) padded with the last row, how many are real) per chunk of
    `rows`."""
    rows = np.asarray(rows)
    size = chunk_size(len(rows))
    for k in range(0, len(rows), size):
        part = rows[k:k + size]
        yield np.concatenate([part, np.full(size - len(part), part[-1])]), len(part)


def _padded(a: np.ndarray, k: int, real: int) -> np.ndarray:
    size = chunk_size(len(a))
    part = a[k * size:k * size + real]
    return np.concatenate([part, np.repeat(part[-1:], size - real, axis=0)])


def recording_markers(model, chosen, u, translation0, history, rows, solver=ROW_SOLVER,
                      workers=None):
    """`solve_rows` over any number of rows, chunk by chunk (up to `workers` chunks at once,
    default one per core: `map_chunks`): markers (R, 3), the joint unknowns (R, 3N + C) and
    whether each converged (R,)."""
    u, t0, hist = jnp.asarray(u), jnp.asarray(translation0), jnp.asarray(history)
    pieces = list(chunks(rows))
    out = map_chunks(lambda p: solve_rows(model, chosen, u, t0, hist, jnp.asarray(p[0]), solver),
                     pieces, workers)
    return tuple(np.concatenate([o[i][:real] for o, (_, real) in zip(out, pieces)])
                 for i in range(3))


def recording_jacobian(model, chosen, u, translation0, history, rows, x, workers=None):
    """`row_jacobians` over any number of rows at their joint unknowns x (R, 3N + C), chunks
    as `recording_markers`: (R, 3, P)."""
    u, t0, hist = jnp.asarray(u), jnp.asarray(translation0), jnp.asarray(history)
    x = np.asarray(x)
    pieces = [(idx, jnp.asarray(_padded(x, k, real)), real)
              for k, (idx, real) in enumerate(chunks(rows))]
    out = map_chunks(lambda p: row_jacobians(model, chosen, u, t0, hist, jnp.asarray(p[0]), p[1]),
                     pieces, workers)
    return np.concatenate([o[:p[2]] for o, p in zip(out, pieces)])


def rmse_mm(markers, measured, *, mean_offset: bool) -> float:
    """Tip RMSE (mm) over rows: Euclidean error; `mean_offset`: after subtracting the mean
    offset between model and data (OpenCR-MuJoCo's convention)."""
    e = np.asarray(markers) - np.asarray(measured)
    if mean_offset:
        e = e - e.mean(axis=0)
    return float(1e3 * np.sqrt(np.mean(np.sum(e**2, axis=1))))
