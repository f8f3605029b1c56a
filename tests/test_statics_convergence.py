"""The statics converge from straight wherever a plausible equilibrium exists, and say why
otherwise: a property test over random robots (the generator of scripts/statics_convergence.py,
fixed seed), solved batched under `vmap` with the default solver.

Every status is checked against an independent evaluation: the residual from
`cr_jax.model.generalized_forces` (at the reported load fraction), and the shape's plausibility from
the disk poses with numpy.
"""

from __future__ import annotations

import equinox as eqx
import helpers
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cr_jax

COUNT = 240


study = helpers.load_script("statics_convergence")


@jax.jit
def scaled_residual(robot, q, tensions, s, fraction):
    """max |Q| (N m per radian) at load fraction `fraction`: tensions and gravity scaled."""
    scaled = eqx.tree_at(lambda r: r.gravity, robot, fraction * robot.gravity)
    forces = cr_jax.model.generalized_forces(scaled, q, fraction * tensions, friction=s)
    length = robot.segment_length[:, None]
    return jnp.max(jnp.abs(forces * jnp.concatenate([1 / length, 1 / length,
                                                        jnp.ones_like(length)], axis=1)))


def tolerance(robot, q, solver=cr_jax.StaticsSolver()):
    """The solver's stopping bound at q, N m per radian."""
    length = np.asarray(robot.segment_length)[:, None]
    scaled = np.asarray(robot.stiffness) * np.asarray(q) / np.hstack([length, length,
                                                                      np.ones_like(length)])
    return float(solver.atol + solver.rtol * np.max(np.abs(scaled)))


def plausible(robot, sol, min_hole_gap=0.1):
    """The two tests of the solver's plausibility check, from the disk poses (numpy)."""
    holes = np.asarray(robot.hole_vectors)  # (C, 3)
    pos = np.vstack([np.zeros((1, 3)), np.asarray(sol.disk_positions)])
    rot = np.concatenate([np.eye(3)[None], np.asarray(sol.disk_rotations)])
    points = pos[:, None, :] + np.einsum("nij,cj->nci", rot, holes)  # (N+1, C, 3)
    gaps = np.linalg.norm(points[1:] - points[:-1], axis=-1)  # (N, C)
    length = np.asarray(robot.segment_length)
    if np.any(gaps < min_hole_gap * length[:, None]):
        return False
    n = len(pos)
    for i in range(n):
        for k in range(i + 2, n):
            if np.linalg.norm(pos[i] - pos[k]) < 0.5 * length.min():
                return False
    return True


def take(tree, i):
    return jax.tree_util.tree_map(lambda x: x[i], tree)


@pytest.fixture(scope="module", params=[3])
def study_case(request):
    """The random problems and their solutions (3-disk robots here, for the suite's time; the
    study script runs N = 3, 8 and 14, whose numbers are in the README); one more member, a
    copy of the first with a NaN tension, rides along in the batch (it must get status 3 and
    spoil nothing)."""
    robots, tensions, s, modes, lam = study.random_problems(request.param, COUNT, seed=0)

    def extra(x):
        return jnp.concatenate([x, x[:1]])

    sol = study.solve_batch(jax.tree_util.tree_map(extra, robots),
                            extra(tensions).at[-1, 1].set(jnp.nan), extra(s))
    assert int(sol.status[-1]) == 3 and float(sol.residual[-1]) == np.inf
    return robots, tensions, s, modes, lam, take(sol, slice(0, COUNT))


def test_converged_fraction_per_bend_class(study_case):
    robots, tensions, s, modes, lam, sol = study_case
    status = np.asarray(sol.status)
    mu = np.asarray(robots.friction_coefficient)
    rows = {label: study.convergence_table(lam[sel], status[sel]) for label, sel in (
        ("all", modes != ""), ("loading+none", modes != "unloading"))}
    fraction = {(label, bound): ok / cases for label, table in rows.items()
                for bound, cases, ok, _ in table}
    # Without friction or with loading friction: every case below 180° of linear bend.
    assert fraction["loading+none", 180.0] == 1.0
    assert fraction["all", 90.0] >= 0.97 and fraction["all", 180.0] >= 0.95
    assert fraction["loading+none", 360.0] >= 0.97
    # What fails below 180° is unloading friction near its runaway: the tension grows towards
    # the tip as exp(μ θ), so the continuum estimate of the bend, -ln(1 - μ λ)/μ, has no
    # solution for μ λ >= 1; every such failure has μ λ > 0.5.
    failed = (status != 0) & (lam < 180.0)
    assert np.all(modes[failed] == "unloading")
    assert np.all(mu[failed] * np.radians(lam[failed]) > 0.5)


def test_every_status_is_truthful(study_case):
    robots, tensions, s, _, _, sol = study_case
    status = np.asarray(sol.status)
    fraction = np.asarray(sol.load_fraction)
    # Every member ends with an answer: converged, or the implausible shape the load path ran
    # into (6); none runs out of its 200 steps (the most any takes is 138, 2026-12-25). A load
    # continuation that did not halve its step on a failed stage would leave 13 of these 240
    # members at the step limit (status 1) instead of at status 6.
    assert set(np.unique(status)) <= {0, 6}
    assert int(np.max(np.asarray(sol.num_steps))) < int(cr_jax.StaticsSolver().max_steps)
    assert np.all(fraction[status == 0] == 1.0)
    for i in range(len(status)):
        robot, member = take(robots, i), take(sol, i)
        residual = float(scaled_residual(robot, member.q, tensions[i], s[i], fraction[i]))
        bound = tolerance(robot, member.q)
        # A reported equilibrium (status 0, and 6 at the load fraction where the path met the
        # implausible shape) is one.
        assert residual <= 1.01 * bound, (i, status[i], residual, bound)
        assert plausible(robot, member) == (status[i] == 0), i
