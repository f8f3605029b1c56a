"""Batched dynamics (`simulate_batch`) and derivatives through the dynamics
(`tip_trajectory_fn`).

- `simulate_batch` reproduces one `simulate` per profile (same options), keeps per-profile
  status and step counts, and rejects bad batches at the boundary.
- Derivatives of the tip position at t = T through diffrax: reverse mode (`jacrev` of a `vmap`,
  i.e. grad of vmap, with a robot parameter shared by the batch) and forward mode (`vmap` of
  `jacfwd` with `diffrax.ForwardMode()`), each against central differences, with the C¹
  ("smooth") friction law and damping, from the exactly straight pose at zero tension (no NaN
  may escape) and from curved starts.

Compile budget: the batch test reuses `simulate`'s compilation from test_dynamics (same robot,
profile type and output-sample count) and shares its own with tests/test_cli_workflows.py
(`cr-jax sweep --dynamics`); the derivative tests use one 2-disk
robot, a 0.03 s horizon, one reverse-mode, one forward-mode and one plain forward program.
"""

from __future__ import annotations

import dataclasses

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cr_jax

pytestmark = pytest.mark.optimised  # long fits and simulations (conftest.py)

N_SAMPLES = 401  # as in test_dynamics: shares simulate's compilation


@pytest.fixture(scope="module")
def robot3():
    return cr_jax.paper_robot(n_disks=3)


# ---------------------------------------------------------------------------------------------
# simulate_batch


AMPLITUDES = np.array([[4.0, 0.0, 0.0], [2.0, 0.0, 0.0], [1.0, 3.0, 0.5]])
# 0.05 s at 8 kHz: the 401 samples of test_dynamics (simulate's compilation is shared) and of
# the `cr-jax sweep --dynamics` test (the batch compilation is shared).
BATCH_TS = np.linspace(0.0, 0.05, N_SAMPLES)


@pytest.fixture(scope="module")
def const_batch(robot3):
    # A list of profiles (stacked) and chunk_size 2: two chunks, the second padded.
    profiles = [cr_jax.ConstantTension(a) for a in AMPLITUDES]
    res = cr_jax.simulate(
        robot3,
        profiles,
        BATCH_TS,
        integrator=cr_jax.Integrator(rtol=1e-7),
        batching=cr_jax.Batching(progress=False, chunk_size=2),
    )
    return profiles, res


def test_batch_matches_single_simulations(robot3, const_batch):
    profiles, res = const_batch
    assert isinstance(res, cr_jax.BatchSimulationResult) and len(res) == 3
    assert res.all_success and res.success.shape == (3,) and res.messages == ["successful"] * 3
    assert np.asarray(res.q).shape == (3, N_SAMPLES, 3, 3)
    for k, prof in enumerate(profiles):
        ref = cr_jax.simulate(robot3, prof, BATCH_TS, integrator=cr_jax.Integrator(rtol=1e-7))
        q_ref = np.asarray(ref.q)
        scale = np.max(np.abs(q_ref - q_ref[0]))
        # Two rtol = 1e-7 integrations of the same problem (vmap may round differently and so
        # take slightly different steps): agree to well within their global error.
        np.testing.assert_allclose(res.q[k], q_ref, rtol=0, atol=1e-5 * scale)
        np.testing.assert_allclose(res.member(k).tip_position, ref.tip_position, rtol=0,
                                   atol=1e-5 * np.max(np.abs(np.asarray(ref.tip_position))))
        # Step counts follow the rounding too (about +-10% here), not exactly.
        assert 0.75 < int(res.num_steps[k]) / int(ref.num_steps) < 1.33
    # The (B, C) array form is the same batch, and `integrator=` the same as the keyword.
    again = cr_jax.simulate(
        robot3,
        AMPLITUDES,
        BATCH_TS,
        integrator=cr_jax.Integrator(rtol=1e-7),
        batching=cr_jax.Batching(chunk_size=2),
    )
    np.testing.assert_array_equal(again.q, res.q)
    np.testing.assert_array_equal(again.num_steps, res.num_steps)
    # Chunks one after the other or two at once (threads): the same batch, bit for bit.
    for workers in (1, 2):
        by = cr_jax.simulate(
            robot3,
            AMPLITUDES,
            BATCH_TS,
            integrator=cr_jax.Integrator(rtol=1e-7),
            batching=cr_jax.Batching(progress=False, chunk_size=2, workers=workers),
        )
        np.testing.assert_array_equal(by.q, res.q)
        np.testing.assert_array_equal(by.num_steps, res.num_steps)


def test_batch_step_physics(const_batch):
    """Per profile: at rest on the zero-tension equilibrium at t = 0, then moving; a larger pull
    on cable 1 bends further (toward +x0, in plane); the energy bookkeeping of every member
    closes; each member keeps its own step count."""
    _, res = const_batch
    q, qd = np.asarray(res.q), np.asarray(res.qd)
    np.testing.assert_allclose(q[:, 0], q[:1, 0].repeat(3, 0), rtol=0, atol=0)
    assert np.all(qd[:, 0] == 0)
    tip = np.asarray(res.tip_position)
    pull = tip[:, -1, 0] - tip[:, 0, 0]
    assert pull[0] > pull[1] > 0  # 4 N > 2 N on cable 1
    assert np.max(np.abs(q[:2, :, :, 1:])) < 1e-9 * np.max(np.abs(q[:2, :, :, 0]))
    assert np.max(np.abs(q[2, :, :, 1])) > 1e-2  # cables 2 and 3 bend out of plane
    disp = res.tip_displacement()
    assert disp.shape == (3, N_SAMPLES) and np.all(disp[:, 0] == 0) and np.all(disp[:, -1] > 0)
    scale = np.max(np.asarray(res.energies.kinetic), axis=1)
    drift = np.max(np.abs(np.asarray(res.energies.balance_error)), axis=1)
    assert np.all(drift < 1e-5 * scale)
    steps = np.asarray(res.num_steps)
    assert steps.shape == (3,) and np.all(steps > 0) and len(set(steps.tolist())) > 1


@pytest.mark.parametrize(
    ("profiles", "match"),
    [
        (np.array([[1.0, 0.0, 0.0], [1.0, -2.0, 0.0]]), "row 1 has a negative tension"),
        (np.array([[1.0, np.nan, 0.0]]), "row 0 is not finite"),
        (np.ones((2, 2)), r"expected shape \(B, 3\)"),
        ([cr_jax.StepTension([1.0, 0, 0], time=0.1), cr_jax.StepTension([2.0, 0, 0], time=0.2)],
         "static fields"),
        ([cr_jax.StepTension([1.0, 0, 0]), cr_jax.ConstantTension([1.0, 0, 0])], "static fields"),
        ([cr_jax.ConstantTension([1.0, 0])], "3 cables"),
        ([], r"expected shape"),
        ([cr_jax.FunctionTension(lambda t: jnp.ones(3), 3)] * 2, "no array leaves"),
    ],
)
def test_batch_bad_profiles(robot3, profiles, match):
    with pytest.raises(ValueError, match=match):
        cr_jax.simulate(robot3, profiles, 0.01)


class CosineTension(cr_jax.TensionProfile):
    """A custom profile that goes negative: amplitude (C,) N times cos(2 pi 50 Hz t)."""

    amplitude: jax.Array

    def __call__(self, t):
        return self.amplitude * jnp.cos(2 * jnp.pi * 50.0 * t)

    @property
    def n_cables(self):
        return self.amplitude.shape[-1]


def test_batch_negative_tension_of_a_custom_profile_names_time_and_cable(robot3):
    profiles = [CosineTension(jnp.zeros(3)), CosineTension(jnp.array([0.0, 2.0, 0.0]))]
    with pytest.raises(
        ValueError,
        match=r"^profiles\[1\]: the tension of cable 2 at t = "
        r"0\.006 s is -0\.618.* N; .*>= 0",
    ):
        cr_jax.simulate(robot3, profiles, 0.01)


def test_batch_bad_batched_profiles(robot3):
    step = cr_jax.stack_profiles([cr_jax.StepTension([1.0, 0, 0]), cr_jax.StepTension([2.0, 0, 0])])
    assert step.values.shape == (2, 3) and step.before.shape == (2, 3)
    bad = eqx.tree_at(lambda p: p.values, step, jnp.array([[1.0, 0, 0], [0, -1.0, 0]]))
    with pytest.raises(ValueError, match=r"profiles\[1\] \(StepTension.values\).*>= 0"):
        cr_jax.simulate(robot3, bad, 0.01)
    bad = eqx.tree_at(lambda p: p.values, step, jnp.ones((3, 3)))
    with pytest.raises(ValueError, match="same leading batch axis"):
        cr_jax.simulate(robot3, bad, 0.01)
    with pytest.raises(ValueError, match="chunk_size"):
        cr_jax.simulate(robot3, step, 0.01, batching=cr_jax.Batching(chunk_size=0))
    with pytest.raises(ValueError, match="workers"):
        cr_jax.simulate(robot3, step, 0.01, batching=cr_jax.Batching(workers=0))
    with pytest.raises(ValueError, match="duration"):
        cr_jax.simulate(robot3, step, -1.0)
    with pytest.raises(ValueError, match="adjoint"):
        cr_jax.simulate(robot3, step, 0.01, integrator=cr_jax.Integrator(adjoint="reverse"))


# ---------------------------------------------------------------------------------------------
# Derivatives through the dynamics

HORIZON = np.linspace(0.0, 0.03, 4)
# Central differences of rtol = 1e-10 solutions (the discretisation error varies smoothly with
# the inputs: observed ~1e-7 of the derivative for h = 1e-4 N) plus truncation (O(h^2) ~1e-7
# for the tensions; Richardson-extrapolated for E): compare to 1e-5 of the largest entry.
FD_TOL = 1e-5
DERIV_RTOL = 1e-10
DERIV_OPTIONS = dict(model=cr_jax.ModelOptions(friction="smooth", damping=True),
                     integrator=dataclasses.replace(cr_jax.DERIVATIVE_INTEGRATOR, rtol=DERIV_RTOL))


@pytest.fixture(scope="module")
def robot2():
    return cr_jax.paper_robot(n_disks=2)


@pytest.fixture(scope="module")
def reverse_setup(robot2):
    """Tip at T = 0.03 s of (amplitudes V (B, 3), initial q0 (B, N, 3); E (N,) shared)."""
    fn, params = cr_jax.tip_trajectory_fn(
        robot2,
        cr_jax.StepTension([1.0, 0.0, 0.0]),
        HORIZON,
        wrt=("values", "youngs_modulus", "q0"),
        **DERIV_OPTIONS,
    )

    def tip(v, e, q0):
        return fn({"values": v, "youngs_modulus": e, "q0": q0})[-1]

    batched = jax.vmap(tip, in_axes=(0, None, 0))
    forward = jax.jit(batched)
    # grad of vmap: reverse mode through the batched solve, E shared by the batch.
    reverse = jax.jit(jax.jacrev(batched, argnums=(0, 1, 2)))
    q_eq = np.asarray(cr_jax.initial_state(robot2, "equilibrium")[0])
    q_paper = np.asarray(cr_jax.initial_state(robot2, "straight")[0])
    v = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [1.0, 2.0, 0.5]])
    q0 = np.stack([np.zeros_like(q_eq), q_paper, q_eq])  # exactly straight at zero tension
    return forward, reverse, v, np.asarray(params["youngs_modulus"]), q0


def _fd(fun, x, h, *, axis_index):
    """Central differences of fun(x) along every entry `j` of x[..., j] at once (the members
    of a batch are independent): returns (..., out, J)."""
    cols = []
    for j in range(x.shape[-1]):
        e = np.zeros_like(x)
        e[..., j] = h
        cols.append((np.asarray(fun(x + e)) - np.asarray(fun(x - e))) / (2 * h))
    return np.stack(cols, axis=axis_index)


def _fd_shared(fun, x, h):
    """Central differences of fun(x) (..., out) along every entry of a 1-D x, Richardson-
    extrapolated from steps h and 2h (truncation O(h^4)): (..., out, n). For E the O(h^2) error
    of a plain central difference is ~(ω t δ)²/24 ~ 1e-5 (the tip oscillates ~20 rad of phase
    in 30 ms and ω ∝ sqrt(E)), as large as the tolerance."""
    cols = []
    for i in range(x.size):

        def d(step):
            e = np.zeros_like(x)
            e[i] = step
            return (np.asarray(fun(x + e)) - np.asarray(fun(x - e))) / (2 * step)

        cols.append((4.0 * d(h) - d(2.0 * h)) / 3.0)
    return np.stack(cols, -1)


def test_reverse_mode_matches_central_differences(reverse_setup):
    forward, reverse, v, e, q0 = reverse_setup
    dv, de, dq = (np.asarray(a) for a in reverse(v, e, q0))
    b = v.shape[0]
    for arr in (dv, de, dq):
        assert np.all(np.isfinite(arr))  # also at the straight, zero-tension start
    # Members are independent: off-diagonal blocks of d tip_b / d V_b' vanish exactly.
    blocks = dv.transpose(0, 2, 1, 3)  # (b, b', 3, 3)
    diag = np.stack([blocks[k, k] for k in range(b)])
    off = blocks.copy()
    for k in range(b):
        off[k, k] = 0.0
    assert np.all(off == 0.0)
    fd_v = _fd(lambda x: forward(x, e, q0), v, 1e-4, axis_index=-1)  # (b, 3, 3)
    scale = np.max(np.abs(fd_v))
    assert scale > 1e-4  # m/N: the tensions do move the tip within 30 ms
    np.testing.assert_allclose(diag, fd_v, rtol=0, atol=FD_TOL * scale)
    # E is shared: d tip_b / d E_i for every member (grad of vmap), relative step 1e-3.
    fd_e = _fd_shared(lambda x: forward(v, x, q0), e, 1e-3 * float(e[0]))
    assert np.max(np.abs(fd_e)) > 0
    np.testing.assert_allclose(de, fd_e, rtol=0, atol=FD_TOL * np.max(np.abs(fd_e)))
    # The initial state: the tip at T moves with the initial curvature β of subsegment 1.
    dq0 = np.zeros_like(q0)
    dq0[:, 0, 0] = 1e-3  # 1/m (3e-5 rad over 30 mm)
    fd_q = (np.asarray(forward(v, e, q0 + dq0)) - np.asarray(forward(v, e, q0 - dq0))) / 2e-3
    np.testing.assert_allclose(np.stack([dq[k, :, k, 0, 0] for k in range(b)]), fd_q, rtol=0,
                               atol=FD_TOL * np.max(np.abs(fd_q)))


def test_trajectory_fn_gives_the_simulated_disk_positions(robot2, reverse_setup):
    """`fn` of `tip_trajectory_fn` is the tip of `simulate` with the same options (it once
    returned the disk before the tip: an index into positions whose row 0 is the base), and
    `disk=1` the first disk."""
    forward, _, v, e, q0 = reverse_setup
    ref = cr_jax.simulate(robot2, cr_jax.StepTension(v[1]), HORIZON,
                          initial="straight", **DERIV_OPTIONS)
    tip = np.asarray(forward(v, e, q0))[1]
    np.testing.assert_allclose(tip, np.asarray(ref.tip_position)[-1], rtol=0, atol=1e-9)
    fn, params = cr_jax.tip_trajectory_fn(robot2, cr_jax.StepTension(v[1]), HORIZON, disk=1,
                                          initial="straight",
                                          **DERIV_OPTIONS)
    np.testing.assert_allclose(np.asarray(fn(params)), np.asarray(ref.disk_positions)[:, 0],
                               rtol=0, atol=1e-9)


@pytest.fixture(scope="module")
def forward_setup(robot2):
    """Forward mode from the zero-tension equilibrium, which depends on E (solved inside the
    trace): vmap over amplitudes of jacfwd with respect to (amplitudes, E)."""
    # The same options as objects: the default Integrator of tip_trajectory_fn with changes.
    integrator = dataclasses.replace(
        cr_jax.DERIVATIVE_INTEGRATOR, rtol=DERIV_RTOL, adjoint=diffrax.ForwardMode()
    )
    fn, params = cr_jax.tip_trajectory_fn(
        robot2,
        cr_jax.StepTension([1.0, 0.0, 0.0]),
        HORIZON,
        wrt=("values", "youngs_modulus"),
        model=cr_jax.ModelOptions(friction="smooth", damping=True),
        integrator=integrator,
    )

    def tip(v, e):
        return fn({"values": v, "youngs_modulus": e})[-1]

    jac = jax.jit(jax.vmap(jax.jacfwd(tip, argnums=(0, 1)), in_axes=(0, None)))
    return jac, np.asarray(params["youngs_modulus"])


def test_forward_mode_matches_central_differences(robot2, reverse_setup, forward_setup):
    forward, _, _, _, _ = reverse_setup
    jac, e = forward_setup
    v = np.array([[0.0, 0.0, 0.0], [2.0, 0.5, 0.0]])
    dv, de = (np.asarray(a) for a in jac(v, e))
    assert np.all(np.isfinite(dv)) and np.all(np.isfinite(de))

    def q_equilibrium(e_vec):
        r = eqx.tree_at(lambda x: x.youngs_modulus, robot2, jnp.asarray(e_vec))
        return np.asarray(cr_jax.solve_statics(r, jnp.zeros(3), friction_bound="none").q)

    q_eq = q_equilibrium(e)
    q0 = np.stack([q_eq] * v.shape[0])
    fd_v = _fd(lambda x: forward(x, e, q0), v, 1e-4, axis_index=-1)
    np.testing.assert_allclose(dv, fd_v, rtol=0, atol=FD_TOL * np.max(np.abs(fd_v)))
    # E moves the initial equilibrium (gravity sag) as well as the motion: both are in de.
    fd_e = _fd_shared(lambda x: forward(v, x, np.stack([q_equilibrium(x)] * v.shape[0])), e,
                      1e-3 * float(e[0]))
    assert np.max(np.abs(fd_e)) > 0
    np.testing.assert_allclose(de, fd_e, rtol=0, atol=FD_TOL * np.max(np.abs(fd_e)))


def test_tip_trajectory_fn_rejects_bad_parameters(robot2):
    with pytest.raises(ValueError, match="unknown parameter 'stiffness'"):
        cr_jax.tip_trajectory_fn(robot2, [1.0, 0.0, 0.0], 0.01, wrt=("stiffness",))
    with pytest.raises(ValueError, match="disk must be in 1..2"):
        cr_jax.tip_trajectory_fn(robot2, [1.0, 0.0, 0.0], 0.01, disk=3)
    with pytest.raises(ValueError, match="cables"):
        cr_jax.tip_trajectory_fn(robot2, [1.0, 0.0], 0.01)
    with pytest.raises(ValueError, match="dtmax"):
        cr_jax.tip_trajectory_fn(
            robot2,
            [1.0, 0.0, 0.0],
            0.01,
            integrator=cr_jax.Integrator(dtmax=-1.0, dt0=cr_jax.DERIVATIVE_DT0),
        )
    with pytest.raises(ValueError, match="adjoint must be a diffrax adjoint"):
        cr_jax.simulate(
            robot2, [1.0, 0.0, 0.0], 0.01, integrator=cr_jax.Integrator(adjoint="reverse")
        )
