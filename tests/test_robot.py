"""Robot description: validation, serialisation, and gradients with respect to its leaves."""

from __future__ import annotations

import json
import math

import equinox as eqx
import helpers
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cr_jax


def base_kwargs(**overrides):
    kw = dict(
        n_disks=3,
        segment_length=0.03,
        disk_mass=1.669e-3,
        disk_inertia_radial=9.821e-8,
        disk_inertia_axial=1.654e-7,
        youngs_modulus=2.1e11,
        shear_modulus=8.0e10,
        area_moment=5.743e-14,
        polar_moment=1.149e-13,
        hole_radius=0.0125,
        hole_angle=[0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0],
    )
    kw.update(overrides)
    return kw


def test_valid_robot_builds_and_broadcasts():
    r = cr_jax.Robot(**base_kwargs())
    assert r.n_disks == 3 and r.n_cables == 3 and r.n_coordinates == 9
    assert r.tie_disk == (3, 3, 3)
    for name in ("segment_length", "disk_mass", "youngs_modulus", "polar_moment"):
        assert getattr(r, name).shape == (3,)
        assert getattr(r, name).dtype == jnp.float64
    assert r.hole_radius.shape == (3,)
    # Eq. (28): the three holes of the paper robot.
    rh = 0.0125
    expected = rh * np.array([[1, 0, 0], [-0.5, math.sqrt(3) / 2, 0], [-0.5, -math.sqrt(3) / 2, 0]])
    np.testing.assert_allclose(np.asarray(r.hole_vectors), expected, atol=1e-17)


POSITIVE_FIELDS = [
    "segment_length",
    "disk_mass",
    "disk_inertia_radial",
    "disk_inertia_axial",
    "youngs_modulus",
    "shear_modulus",
    "area_moment",
    "polar_moment",
    "hole_radius",
    "saturation_speed",
]
NON_NEGATIVE_FIELDS = ["friction_coefficient", "bending_damping", "torsion_damping"]


@pytest.mark.parametrize("name", POSITIVE_FIELDS)
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_non_positive_parameter_rejected(name, value):
    with pytest.raises(ValueError, match=rf"Robot\.{name} must be > 0"):
        cr_jax.Robot(**base_kwargs(**{name: value}))


@pytest.mark.parametrize("name", POSITIVE_FIELDS[:8])
def test_one_bad_disk_is_enough(name):
    values = np.full(3, 1.0)
    values[1] = 0.0
    with pytest.raises(ValueError, match=rf"Robot\.{name} must be > 0"):
        cr_jax.Robot(**base_kwargs(**{name: values}))


@pytest.mark.parametrize("name", NON_NEGATIVE_FIELDS)
def test_negative_friction_or_damping_rejected(name):
    with pytest.raises(ValueError, match=rf"Robot\.{name} must be >= 0"):
        cr_jax.Robot(**base_kwargs(**{name: -1e-3}))
    cr_jax.Robot(**base_kwargs(**{name: 0.0}))  # zero is allowed


@pytest.mark.parametrize(
    "name", POSITIVE_FIELDS + NON_NEGATIVE_FIELDS + ["hole_angle", "gravity"]
)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_parameter_rejected(name, bad):
    if name == "hole_angle":
        value = [0.0, bad, 1.0]
    elif name == "gravity":
        value = (bad, 0.0, 0.0)
    else:
        value = bad
    with pytest.raises(ValueError, match=rf"Robot\.{name} must be finite"):
        cr_jax.Robot(**base_kwargs(**{name: value}))


@pytest.mark.parametrize("tie", [0, -1, 4, 10])
def test_tie_disk_out_of_range(tie):
    with pytest.raises(ValueError, match=r"tie_disk\[1\] = .* out of range"):
        cr_jax.Robot(**base_kwargs(tie_disk=(3, tie, 2)))


@pytest.mark.parametrize("tie", [7.6, 3.0, "3", True, np.float64(2.0)])
def test_tie_disk_must_be_integers(tie):
    # Once truncated silently (7.6 -> 7) or parsed ("8" -> 8).
    with pytest.raises(ValueError, match=r"tie_disk: expected integers"):
        cr_jax.Robot(**base_kwargs(tie_disk=(3, tie, 2)))
    with pytest.raises(ValueError, match=r"tie_disk: expected integers"):
        cr_jax.Robot(**base_kwargs(n_disks=8, tie_disk=tie, hole_angle=[0.0]))


def test_tie_disk_accepts_python_and_numpy_integers():
    assert cr_jax.Robot(**base_kwargs(tie_disk=np.array([3, 2, 1]))).tie_disk == (3, 2, 1)
    assert cr_jax.Robot(**base_kwargs(tie_disk=[np.int32(2), 3, 1])).tie_disk == (2, 3, 1)


def test_tie_disk_wrong_length():
    with pytest.raises(ValueError, match=r"tie_disk: expected 3 entries"):
        cr_jax.Robot(**base_kwargs(tie_disk=(3, 3)))


@pytest.mark.parametrize(
    "name, value",
    [
        ("segment_length", np.full(4, 0.03)),
        ("disk_mass", np.full(2, 1e-3)),
        ("youngs_modulus", np.full((3, 1), 2e11)),
        ("polar_moment", np.full((1, 3), 1e-13)),
        ("hole_radius", [0.01, 0.01]),
        ("gravity", (0.0, -9.81)),
        ("friction_coefficient", [0.1, 0.2]),
    ],
)
def test_wrong_shape_rejected(name, value):
    with pytest.raises(ValueError, match=rf"Robot\.{name}: expected a scalar or shape"):
        cr_jax.Robot(**base_kwargs(**{name: value}))


@pytest.mark.parametrize("value", [[[0.0, 1.0], [2.0, 3.0]], []])
def test_bad_hole_angle_array(value):
    with pytest.raises(ValueError, match=r"Robot\.hole_angle: expected a 1-D array"):
        cr_jax.Robot(**base_kwargs(hole_angle=value))


@pytest.mark.parametrize("n", [0, -2, 2.0, True, "3"])
def test_bad_n_disks(n):
    with pytest.raises(ValueError, match=r"n_disks must be a positive integer"):
        cr_jax.Robot(**base_kwargs(n_disks=n))


# -- solve_statics argument validation (all raised before anything is compiled) ----------------


@pytest.mark.parametrize(
    "tensions, match",
    [
        ((-1.0, 0.0, 0.0), r">= 0"),
        ((0.0, 0.0, -1e-9), r">= 0"),
        ((math.nan, 0.0, 0.0), r"finite"),
        ((0.0, math.inf, 0.0), r"finite"),
        ((1.0, 2.0), r"expected shape \(3,\)"),
        ((1.0, 2.0, 3.0, 4.0), r"expected shape \(3,\)"),
        (((1.0, 2.0, 3.0),), r"expected shape \(3,\)"),
        (5.0, r"expected shape \(3,\)"),
    ],
)
def test_solve_statics_rejects_bad_tensions(paper_robot, tensions, match):
    with pytest.raises(ValueError, match=match):
        cr_jax.solve_statics(paper_robot, tensions)


@pytest.mark.parametrize("mode", ["sliding", "Loading", "", "static"])
def test_solve_statics_rejects_bad_friction_mode(paper_robot, mode):
    with pytest.raises(ValueError, match=r"friction must be one of"):
        cr_jax.solve_statics(paper_robot, (1.0, 0.0, 0.0), friction_bound=mode)


def test_solve_statics_rejects_bad_friction_array(paper_robot):
    with pytest.raises(ValueError, match=r"friction array must broadcast"):
        cr_jax.solve_statics(paper_robot, (1.0, 0.0, 0.0), friction_bound=np.zeros((3, 3)))


@pytest.mark.parametrize("value", [1.5, -2.0, math.nan])
def test_solve_statics_rejects_friction_factor_outside_unit_interval(paper_robot, value):
    # The documented domain of s is [-1, 1] (the error message of friction_sign says so): with
    # |s| > 1 the capstan factor (1 + s t)/(1 - s t) is not a physical friction law (friction
    # would exceed the belt-friction bound), and NaN propagates silently into the equilibrium.
    with pytest.raises(ValueError, match=r"friction"):
        cr_jax.solve_statics(paper_robot, (1.0, 0.0, 0.0), friction_bound=value)


@pytest.mark.parametrize("k", [0, -1, 2.7, 3.0, "3", True])
def test_solve_statics_rejects_bad_friction_iterations(paper_robot, k):
    with pytest.raises(ValueError, match=r"friction_iterations must be >= 1"):
        cr_jax.solve_statics(paper_robot, (1.0, 0.0, 0.0), friction_iterations=k)


@pytest.mark.parametrize("shape", [(8, 2), (7, 3), (24,), (3, 8)])
def test_solve_statics_rejects_bad_q0(paper_robot, shape):
    with pytest.raises(ValueError, match=r"q0: expected shape \(8, 3\)"):
        cr_jax.solve_statics(paper_robot, (1.0, 0.0, 0.0), q0=np.zeros(shape))


@pytest.mark.parametrize("settings", [dict(max_steps=0), dict(max_steps=-3), dict(atol=-1.0),
                                      dict(atol=math.nan), dict(max_step=0.0),
                                      dict(max_step=-0.5), dict(rtol=math.nan)])
def test_solver_rejects_bad_settings(settings):
    with pytest.raises(ValueError, match=rf"StaticsSolver: {next(iter(settings))}"):
        cr_jax.StaticsSolver(**settings)


def negative_modulus(robot):
    return eqx.tree_at(lambda r: r.youngs_modulus, robot, -robot.youngs_modulus)


@pytest.mark.parametrize("entry", [
    lambda r: cr_jax.solve_statics(r, (1.0, 0.0, 0.0)),
    lambda r: cr_jax.solve_statics(r, (1.0, 0.0, 0.0), throw=False),
    lambda r: cr_jax.tip_jacobian(r, (1.0, 0.0, 0.0)),
    lambda r: cr_jax.sweep_statics(r, [[1.0, 0.0, 0.0]]),
    lambda r: cr_jax.continuation(r, [[1.0, 0.0, 0.0]]),
    lambda r: cr_jax.hysteresis_loop(r, 1, 2.0, 3),
    lambda r: cr_jax.parameter_jacobian(r, (1.0, 0.0, 0.0)),
    lambda r: cr_jax.tip_jacobians(r, [[1.0, 0.0, 0.0]]),
    lambda r: cr_jax.modal_analysis(r),
    lambda r: cr_jax.inverse_statics(r, (0.0, 0.0, 0.2)),
    lambda r: cr_jax.fit_parameters(r, cr_jax.Measurements(
        np.zeros((2, 3)), np.zeros(2), np.zeros((2, 1, 3)), (8,)), ("mu",)),
])
def test_robot_changed_by_tree_at_is_checked_at_the_statics_api(paper_robot, entry):
    # eqx.tree_at skips Robot.__init__: a negative E once solved to status 0.
    with pytest.raises(ValueError, match=r"Robot\.youngs_modulus must be > 0"):
        entry(negative_modulus(paper_robot))


def test_check_robot_cache_tells_robots_apart(paper_robot):
    cr_jax.solve_statics(paper_robot, (1.0, 0.0, 0.0))  # paper_robot now cached as checked
    for _ in range(3):  # new objects (ids may be reused once the old ones are gone)
        with pytest.raises(ValueError, match=r"youngs_modulus must be > 0"):
            cr_jax.solve_statics(negative_modulus(paper_robot), (1.0, 0.0, 0.0))
    wrong_shape = eqx.tree_at(lambda r: r.shear_modulus, paper_robot, jnp.ones(3))
    with pytest.raises(ValueError, match=r"Robot\.shear_modulus: expected shape \(8,\)"):
        cr_jax.solve_statics(wrong_shape, (1.0, 0.0, 0.0))
    nan_gravity = eqx.tree_at(lambda r: r.gravity, paper_robot, jnp.array([0.0, jnp.nan, 0.0]))
    with pytest.raises(ValueError, match=r"Robot\.gravity must be finite"):
        cr_jax.sweep_statics(nan_gravity, [[1.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match=r"robot: expected a Robot, got dict"):
        cr_jax.solve_statics(paper_robot.to_dict(), (1.0, 0.0, 0.0))


def test_segment_tensions_iterated_rejects_zero_iterations(small_robot):
    eta = jnp.zeros((3, 3))
    with pytest.raises(ValueError, match=r"friction iterations must be >= 1"):
        cr_jax.model.segment_tensions_iterated(small_robot, jnp.ones(3), eta, -jnp.ones((3, 3)), 0)


# -- serialisation -------------------------------------------------------------------------------


def odd_robot():
    """Every field non-default and non-uniform, so a round trip cannot pass by accident."""
    return cr_jax.Robot(
        n_disks=3,
        segment_length=[0.031, 0.0275, 0.02],
        disk_mass=[1.7e-3, 1.3e-3, 0.1 + 0.2],  # 0.30000000000000004: needs repr-exact floats
        disk_inertia_radial=[9.8e-8, 9.7e-8, 9.6e-8],
        disk_inertia_axial=[1.6e-7, 1.5e-7, 1.4e-7],
        youngs_modulus=[2.1e11, 2.0e11, 1.9e11],
        shear_modulus=[8.0e10, 7.9e10, 7.8e10],
        area_moment=[5.7e-14, 5.6e-14, 5.5e-14],
        polar_moment=[1.1e-13, 1.2e-13, 1.3e-13],
        hole_radius=[0.0125, 0.01],
        hole_angle=[0.1, math.pi / 3],
        tie_disk=(2, 3),
        friction_coefficient=0.17,
        saturation_speed=0.04,
        bending_damping=2e-6,
        torsion_damping=3e-5,
        gravity=(0.0, -9.81, 1.0 / 3.0),
    )


def assert_same_robot(a: cr_jax.Robot, b: cr_jax.Robot):
    assert a.tie_disk == b.tie_disk
    la, ta = jax.tree_util.tree_flatten(a)
    lb, tb = jax.tree_util.tree_flatten(b)
    assert ta == tb
    for x, y in zip(la, lb):
        assert x.shape == y.shape and x.dtype == y.dtype
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))  # bit-exact


@pytest.mark.parametrize("suffix", [".json", ".toml", ".JSON"])
def test_save_load_round_trip(tmp_path, suffix):
    robot = odd_robot()
    path = tmp_path / f"robot{suffix}"
    cr_jax.save_robot(robot, path)
    assert_same_robot(robot, cr_jax.load_robot(path))
    assert_same_robot(robot, cr_jax.load_robot(str(path)))


def test_round_trip_of_paper_robot_and_dict(tmp_path, paper_robot):
    assert_same_robot(paper_robot, cr_jax.Robot.from_dict(paper_robot.to_dict()))
    cr_jax.save_robot(paper_robot, tmp_path / "p.toml")
    assert_same_robot(paper_robot, cr_jax.load_robot(tmp_path / "p.toml"))
    # The TOML file is a real TOML document, the JSON file a real JSON document.
    cr_jax.save_robot(paper_robot, tmp_path / "p.json")
    assert json.loads((tmp_path / "p.json").read_text())["n_disks"] == 8


def test_scalar_per_disk_values_in_file_broadcast(tmp_path):
    data = base_kwargs()
    (tmp_path / "r.json").write_text(json.dumps(data))
    robot = cr_jax.load_robot(tmp_path / "r.json")
    assert_same_robot(robot, cr_jax.Robot(**base_kwargs()))


@pytest.mark.parametrize(
    "name, text",
    [
        ("bad.json", '{"n_disks": 3, "segment_length": 0.03,'),
        ("bad.toml", "n_disks = 3\nsegment_length = [0.03,\n"),
        ("list.json", "[1, 2, 3]"),
        ("empty.json", ""),
        ("str.json", '"robot"'),
    ],
)
def test_malformed_file(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(ValueError):
        cr_jax.load_robot(path)


@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_unknown_key_in_file(tmp_path, suffix):
    robot = cr_jax.paper_robot(n_disks=3)
    path = tmp_path / f"r{suffix}"
    cr_jax.save_robot(robot, path)
    if suffix == ".json":
        data = json.loads(path.read_text())
        data["youngs_modulos"] = 1.0
        path.write_text(json.dumps(data))
    else:
        path.write_text(path.read_text() + "youngs_modulos = 1.0\n")
    with pytest.raises(ValueError, match=r"unknown keys \['youngs_modulos'\]"):
        cr_jax.load_robot(path)


def test_missing_key_and_missing_file(tmp_path):
    data = base_kwargs()
    del data["disk_mass"]
    (tmp_path / "r.json").write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"missing keys \['disk_mass'\]"):
        cr_jax.load_robot(tmp_path / "r.json")
    with pytest.raises(ValueError, match=r"not found"):
        cr_jax.load_robot(tmp_path / "nope.json")


def test_invalid_values_in_file_are_validated(tmp_path):
    (tmp_path / "r.json").write_text(json.dumps(base_kwargs(disk_mass=-1.0)))
    with pytest.raises(ValueError, match=r"Robot\.disk_mass must be > 0"):
        cr_jax.load_robot(tmp_path / "r.json")


# -- gradients with respect to the robot ------------------------------------------------------

T_GRAD = (4.0, 2.5, 1.0)


def tip_x(robot):
    return float(cr_jax.solve_statics(robot, jnp.asarray(T_GRAD)).tip_position[0])


def tip_x_of_e(e):
    """tip x as a function of a scalar E, through the public builder (E may be a tracer)."""
    robot = cr_jax.paper_robot(youngs_modulus=e)
    return cr_jax.solve_statics(robot, jnp.asarray(T_GRAD)).tip_position[0]


def robot_jacobian(robot):
    """∂(tip position)/∂(every Robot leaf) at T_GRAD, loading friction (shared program)."""
    s = cr_jax.model.friction_sign(robot, "loading")
    return helpers.statics_tip_jacfwd(robot, jnp.asarray(T_GRAD), s)[0]


# Relative step 1e-4 for the central differences below: truncation ~(1e-4)² relative, and the
# Newton solves are converged to ~1e-12 of |tip| (0.1 m), so round-off in the quotient is
# ~1e-12 / 1e-4 relative: both far below the 1e-6 tolerance used.
REL = 1e-4


def test_gradient_wrt_robot_leaves_matches_central_differences(paper_robot):
    jac = robot_jacobian(paper_robot)
    assert isinstance(jac, cr_jax.Robot)
    for leaf in jax.tree_util.tree_leaves(jac):
        assert np.all(np.isfinite(np.asarray(leaf)))

    def fd(name):
        # Directional derivative along x -> x (1 + α): Σ_i x_i ∂f/∂x_i.
        def value(alpha):
            x = getattr(paper_robot, name)
            return tip_x(eqx.tree_at(lambda r: getattr(r, name), paper_robot, x * (1 + alpha)))

        return (value(REL) - value(-REL)) / (2 * REL)

    for name in ("youngs_modulus", "disk_mass", "hole_radius", "friction_coefficient",
                 "segment_length", "area_moment", "hole_angle"):
        x = np.asarray(getattr(paper_robot, name))
        ad = float(np.sum(x * np.asarray(getattr(jac, name))[0]))  # row 0: tip x
        num = fd(name)
        assert abs(num) > 1e-6  # every one of these moves the tip
        assert abs(ad - num) <= 1e-6 * abs(num) + 1e-12, (name, ad, num)
    # A single disk's mass, by itself (per-disk leaves get per-disk derivatives).
    m = paper_robot.disk_mass
    h = REL * float(m[4])
    num = (tip_x(eqx.tree_at(lambda r: r.disk_mass, paper_robot, m.at[4].add(h)))
           - tip_x(eqx.tree_at(lambda r: r.disk_mass, paper_robot, m.at[4].add(-h)))) / (2 * h)
    np.testing.assert_allclose(float(jac.disk_mass[0, 4]), num, rtol=1e-6)
    # Leaves that cannot matter at rest are exactly zero (damping, inertia, saturation speed).
    for name in ("bending_damping", "torsion_damping", "disk_inertia_radial",
                 "saturation_speed"):
        assert np.all(np.asarray(getattr(jac, name)) == 0.0), name


def test_gradient_wrt_youngs_modulus_through_builder(paper_robot):
    e = 2.1e11
    h = REL * e
    num = (float(tip_x_of_e(e + h)) - float(tip_x_of_e(e - h))) / (2 * h)
    assert num < 0  # a stiffer core bends less toward the pulled cable 1 (+x)
    # d/dE of the uniform E is the sum of the per-disk derivatives on the Robot pytree.
    ad = float(np.sum(np.asarray(robot_jacobian(paper_robot).youngs_modulus)[0]))
    assert abs(ad - num) <= 1e-6 * abs(num)
    # The builder accepts a traced E (its validation skips tracers), so grad traces through it.
    # (eval_shape traces without compiling one more gradient program.)
    out = jax.eval_shape(jax.grad(tip_x_of_e), jnp.asarray(e))
    assert out.shape == () and out.dtype == jnp.float64
