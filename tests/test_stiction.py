"""The "stiction" friction law (elasto-plastic): passivity on random states, the frictionless
limit, the stick region against the Dahl-type law's ratchet under a vibration, the linearised
coupling of the integrator against autodiff, and consistency with the statics (slow loading
ends at the loading bound, slow unloading at the unloading bound, a rest state is the static
equilibrium with the contacts' friction factors, a loading-bound start stays, the history
statics follow the slow dynamics). The paper robot's own runs (hold, step, stairs, dither,
bounds) are in tests/test_stiction_hold.py.

All simulations share one compiled program: a 4-disk paper robot with some damping (so that a
run settles in a second), ROS34PW2, a `SampledTension` of 121 samples over 3 s."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cr_jax as cr
from cr_jax.cli import main

ROBOT = cr.paper_robot(n_disks=4, bending_damping=1e-4, torsion_damping=1e-4)
STICTION = cr.ModelOptions(friction="stiction")
INTEGRATOR = cr.Integrator(solver="ros34pw2", rtol=1e-5)
DURATION = 3.0
SAMPLES = 121


def _run(times, values, robot=ROBOT, **kwargs):
    profile = cr.SampledTension(times, values)
    return cr.simulate(robot, profile, DURATION, sample_rate=100, model=STICTION,
                       integrator=INTEGRATOR, throw=True, **kwargs)


def _tip_x(tensions, friction, robot=ROBOT) -> float:
    return float(cr.solve_statics(robot, tensions, friction_bound=friction).tip_position[0])


def _random_states(key, n, robot):
    kq, kv, kz, kt = jax.random.split(key, 4)
    shape = (robot.n_disks, 3)
    q = jax.random.normal(kq, (n,) + shape) * jnp.array([3.0, 3.0, 0.05])
    qd = jax.random.normal(kv, (n,) + shape) * jnp.array([30.0, 30.0, 0.5])
    # ζ up to 3x the band (|ζ/β| > 1: the clip after a load drop) around the β of ~5 N.
    zeta = (
        jax.random.uniform(kz, (n, robot.n_disks - 1, robot.n_cables), minval=-1.0, maxval=1.0)
        * 3.0
        * jnp.sqrt(1.0 + 2.0 * 0.004 * 5.0 / 1e-3)
    )
    tensions = jax.random.uniform(kt, (n, robot.n_cables), maxval=8.0)
    return q, qd, zeta, tensions


class Dahl(cr.AbstractPresliding):
    """The Dahl-type presliding law, w = sign(ḋ) ζ/β ("stiction" before issue 30), a
    user-defined law: every sliding displacement moves its state, also inside the band."""

    def hardening(self, robot, ratio, slide):
        return jnp.sign(slide) * ratio


@jax.jit
def _power_terms(robot, q, qd, zeta, tensions, model=STICTION):
    """(-P_fric, Ė_b, D, accelerations, ζ̇) of a presliding law at one state."""
    st = cr.model.kane_state(robot, q, qd, tensions, model, friction_state=zeta)
    stored_rate = jax.jvp(
        lambda z: cr.model.presliding_energy(robot, z), (zeta,), (st.friction_state_rate,)
    )[1]
    return (
        -st.power_friction,
        stored_rate,
        st.power_dissipation,
        st.accelerations(),
        st.friction_state_rate,
    )


def test_friction_never_generates_energy_on_random_states():
    q, qd, zeta, tensions = _random_states(jax.random.PRNGKey(0), 64, ROBOT)
    absorbed, stored_rate, dissipation, _, _ = jax.vmap(
        _power_terms, in_axes=(None, 0, 0, 0, 0, None))(ROBOT, q, qd, zeta, tensions, STICTION)
    absorbed, stored_rate, dissipation = map(np.asarray, (absorbed, stored_rate, dissipation))
    # -P_fric comes from the power of the cable wrenches on the disks, E_b and D from the law.
    scale = np.max(np.abs(absorbed))
    assert scale > 1e-3  # the states do exercise the friction
    np.testing.assert_allclose(absorbed, stored_rate + dissipation, atol=1e-10 * scale)
    assert np.all(dissipation >= -1e-12 * scale)
    assert np.mean(dissipation > 1e-6 * scale) > 0.9  # and dissipate, not only store


def test_zero_friction_is_frictionless_exactly():
    robot = cr.paper_robot(n_disks=4, friction_coefficient=0.0)
    q, qd, zeta, tensions = _random_states(jax.random.PRNGKey(1), 8, robot)
    _, _, dissipation, qdd, zeta_rate = jax.vmap(
        _power_terms, in_axes=(None, 0, 0, 0, 0, None))(robot, q, qd, zeta, tensions, STICTION)
    none = cr.ModelOptions(friction="none")
    frictionless = jax.jit(jax.vmap(lambda *a: cr.model.accelerations(robot, *a, none)))(
        q, qd, tensions)
    # The same equations; the two compiled programs only round differently (~1e-13).
    np.testing.assert_allclose(np.asarray(qdd), np.asarray(frictionless), rtol=1e-11,
                               atol=1e-11 * float(np.max(np.abs(frictionless))))
    assert np.all(np.asarray(zeta_rate) == 0.0) and np.all(np.asarray(dissipation) == 0.0)


@jax.jit
def _vibrated_states(robot, start, amplitude):
    """The ratio r = ζ/β (K,) of contacts loaded far above F_0 (β² ≈ 2 t T_app/F_0, so
    r' = (ḋ/δ)(1 - w)) from `start` (K,) under 20 cycles of a sliding ḋ of `amplitude` (K,)
    presliding lengths, for each law's w (Dahl, stiction): (2, 21, K), r at the start of
    every cycle and at the end (explicit steps of 1/200 of a cycle: exact inside the stick
    region, where w = 0)."""
    phase = jnp.linspace(0.0, 2.0 * jnp.pi * 20, 20 * 200 + 1)
    slide = jnp.diff(jnp.sin(phase))[:, None] * amplitude  # presliding lengths per step

    def walk(law):
        def step(r, d):
            r = r + d * (1.0 - law.hardening(robot, r, d))
            return r, r

        _, path = jax.lax.scan(step, start, slide)
        return jnp.concatenate([start[None], path[199::200]])

    return jnp.stack([walk(Dahl()), walk(cr.Stiction())])


def test_a_vibration_walks_the_dahl_state_but_not_the_stiction_state():
    """Held states r = -0.9 (inside the stick region, r_ba = 0.97) and -0.995 (in the
    transition to sliding) under 20 cycles of sliding ±0.01 δ. The Dahl state ratchets toward
    the middle of the band by ~4 |r| a/δ per cycle, however small the vibration: measured
    0.035 per cycle at first, 0.017 after 20 cycles, -0.9 -> -0.40. The stiction state does
    not move in its stick region; near the bound it ratchets ever more slowly toward it
    (1.4e-2, then 1.4e-4 per cycle, -0.995 -> -0.965: the outward peaks at -0.975)."""
    dahl, stiction = np.asarray(_vibrated_states(ROBOT, jnp.array([-0.9, -0.995]),
                                                 jnp.array([0.01, 0.01])))
    dahl_walk, stiction_walk = np.diff(dahl, axis=0), np.diff(stiction[:, 1])
    assert np.all(dahl_walk[0] > 0.02) and np.all(dahl_walk[-1] > 0.01)  # Dahl walks on
    assert np.all(dahl[-1] > -0.5)
    np.testing.assert_allclose(stiction[:, 0], -0.9, rtol=0, atol=1e-12)  # elastic: stays
    assert np.all(stiction_walk > 0) and np.all(np.diff(stiction_walk) < 0)  # slows down
    assert stiction_walk[-1] < 0.02 * dahl_walk[-1, 1]
    assert -0.975 < stiction[-1, 1] < -0.96  # still near the bound


@jax.jit
def _coupling_matrices(robot, q, qd, tensions, zeta, model):
    """A, B of `PreslidingCoupling` and their forward-mode counterparts, and K_p."""
    _, _, coupling = cr.model.newton_blocks(robot, q, qd, tensions, model, zeta)
    n3 = 3 * robot.n_disks

    def rate_of(v):
        return cr.model.kane_state(
            robot, q, v.reshape(q.shape), tensions, model, friction_state=zeta
        ).friction_state_rate

    def force_of(z):
        st = cr.model.kane_state(robot, q, qd, tensions, model, friction_state=z)
        return st.mass_matrix @ st.accelerations().reshape(n3)

    a_exact = jax.jacfwd(rate_of)(qd.reshape(n3)).reshape(-1, n3)
    b_exact = jax.jacfwd(force_of)(zeta).reshape(n3, -1)
    a_ours = jax.vmap(coupling.rate, out_axes=-1)(jnp.eye(n3)).reshape(-1, n3)
    b_ours = jax.vmap(coupling.force, out_axes=-1)(
        jnp.eye(zeta.size).reshape((zeta.size,) + zeta.shape)
    ).reshape(n3, -1)
    return a_exact, b_exact, a_ours, b_ours, coupling.stiffness()


def test_presliding_coupling_matches_autodiff():
    """The integrator's A = ∂ζ̇/∂q̇ and B = ∂Q/∂ζ (through M q̈) against forward-mode
    Jacobians of the vector field, inside the band (clip inactive), in the stick region and in
    its transition to sliding."""
    robot = ROBOT
    q, qd, _, _ = _random_states(jax.random.PRNGKey(2), 1, robot)
    q, qd = q[0] * 0.3, qd[0]
    tensions = jnp.array([4.0, 1.0, 2.0])
    beta = cr.model.presliding_scale(
        robot,
        cr.model.contact_angles(
            cr.model.cable_segments(robot, cr.model.forward_kinematics(q, robot.segment_length))[0]
        ),
        tensions,
    )
    zeta = 0.98 * beta * jnp.asarray(np.random.default_rng(3).uniform(-1, 1, beta.shape))
    a_exact, b_exact, a_ours, b_ours, k_ours = _coupling_matrices(robot, q, qd, tensions, zeta,
                                                                  STICTION)
    assert np.max(np.abs(a_exact)) > 0 and np.max(np.abs(b_exact)) > 0
    np.testing.assert_allclose(a_ours, a_exact, rtol=1e-9, atol=1e-9 * np.max(np.abs(a_exact)))
    np.testing.assert_allclose(b_ours, b_exact, rtol=1e-9, atol=1e-9 * np.max(np.abs(b_exact)))
    np.testing.assert_allclose(k_ours, -b_ours @ a_ours, rtol=1e-9,
                               atol=1e-12 * np.max(np.abs(b_ours @ a_ours)))


def _band_fraction(x, tensions):
    lo, hi = _tip_x(tensions, "loading"), _tip_x(tensions, "unloading")
    return (x - lo) / (hi - lo)


def _ramps():
    """Cable-1 tensions (121,) of the ramp test: 0 -> 5 N in 1 s (smooth), hold, 5 -> 2 N."""
    times = np.linspace(0.0, DURATION, SAMPLES)

    def ramp(t, start, value0, value1):
        x = np.clip(t - start, 0.0, 1.0)
        return value0 + (value1 - value0) * (0.5 - 0.5 * np.cos(np.pi * x))

    cable1 = np.where(times < 1.5, ramp(times, 0.0, 0.0, 5.0), ramp(times, 1.5, 5.0, 2.0))
    return times, np.stack([cable1, 0 * times, 0 * times], -1)


@pytest.fixture(scope="module")
def ramp_result():
    return _run(*_ramps())


def test_slow_loading_and_unloading_end_at_the_static_bounds(ramp_result):
    """0 -> 5 N in 1 s (smooth), hold, 5 -> 2 N in 1 s, hold: the rest states lie at the
    loading and the unloading bound of the statics; the energy books close."""
    res = ramp_result
    x = np.asarray(res.tip_position[:, 0])
    up, down = _band_fraction(x[150], [5.0, 0, 0]), _band_fraction(x[-1], [2.0, 0, 0])
    # Measured: 0.2 % and 100.0 % of the band (0 = loading, 1 = unloading bound).
    assert up < 0.05 and down > 0.95, (up, down)
    e = res.energies
    # The books close to the integration error (2.2e-4 of the heat at rtol 1e-5); the stored
    # presliding energy (up to 2.4 % of the heat) left out would be 100x more.
    assert float(np.max(np.abs(e.balance_error))) < 1e-3 * float(e.friction_loss[-1])
    assert float(np.max(e.presliding)) > 1e-2 * float(e.friction_loss[-1])
    assert np.all(np.diff(np.asarray(e.friction_loss)) >= -1e-12)
    assert float(np.min(e.presliding)) >= 0.0 and float(np.max(e.presliding)) > 0.0


def test_slow_cycle_traces_the_hysteresis_loop_of_the_statics():
    """0 -> 10 N -> 0 in cable 1 over 2.5 s (light damping: no viscous lag) against
    `hysteresis_loop`: the loading branch within 5 % of the widest band of its bound (2.3 %
    measured); after the reversal at 10 N the contacts stick and the tip crosses the band while
    the tension falls to ~8.5 N, where the statics jump from one bound to the other; below
    7.5 N the unloading branch rings about its bound, 1.5 % of the band away on average and
    5.1 % at most (measured): the ringing reverses the sliding, and a contact that slides back
    is elastic and loses nothing (the Dahl-type law's micro-slip damped it, 2.5 %)."""
    robot = eqx.tree_at(lambda r: r.bending_damping, ROBOT, jnp.asarray(1e-5, jnp.float64))
    times = np.linspace(0.0, DURATION, SAMPLES)
    cable1 = 5.0 * (1.0 - np.cos(2.0 * np.pi * np.clip(times / 2.5, 0.0, 1.0)))
    res = _run(times, np.stack([cable1, 0 * times, 0 * times], -1), robot=robot)
    # The branches of `hysteresis_loop` are the equilibria at the two bounds; solved here point
    # by point with the solve the other tests compiled already (no continuation to compile).
    tension = np.linspace(0.0, 10.0, 21)
    lo = np.array([_tip_x([t, 0, 0], "loading", robot) for t in tension])
    hi = np.array([_tip_x([t, 0, 0], "unloading", robot) for t in tension])
    band = float(np.max(hi - lo))
    ts, x = np.asarray(res.ts), np.asarray(res.tip_position[:, 0])
    applied = np.asarray(res.applied_tensions[:, 0])
    up, down = ts <= 1.25, (ts > 1.25) & (ts <= 2.5)
    x_up = np.interp(tension, applied[up], x[up])
    x_down = np.interp(tension, applied[down][::-1], x[down][::-1])
    assert np.max(np.abs(x_up - lo)) < 0.05 * band
    sliding = tension <= 7.5
    assert abs(np.mean((x_down - hi)[sliding])) < 0.025 * band
    assert np.max(np.abs(x_down - hi)[sliding]) < 0.075 * band
    stuck = tension >= 8.5  # between the bounds while the contacts cross the band
    assert np.all(x_down[stuck] > lo[stuck] - 0.05 * band)
    assert np.all(x_down[stuck] < hi[stuck] - 0.1 * band)


@pytest.fixture(scope="module")
def step_result():
    times = np.linspace(0.0, DURATION, SAMPLES)
    times[1] = 0.002  # a 2 ms rise: a step
    values = np.zeros((SAMPLES, 3))
    values[1:, 0] = 5.0
    return _run(times, values)


def test_statics_with_history_follow_the_slow_dynamics(ramp_result):
    """`solve_statics_history` along the same tension samples: the quasi-static limit of the
    same law gives the rest states of the slow dynamics (to the dynamics' overshoot)."""
    _, values = _ramps()
    history = cr.solve_statics_history(ROBOT, values)
    assert history.all_success
    x_static = np.asarray(history.tip_position[:, 0])
    x_dynamic = np.asarray(ramp_result.tip_position[:, 0])
    for k, sample, tensions in ((60, 150, [5.0, 0, 0]), (-1, -1, [2.0, 0, 0])):
        gap = _band_fraction(x_static[k], tensions) - _band_fraction(x_dynamic[sample], tensions)
        assert abs(gap) < 0.02, (k, gap)
    assert np.all(np.asarray(history.friction_factor[60])[:, 0] <= -0.9)  # cable 1 slid in
    # Without friction every row is the frictionless equilibrium.
    smooth = eqx.tree_at(lambda r: r.friction_coefficient, ROBOT, jnp.asarray(0.0, jnp.float64))
    free = cr.solve_statics_history(smooth, values)
    for k in (30, 60, 120):
        ref = cr.solve_statics(smooth, values[k], friction_bound="none")
        np.testing.assert_allclose(
            np.asarray(free.tip_position[k]), np.asarray(ref.tip_position), atol=1e-10
        )
    with pytest.raises(ValueError, match="negative tension"):
        cr.solve_statics_history(ROBOT, -values)


def test_step_rests_inside_the_band_at_the_statics_of_its_friction_state(step_result):
    res = step_result
    x = np.asarray(res.tip_position[:, 0])
    assert np.ptp(x[200:]) < 1e-9  # at rest over the last second
    assert 0.0 < _band_fraction(x[-1], [5.0, 0, 0]) < 1.0
    s_end = np.asarray(res.friction_factor[-1])
    assert np.max(np.abs(s_end)) > 0.3  # the contacts hold friction at rest
    # The rest state is the static equilibrium whose contacts hold these friction factors.
    held = cr.solve_statics(ROBOT, [5.0, 0.0, 0.0], friction_bound=s_end)
    np.testing.assert_allclose(
        np.asarray(held.tip_position), np.asarray(res.tip_position[-1]), atol=1e-9
    )


def test_start_at_the_loading_bound_stays_there():
    start = cr.solve_statics(ROBOT, [5.0, 0.0, 0.0], friction_bound="loading")
    times = np.linspace(0.0, DURATION, SAMPLES)
    values = np.zeros((SAMPLES, 3))
    values[:, 0] = 5.0
    res = _run(times, values, initial=start, initial_friction="loading")
    drift = np.linalg.norm(np.asarray(res.tip_position) - np.asarray(start.tip_position), axis=-1)
    # 5e-14 m measured (nothing moves); the band is 1.4 mm wide and a memoryless law would
    # slide 0.68 mm to the frictionless equilibrium.
    assert float(np.max(drift)) < 1e-8
    np.testing.assert_allclose(np.asarray(res.friction_factor[-1]) * ROBOT.contact_mask,
                               -1.0 * ROBOT.contact_mask, atol=1e-4)  # 4e-6 measured


def test_stiction_inputs_are_checked():
    with pytest.raises(ValueError, match="friction_iterations must be None"):
        cr.ModelOptions(friction="stiction", friction_iterations=3)
    with pytest.raises(ValueError, match="initial_friction"):
        cr.simulate(
            ROBOT,
            [1.0, 0, 0],
            0.01,
            initial_friction="loading",
            model=cr.ModelOptions(friction="sat"),
        )
    with pytest.raises(ValueError, match="friction_state must have shape"):
        cr.model.kane_state(
            ROBOT,
            jnp.zeros((4, 3)),
            jnp.zeros((4, 3)),
            jnp.ones(3),
            STICTION,
            friction_state=jnp.zeros(3),
        )
    with pytest.raises(ValueError, match="presliding_length"):
        cr.paper_robot(presliding_length=0.0)
    for value in (1.0, -0.1, float("nan")):
        with pytest.raises(ValueError, match=r"Robot\.stick_fraction must"):
            cr.paper_robot(stick_fraction=value)


def _run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_friction_flag_is_checked(capsys):
    """`cr-jax simulate --friction` takes the laws' names and not together with
    `--no-friction` (exit 2 before anything is compiled); the stiction law itself runs through
    the CLI in `cr-jax paper` (tests/test_paper_dynamics.py)."""
    for extra in (["--friction", "sticky"], ["--friction", "stiction", "--no-friction"]):
        code, _, err = _run_cli(capsys, "simulate", "--tensions", "5", "0", "0",
                                "--duration", "0.02", *extra)
        assert code == 2 and "--friction" in err
