"""Time integration (`simulate`): energy conservation and dissipation, settling onto the
statics, tension profiles, solver agreement, failure reporting; the options objects
(`ModelOptions`, `Integrator`) against the legacy keywords, their validation in every entry
point, `cr-jax simulate`, and the guard on the diffrax internals `KaneChord` relies on.

Compilation dominates the cost, so every simulation here uses a 3-disk robot, the same number
of output samples (`_ts`), and one of a few option sets, each compiled once for the session.
"""

from __future__ import annotations

import json
import re

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cr_jax
from cr_jax.cli import main as cli_main

N_SAMPLES = 401


def _ts(duration):
    return np.linspace(0.0, duration, N_SAMPLES)


@pytest.fixture(scope="module")
def robot():
    return cr_jax.paper_robot(n_disks=3)


@pytest.fixture(scope="module")
def conservative_straight(robot):
    """Paper's zero-actuation release (β = −0.001 1/m), no friction, no damping, 1 s."""
    return cr_jax.simulate(
        robot,
        [0.0, 0.0, 0.0],
        _ts(1.0),
        initial="straight",
        model=cr_jax.ModelOptions(friction="none", damping=False),
        integrator=cr_jax.Integrator(rtol=1e-9, solver="dopri8"),
    )


TIP_FORCE = np.array([0.0, 0.02, 0.0])  # N, base frame: pushes the tip out of plane


@pytest.fixture(scope="module")
def conservative_tension(robot):
    """3 N on cable 1 and a constant sideways tip force, from the zero-tension equilibrium,
    frictionless, undamped, 1 s."""
    load = cr_jax.ExternalLoad.tip(robot, force=TIP_FORCE)
    return cr_jax.simulate(
        robot,
        [3.0, 0.0, 0.0],
        _ts(1.0),
        model=cr_jax.ModelOptions(friction="none", load=load, damping=False),
        integrator=cr_jax.Integrator(rtol=1e-9, solver="dopri8"),
    )


@pytest.fixture(scope="module")
def dissipative(robot):
    """5 N step in cable 1 with friction and damping (the paper's case 2 on 3 disks), 1 s."""
    return cr_jax.simulate(
        robot, [5.0, 0.0, 0.0], _ts(1.0), integrator=cr_jax.Integrator(rtol=1e-7)
    )


def _energy_scale(res):
    # The energy that sloshes between kinetic and potential form during the motion.
    return float(np.max(np.asarray(res.energies.kinetic)))


def test_energy_conserved_zero_tension(conservative_straight):
    res = conservative_straight
    assert res.success and bool(np.all(res.reached))
    e = res.energies
    total = np.asarray(e.mechanical)
    scale = _energy_scale(res)
    # Relative drift over 1 s of free oscillation (~30 periods of the first mode of 3 disks),
    # the requirement: < 1e-6 of the exchanged energy (rtol = 1e-9 gives ~1e-10).
    assert np.max(np.abs(total - total[0])) < 1e-6 * scale
    # Nothing else may contribute: no cable, no friction, no damping.
    for name in ("cable_work", "friction_loss", "damping_loss"):
        assert np.max(np.abs(np.asarray(getattr(e, name)))) < 1e-12 * scale


def test_energy_conserved_constant_frictionless_tension(robot, conservative_tension):
    """E = T_kin + V_elastic + V_gravity + Σ T ℓ − F·p_tip is constant; ℓ and p_tip are
    recomputed from q(t), independently of the integrated cable and external work."""
    res = conservative_tension
    assert res.success
    e = res.energies
    lengths = np.asarray(jax.jit(jax.vmap(lambda q: cr_jax.model.cable_lengths(robot, q)))(res.q))
    cable_potential = lengths @ np.array([3.0, 0.0, 0.0])
    load_potential = -np.asarray(res.tip_position) @ TIP_FORCE
    total = np.asarray(e.mechanical) + cable_potential + load_potential
    scale = _energy_scale(res)
    assert np.max(np.abs(total - total[0])) < 1e-6 * scale
    # The integrated actuator work is −T (ℓ(t) − ℓ(0)), the external work F·(p(t) − p(0)).
    np.testing.assert_allclose(e.cable_work, -(cable_potential - cable_potential[0]),
                               rtol=0, atol=1e-6 * scale)
    np.testing.assert_allclose(e.external_work, -(load_potential - load_potential[0]),
                               rtol=0, atol=1e-6 * scale)
    assert np.max(np.abs(np.asarray(res.q)[:, :, 1])) > 1e-3  # the side force did act
    assert np.max(np.abs(np.asarray(e.balance_error))) < 1e-6 * scale


def test_dissipation_never_creates_energy(dissipative):
    res = dissipative
    assert res.success
    e = res.energies
    scale = _energy_scale(res)
    # Mechanical energy minus the actuators' work can only go down (friction, damping).
    net = np.asarray(e.mechanical - e.cable_work)
    assert np.all(np.diff(net) < 1e-7 * scale)
    assert net[-1] < net[0] - 0.1 * scale  # and it does dissipate
    # Friction power is never positive; both losses grow monotonically.
    assert np.max(np.asarray(res.power_friction)) <= 1e-12
    assert np.max(np.asarray(res.power_damping)) <= 0.0
    assert np.all(np.diff(np.asarray(e.friction_loss)) >= -1e-9 * scale)
    assert np.all(np.diff(np.asarray(e.damping_loss)) >= -1e-9 * scale)
    assert float(e.friction_loss[-1]) > 0 and float(e.damping_loss[-1]) > 0
    # The bookkeeping closes: losses + stored energy = work done (integration error only).
    assert np.max(np.abs(np.asarray(e.balance_error))) < 1e-5 * scale


def test_in_plane_actuation_stays_in_plane(dissipative):
    """Cable 1 lies in the x0-z0 plane with gravity: γ and ε stay zero (paper Section V-C)."""
    q = np.asarray(dissipative.q)
    assert np.max(np.abs(q[:, :, 1:])) < 1e-9 * np.max(np.abs(q[:, :, 0]))


def test_damped_run_settles_on_static_equilibrium(robot):
    """With friction and damping the motion dies out on a static equilibrium of the statics
    solver inside the friction band; with the saturated-viscous law friction vanishes at rest,
    so that equilibrium is the frictionless one (docs/model.md §6.5, row P5 of §8)."""
    tensions = jnp.array([5.0, 0.0, 0.0])
    res = cr_jax.simulate(robot, tensions, _ts(4.0), integrator=cr_jax.Integrator(rtol=1e-7))
    assert res.success
    q_end = np.asarray(res.q[-1])
    assert np.max(np.abs(np.asarray(res.qd[-1]) * 0.03)) < 1e-4  # < 1e-4 rad/s: at rest
    none = cr_jax.solve_statics(robot, tensions, friction_bound="none", q0=q_end)
    load = cr_jax.solve_statics(robot, tensions, friction_bound="loading")
    unload = cr_jax.solve_statics(robot, tensions, friction_bound="unloading")
    # On the frictionless equilibrium (the static residual with s = 0 vanishes) ...
    np.testing.assert_allclose(q_end, none.q, rtol=0, atol=1e-4 * np.max(np.abs(none.q)))
    # ... which lies inside the band spanned by the loading and unloading equilibria.
    lo, hi = sorted([float(load.tip_position[0]), float(unload.tip_position[0])])
    assert lo < float(res.tip_position[-1, 0]) < hi


def test_step_profile_waits_and_jumps(robot):
    """Before a step at 0.1 s the robot rests on its equilibrium; after it, it moves. The jump
    time is stepped onto exactly (no rejected steps to find it)."""
    res = cr_jax.simulate(
        robot,
        cr_jax.StepTension([4.0, 0.0, 0.0], time=0.1),
        _ts(0.2),
        integrator=cr_jax.Integrator(rtol=1e-7),
    )
    assert res.success
    ts = np.asarray(res.ts)
    before = ts < 0.1
    q = np.asarray(res.q)
    assert np.max(np.abs(q[before] - q[0])) < 1e-9 * np.max(np.abs(q[0]))
    assert np.max(np.abs(q[-1] - q[0])) > 0.5 * np.max(np.abs(q[0]))
    np.testing.assert_allclose(res.applied_tensions[before], 0.0)
    np.testing.assert_allclose(res.applied_tensions[~before][:, 0], 4.0)


def test_tension_profiles_evaluate():
    step = cr_jax.StepTension([5.0, 0.0, 1.0], time=0.5, before=[1.0, 0.0, 0.0])
    np.testing.assert_allclose(step(0.2), [1.0, 0.0, 0.0])
    np.testing.assert_allclose(step(0.5), [5.0, 0.0, 1.0])
    ramp = cr_jax.RampTension([4.0, 2.0, 0.0], duration=0.2, start=0.1)
    np.testing.assert_allclose(ramp(0.0), 0.0)
    np.testing.assert_allclose(ramp(0.2), [2.0, 1.0, 0.0])
    np.testing.assert_allclose(ramp(1.0), [4.0, 2.0, 0.0])
    assert ramp.jump_times == (0.1, pytest.approx(0.3))
    samp = cr_jax.SampledTension([0.0, 1.0, 2.0], [[0, 0, 0], [2, 0, 0], [2, 4, 0]])
    np.testing.assert_allclose(samp(0.5), [1.0, 0.0, 0.0])
    np.testing.assert_allclose(samp(1.5), [2.0, 2.0, 0.0])
    np.testing.assert_allclose(samp(5.0), [2.0, 4.0, 0.0])
    fun = cr_jax.FunctionTension(lambda t: jnp.array([jnp.sin(t), 1.0, 0.0]), n_cables=3)
    np.testing.assert_allclose(fun(0.5), [np.sin(0.5), 1.0, 0.0])
    robot = cr_jax.paper_robot(n_disks=3)
    assert isinstance(cr_jax.as_profile(robot, [1.0, 2.0, 3.0]), cr_jax.ConstantTension)
    assert isinstance(cr_jax.as_profile(robot, lambda t: jnp.ones(3) * t), cr_jax.FunctionTension)


@pytest.mark.parametrize(
    "make",
    [
        lambda: cr_jax.ConstantTension([1.0, -2.0, 0.0]),
        lambda: cr_jax.StepTension([1.0, np.nan, 0.0]),
        lambda: cr_jax.RampTension([1.0, 0.0, 0.0], duration=0.0),
        lambda: cr_jax.SampledTension([0.0, 0.0], [[0, 0, 0], [1, 1, 1]]),
        lambda: cr_jax.FunctionTension(lambda t: jnp.ones(2), n_cables=3),
    ],
)
def test_bad_profiles_raise(make):
    with pytest.raises(ValueError):
        make()


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: cr_jax.StepTension([1.0, 0.0, 0.0], time=np.nan), "StepTension: time"),
        (lambda: cr_jax.StepTension([1.0, 0.0, 0.0], time=np.inf), "StepTension: time"),
        (lambda: cr_jax.RampTension([1.0, 0.0, 0.0], 0.1, start=np.nan), "RampTension: start"),
        (lambda: cr_jax.RampTension([1.0, 0.0, 0.0], np.inf), "RampTension: duration"),
        (lambda: cr_jax.RampTension([1.0, 0.0, 0.0], np.nan), "RampTension: duration"),
        (lambda: cr_jax.FunctionTension(lambda t: jnp.ones(3), 3, jumps=[np.nan]),
         "FunctionTension: jumps"),
    ],
)
def test_profile_times_must_be_finite(make, match):
    """A NaN or infinite step time, ramp start or duration would never come (the profile
    would silently never change): rejected when the profile is made."""
    with pytest.raises(ValueError, match=match + ".*finite"):
        make()


@pytest.mark.parametrize(
    ("tensions", "match"),
    [
        (lambda t: jnp.array([5.0, -5.0, 0.0]), "cable 2 at t = 0 s is -5 N"),
        (cr_jax.FunctionTension(lambda t: -5.0 * jnp.ones(3), 3), "cable 1 at t = 0 s is -5 N"),
        (lambda t: jnp.where(t > 0.005, jnp.array([1.0, 1.0, jnp.nan]), 1.0),
         "cable 3 at t = 0.006 s is nan N"),
    ],
)
def test_negative_or_nan_tensions_raise_before_integrating(robot, tensions, match):
    """A cable cannot push, and a NaN tension would only run the solver into its step limit:
    both are input errors found at the output times before integrating (no compilation),
    in `simulate` and in `tip_trajectory_fn`."""
    with pytest.raises(ValueError, match="^tensions: the tension of " + match):
        cr_jax.simulate(robot, tensions, 0.01)
    with pytest.raises(ValueError, match="^tensions: the tension of " + match):
        cr_jax.tip_trajectory_fn(robot, tensions, 0.01)


def test_negative_tension_is_found_under_jit(robot):
    """The check evaluates a concrete profile also inside a caller's `jit` (before tracing the
    integration)."""
    with pytest.raises(ValueError, match="cable 1 at t = 0 s is -5 N"):
        jax.make_jaxpr(lambda a: cr_jax.simulate(robot, lambda t: -5.0 * jnp.ones(3), 0.01,
                                                 initial=(a, a)).q)(jnp.zeros((3, 3)))


def test_bad_inputs_raise(robot):
    with pytest.raises(ValueError, match="cables"):
        cr_jax.simulate(robot, [1.0, 2.0], 0.1)
    with pytest.raises(ValueError, match="duration"):
        cr_jax.simulate(robot, [1.0, 0.0, 0.0], -1.0)
    with pytest.raises(ValueError, match="initial"):
        cr_jax.simulate(robot, [1.0, 0.0, 0.0], 0.1, initial="upside-down")
    with pytest.raises(ValueError, match="shape"):
        cr_jax.simulate(robot, [1.0, 0.0, 0.0], 0.1, initial=np.zeros((4, 3)))
    with pytest.raises(ValueError, match="solver"):
        cr_jax.simulate(
            robot, [1.0, 0.0, 0.0], 0.1, integrator=cr_jax.Integrator(solver="rk-magic")
        )
    with pytest.raises(ValueError, match="rtol"):
        cr_jax.simulate(robot, [1.0, 0.0, 0.0], 0.1, integrator=cr_jax.Integrator(rtol=0.0))
    with pytest.raises(ValueError, match="times: output times must be"):
        cr_jax.simulate(robot, [1.0, 0.0, 0.0], [0.0, 0.2, 0.1])


def test_failed_integration_reports_status(robot):
    kw = dict(initial="straight", model=cr_jax.ModelOptions(friction="none", damping=False),
              integrator=cr_jax.Integrator(solver="tsit5", rtol=1e-10, max_steps=20))
    res = cr_jax.simulate(robot, [0.0, 0.0, 0.0], _ts(1.0), throw=False, **kw)
    assert not res.success and int(res.status) != 0
    assert res.message.startswith("step limit reached")
    assert res.result == cr_jax.RESULTS.max_steps_reached
    # ... and where to raise the budget, in Python and on the command line.
    assert "Integrator(max_steps=...)" in res.message and "--max-steps" in res.message
    reached = np.asarray(res.reached)
    assert reached[0] and not reached[-1]
    # What was reached is finite; what was not is marked NaN, never silently wrong.
    assert np.all(np.isfinite(np.asarray(res.q)[reached]))
    assert np.all(np.isnan(np.asarray(res.q)[~reached]))
    with pytest.raises(cr_jax.IntegrationError, match="step limit reached"):
        cr_jax.simulate(robot, [0.0, 0.0, 0.0], _ts(1.0), **kw)


def test_solvers_agree(robot):
    """The explicit solver and the stiff one (Kvaerno5 with the approximate Newton matrix of
    `KaneChord`) give the same trajectory through the friction-dominated transient."""
    res = cr_jax.simulate(robot, [5.0, 0.0, 0.0], _ts(0.2),
                          integrator=cr_jax.Integrator(solver="kvaerno5", rtol=1e-8))
    ref = cr_jax.simulate(robot, [5.0, 0.0, 0.0], _ts(0.2),
                          integrator=cr_jax.Integrator(solver="tsit5", rtol=1e-8))
    assert res.success and ref.success
    q_ref = np.asarray(ref.q)
    # Two rtol = 1e-8 solutions (global error ~1e-7 of the motion): agree to 1e-5.
    np.testing.assert_allclose(res.q, q_ref, rtol=0, atol=1e-5 * np.max(np.abs(q_ref)))


def test_initial_states(robot):
    q, qd = cr_jax.initial_state(robot, "straight")
    np.testing.assert_allclose(q[:, 0], -0.001)
    np.testing.assert_allclose(q[:, 1:], 0.0)
    np.testing.assert_allclose(qd, 0.0)
    eq = cr_jax.solve_statics(robot, jnp.zeros(3), friction_bound="none")
    q, qd = cr_jax.initial_state(robot, "equilibrium")
    np.testing.assert_allclose(q, eq.q, rtol=1e-12, atol=1e-14)
    q, qd = cr_jax.initial_state(robot, (np.ones((3, 3)), 2 * np.ones((3, 3))))
    np.testing.assert_allclose(qd, 2.0)


# ---------------------------------------------------------------------------------------------
# The options objects (ModelOptions, Integrator)


def test_stepsize_controller_excludes_tolerances():
    with pytest.raises(ValueError, match="give rtol/pid or a stepsize_controller, not both"):
        cr_jax.Integrator(stepsize_controller=diffrax.PIDController(rtol=1e-6, atol=1e-9),
                          rtol=1e-6, pid=(0, 1, 0))
    with pytest.raises(ValueError, match="ConstantStepSize controller needs dt0"):
        cr_jax.Integrator(stepsize_controller=diffrax.ConstantStepSize())


def test_option_values_are_normalised():
    assert cr_jax.ModelOptions().friction == cr_jax.SaturatedFriction()
    assert cr_jax.ModelOptions(friction="none").friction == cr_jax.NoFriction()
    assert cr_jax.ModelOptions(friction="smooth") == cr_jax.ModelOptions(friction="smooth")
    assert cr_jax.ModelOptions(friction="stiction").friction == cr_jax.Stiction()
    assert cr_jax.ModelOptions(damping=np.bool_(False)).damping is False
    assert cr_jax.Integrator(adjoint=None) == cr_jax.Integrator()
    assert cr_jax.Integrator(pid=[0.1, 0.5, 0]).pid == (0.1, 0.5, 0.0)
    assert cr_jax.DERIVATIVE_INTEGRATOR == cr_jax.Integrator(dt0=cr_jax.DERIVATIVE_DT0,
                                                             dtmax=cr_jax.DERIVATIVE_DTMAX)
    assert cr_jax.Integrator(solver="kvaerno5").implicit and not cr_jax.Integrator().implicit


ENTRY_POINTS = {
    "simulate": lambda robot, **kw: cr_jax.simulate(robot, [1.0, 0.0, 0.0], 0.01, **kw),
    "simulate (batch)": lambda robot, **kw: cr_jax.simulate(robot, [[1.0, 0.0, 0.0]], 0.01,
                                                            **kw),
    "tip_trajectory_fn": lambda robot, **kw: cr_jax.tip_trajectory_fn(
        robot, [1.0, 0.0, 0.0], 0.01, **kw
    ),
}
BAD_OPTIONS = [
    ("Integrator", dict(rtol=0.0), "rtol must be a number in"),
    ("Integrator", dict(rtol=2.0), "rtol must be a number in"),
    ("Integrator", dict(atol=-1e-9), "atol must be"),
    ("Integrator", dict(max_steps=True), "max_steps must be a positive integer"),
    ("Integrator", dict(max_steps=2.5), "max_steps must be a positive integer"),
    ("Integrator", dict(solver="rk-magic"), "solver must be one of"),
    ("Integrator", dict(jacobian="approx"), "jacobian must be"),
    ("Integrator", dict(dt0=0.0), "dt0 must be"),
    ("Integrator", dict(pid=(0.1, 0.2)), "pid must be"),
    ("Integrator", dict(adjoint="reverse"), "adjoint must be a diffrax adjoint"),
    ("Integrator", dict(stepsize_controller="pid"), "stepsize_controller must be a diffrax"),
    ("ModelOptions", dict(friction="loading"), "friction must be a friction law .* 'sat'"),
    ("ModelOptions", dict(friction=True), "friction must be a friction law .* 'stiction'"),
    ("ModelOptions", dict(friction_iterations=0), "friction_iterations must be >= 1"),
    ("ModelOptions", dict(damping="yes"), "damping must be True or False"),
    ("ModelOptions", dict(load=3.0), "load must be a cr_jax.ExternalLoad"),
]


@pytest.mark.parametrize(("cls", "options", "match"), BAD_OPTIONS)
def test_bad_options_raise_a_one_line_error(cls, options, match):
    """A bad option is a one-line ValueError from the options object, before anything is
    compiled."""
    with pytest.raises(ValueError, match=match) as direct:
        getattr(cr_jax, cls)(**options)
    assert "\n" not in str(direct.value)


@pytest.mark.parametrize("entry", sorted(ENTRY_POINTS))
def test_options_are_objects_only(robot, entry):
    """Options are `model=`/`integrator=` objects: loose option keywords are not accepted, and
    an object of the wrong type is a one-line ValueError naming the entry point."""
    call = ENTRY_POINTS[entry]
    with pytest.raises(TypeError):
        call(robot, rtol=1e-6)
    with pytest.raises(ValueError, match="model must be a cr_jax.ModelOptions, got str"):
        call(robot, model="sat")
    with pytest.raises(ValueError, match="integrator must be a cr_jax.Integrator"):
        call(robot, integrator=cr_jax.ModelOptions())


def test_diffrax_internals_are_as_expected():
    """`KaneChord` builds diffrax's private chord state and reads the stage data diffrax hands
    its root finder; this fails (naming the diffrax version) when an upgrade changes them."""
    cr_jax.KaneChord.check_diffrax()


def test_diffrax_internals_check_fails_loudly(monkeypatch):
    import diffrax._solver.runge_kutta as rk

    monkeypatch.setattr(rk, "_implicit_relation_f", lambda fi, args: fi)
    with pytest.raises(RuntimeError, match=f"diffrax {diffrax.__version__} changed"):
        cr_jax.KaneChord.check_diffrax()


# ---------------------------------------------------------------------------------------------
# cr-jax simulate


@pytest.fixture(scope="module")
def robot_file(robot, tmp_path_factory):
    path = tmp_path_factory.mktemp("robot") / "robot3.json"
    cr_jax.save_robot(robot, path)
    return str(path)


def test_cli_simulate_is_simulate(capsys, robot, robot_file):
    """`cr-jax simulate` runs `simulate` with the options of its flags (same numbers; the
    compilation of `dissipative`: 401 samples, default model, rtol traced)."""
    code = cli_main(["simulate", "--tensions", "4", "0", "0", "--duration", "0.05",
                     "--sample-rate", "8000", "--rtol", "1e-7", "--robot", robot_file, "--json",
                     "--quiet"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["success"] and out["friction"] and out["damping"]
    ref = cr_jax.simulate(robot, [4.0, 0.0, 0.0], 0.05, sample_rate=8000,
                          integrator=cr_jax.Integrator(rtol=1e-7))
    np.testing.assert_array_equal(out["tip_position"], np.asarray(ref.tip_position))
    assert out["stats"]["num_steps"] == int(ref.num_steps)


@pytest.mark.parametrize(("tensions", "flags", "match"), [
    (["1", "0", "0"], ["--rtol", "0"], r"--rtol must be in \(0, 1\)"),
    (["1", "0", "0"], ["--duration", "-1"], "--duration must be a positive"),
    (["1", "0"], [], "expected 3 tensions"),
    (["1", "0", "0"], ["--max-steps", "0"], "--max-steps must be >= 1"),
])
def test_cli_simulate_bad_input_exits_2(capsys, robot_file, tensions, flags, match):
    argv = ["simulate", "--robot", robot_file, "--quiet", "--tensions", *tensions]
    argv += flags if "--duration" in flags else ["--duration", "0.01", *flags]
    assert cli_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(match, err), err


def test_cli_simulate_max_steps(capsys, robot_file):
    """`--max-steps` is the solver's step budget; a run that uses it up exits 3 with a warning
    that names the option (the compilation of `test_failed_integration_reports_status`)."""
    code = cli_main(["simulate", "--tensions", "0", "0", "0", "--duration", "1",
                     "--sample-rate", "400", "--initial", "straight", "--no-friction",
                     "--no-damping", "--solver", "tsit5", "--rtol", "1e-10", "--max-steps", "20",
                     "--robot", robot_file, "--quiet"])
    captured = capsys.readouterr()
    assert code == 3
    assert re.search(r"steps: 20 \(", captured.out), captured.out
    err = captured.err.strip()
    assert len(err.splitlines()) == 1 and "step limit" in err and "--max-steps N" in err, err


def test_robot_changed_by_tree_at_is_checked_by_the_dynamics(robot):
    """A Robot edited with eqx.tree_at skips Robot.__init__: the dynamics entry points check it
    before anything is compiled (issue 13, defect 8, as for the statics)."""
    bad = eqx.tree_at(lambda r: r.youngs_modulus, robot, -robot.youngs_modulus)
    profile = cr_jax.StepTension([1.0] + [0.0] * (robot.n_cables - 1))
    # From "straight": no statics solve (which checks the robot too) comes first.
    calls = [
        lambda: cr_jax.simulate(bad, profile, 0.01, initial="straight"),
        lambda: cr_jax.simulate(bad, np.ones((2, robot.n_cables)), 0.01, initial="straight"),
        lambda: cr_jax.tip_trajectory_fn(bad, profile, 0.01, initial="straight"),
    ]
    for call in calls:
        with pytest.raises(ValueError, match=r"Robot\.youngs_modulus must be > 0"):
            call()
