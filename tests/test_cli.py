"""The `cr-jax` command line: JSON output, physics of what it prints, errors and exit codes.

Most tests call `cr_jax.cli.main([...])` in-process, so they share the compiled statics solver;
one test runs the installed `cr-jax` console script to check the entry point.
"""

from __future__ import annotations

import json
import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest

import cr_jax
from cr_jax import cli
from cr_jax.cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def run_json(capsys, *argv):
    code, out, err = run_cli(capsys, "statics", *argv, "--json")
    return code, json.loads(out), err


@pytest.fixture(scope="module")
def small_robot_files(tmp_path_factory):
    """A 4-disk, 2-cable robot (cable 2 tied to disk 2), saved as JSON and as TOML."""
    robot = cr_jax.paper_robot(n_disks=4, hole_angle=[0.0, math.pi], tie_disk=[4, 2])
    folder = tmp_path_factory.mktemp("robots")
    paths = {}
    for ext in ("json", "toml"):
        paths[ext] = folder / f"small.{ext}"
        cr_jax.save_robot(robot, paths[ext])
    return paths


def test_statics_json_keys_shapes_and_physics(capsys):
    code, data, err = run_json(capsys, "--tensions", 5, 0, 0)
    assert code == 0, err
    for key in ("q", "disk_positions", "disk_rotations", "tip_position", "tip_rotation",
                "segment_tensions", "residual", "success", "num_steps", "friction",
                "friction_iterations", "tensions", "status", "message", "units"):
        assert key in data, key
    q = np.array(data["q"])
    pos = np.array(data["disk_positions"])
    tip = np.array(data["tip_position"])
    rot = np.array(data["tip_rotation"])
    seg = np.array(data["segment_tensions"])
    assert q.shape == (8, 3) and pos.shape == (8, 3) and rot.shape == (3, 3)
    assert seg.shape == (8, 3) and np.array(data["disk_rotations"]).shape == (8, 3, 3)
    assert data["success"] is True and data["status"] == 0 and data["message"] == "successful"
    assert data["residual"] < 1e-8 and data["num_steps"] >= 1
    assert data["friction"] == "loading" and data["friction_iterations"] is None
    assert data["tensions"] == [5.0, 0.0, 0.0]
    assert data["units"]["disk_positions"] == "m" and data["units"]["segment_tensions"] == "N"
    # The tip is the last disk; cable 1 (hole at +x0) bends the robot toward +x0, in the x-z plane.
    np.testing.assert_allclose(tip, pos[-1])
    assert tip[0] > 0.05 and abs(tip[1]) < 1e-9 and 0 < tip[2] < 0.24
    np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-12)
    # Consecutive disks are one chord of a 30 mm arc apart (<= 30 mm, close to it).
    steps = np.linalg.norm(np.diff(np.vstack([np.zeros(3), pos]), axis=0), axis=1)
    assert np.all(steps <= 0.030 + 1e-12) and np.all(steps > 0.0295)
    # Loading friction: tension starts at 5 N and falls toward the tip; idle cables carry nothing.
    assert seg[0, 0] == pytest.approx(5.0)
    assert np.all(np.diff(seg[:, 0]) < 0) and seg[-1, 0] > 0.5 * 5.0
    assert np.all(seg[:, 1:] == 0.0)


def test_gravity_only_sags_like_a_cantilever(capsys):
    code, data, _ = run_json(capsys, "--tensions", 0, 0, 0)
    assert code == 0 and data["success"]
    tip = np.array(data["tip_position"])
    assert tip[0] < 0 and abs(tip[1]) < 1e-12
    # Linear Euler-Bernoulli cantilever with the 8 disk weights as point loads (independent of
    # the model): delta = sum m g a^2 (3L - a) / (6 E J); the model is geometrically exact and
    # piecewise constant-curvature, so it agrees to a few percent.
    ei, mg, length = 2.1e11 * 5.743e-14, 1.669e-3 * 9.81, 0.24
    a = 0.03 * np.arange(1, 9)
    delta = -mg * np.sum(a**2 * (3 * length - a)) / (6 * ei)
    assert tip[0] == pytest.approx(delta, rel=0.03)


def test_friction_modes_bracket_the_frictionless_shape(capsys):
    tips, segs = {}, {}
    for mode in ("none", "loading", "unloading"):
        code, data, _ = run_json(capsys, "--tensions", 5, 0, 0, "--friction", mode)
        assert code == 0 and data["success"] and data["friction"] == mode
        tips[mode] = np.array(data["tip_position"])
        segs[mode] = np.array(data["segment_tensions"])[:, 0]
    # Friction resists the tension transmission while loading (less bending, tip further along
    # z0) and holds tension while unloading (more bending).
    assert tips["loading"][2] > tips["none"][2] > tips["unloading"][2]
    np.testing.assert_allclose(segs["none"], 5.0)
    assert np.all(np.diff(segs["unloading"]) > 0)


def test_friction_iterations_option(capsys):
    _, exact, _ = run_json(capsys, "--tensions", 5, 0, 0)
    code, three, _ = run_json(capsys, "--tensions", 5, 0, 0, "--friction-iterations", 3)
    assert code == 0 and three["success"] and three["friction_iterations"] == 3
    # Three iterations are within 1 % of the exact friction limit (Table II), so the shape moves
    # by micrometres, but it does move (the option reaches the solver).
    shift = np.linalg.norm(np.array(three["tip_position"]) - np.array(exact["tip_position"]))
    assert 1e-8 < shift < 1e-4
    t3, te = np.array(three["segment_tensions"])[:, 0], np.array(exact["segment_tensions"])[:, 0]
    assert np.max(np.abs(t3 - te) / te) < 0.01


def test_human_readable_summary(capsys):
    code, out, _ = run_cli(capsys, "statics", "--tensions", 5, 0, 0)
    assert code == 0
    assert "tip position: x = " in out and "mm" in out and "converged: yes" in out
    assert "residual" in out and "loading" in out
    with pytest.raises(json.JSONDecodeError):
        json.loads(out)


def test_plot_writes_png(capsys, tmp_path):
    target = tmp_path / "shape.png"
    code, out, _ = run_cli(capsys, "statics", "--tensions", 0, 5, 0, "--plot", target)
    assert code == 0 and str(target) in out
    data = target.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 10_000


@pytest.mark.parametrize("command", [
    ["statics", "--tensions", 0, 5, 0],
    ["simulate", "--tensions", 0, 5, 0, "--duration", 0.02, "--quiet"],
])
def test_plot_without_a_suffix_exits_2_before_computing(capsys, tmp_path, command):
    """Issue 13, defect 4: `--plot name` printed `name` but wrote `name.png`."""
    target = tmp_path / "shape"
    code, out, err = run_cli(capsys, *command, "--plot", target)
    assert code == 2 and out == "" and "--plot" in err and "should end in one of .png" in err
    assert list(tmp_path.iterdir()) == []


def test_plot_path_that_cannot_be_written_exits_2(capsys, tmp_path):
    """A name the file system refuses (too long) is found before the solve, not after."""
    target = tmp_path / ("x" * 300 + ".png")
    code, out, err = run_cli(capsys, "statics", "--tensions", 0, 5, 0, "--plot", target)
    assert code == 2 and out == "" and "--plot: cannot write" in err
    assert len(err.strip().splitlines()) == 1 and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("ext", ["json", "toml"])
def test_robot_file(capsys, small_robot_files, ext):
    code, data, err = run_json(capsys, "--tensions", 2, 1, "--robot", small_robot_files[ext])
    assert code == 0, err
    assert data["success"] and data["robot"]["n_disks"] == 4 and data["robot"]["n_cables"] == 2
    assert np.array(data["q"]).shape == (4, 3) and np.array(data["disk_positions"]).shape == (4, 3)
    seg = np.array(data["segment_tensions"])
    assert seg.shape == (4, 2)
    # Cable 2 is tied to disk 2: no tension beyond it. Cable 1 (2 N at +x, to the tip) wins over
    # cable 2 (1 N at -x) and gravity (-x) at the tip.
    assert np.all(seg[2:, 1] == 0.0) and np.all(seg[:2, 1] > 0)
    tip = np.array(data["tip_position"])
    assert tip[0] > 0 and 0 < tip[2] < 0.12


def test_robot_file_json_and_toml_agree(capsys, small_robot_files):
    tips = [run_json(capsys, "--tensions", 2, 1, "--robot", small_robot_files[e])[1]["q"]
            for e in ("json", "toml")]
    np.testing.assert_allclose(tips[0], tips[1], rtol=0, atol=1e-12)


def test_non_convergence_is_reported(capsys):
    """A solve that stops short (`--max-steps 1`: one quasi-Newton step, which leaves the load
    continuation it falls back on no step; the limit is traced, so this reuses the compiled
    solver) is printed with converged false and exit code 3."""
    code, out, err = run_cli(capsys, "statics", "--tensions", 5, 0, 0, "--max-steps", 1, "--json")
    assert code == 3
    data = json.loads(out)
    lib = cr_jax.solve_statics(cr_jax.paper_robot(), np.array([5.0, 0.0, 0.0]),
                               throw=False, solver=cr_jax.StaticsSolver(max_steps=1))
    assert data["success"] is False and data["status"] == 1 and data["num_steps"] == 1
    assert data["message"] == lib.message == "step limit reached without meeting the tolerance"
    assert data["residual"] == pytest.approx(float(lib.residual), rel=1e-12)
    assert data["residual"] > 1e-3  # far from the equilibrium after one step
    np.testing.assert_allclose(data["q"], np.asarray(lib.q), rtol=1e-12, atol=0)
    assert err.strip() == ("cr-jax: warning: statics did not converge: step limit reached "
                           "without meeting the tolerance")
    code, out, err = run_cli(capsys, "statics", "--tensions", 5, 0, 0, "--max-steps", 1)
    assert code == 3 and "converged: NO (step limit" in out and "did not converge" in err
    assert "Traceback" not in err


def test_simulate_json_and_plot(capsys, small_robot_files, tmp_path):
    """`cr-jax simulate` on the small robot: the JSON is the library's `simulate`."""
    plot = tmp_path / "motion.png"
    code, out, err = run_cli(capsys, "simulate", "--tensions", 2, 1, "--duration", 0.02,
                             "--robot", small_robot_files["json"], "--json", "--quiet",
                             "--plot", plot)
    assert code == 0, err
    data = json.loads(out)
    assert data["command"] == "simulate" and data["success"] is True
    assert data["robot"]["n_disks"] == 4 and data["units"]["t"] == "s"
    robot = cr_jax.load_robot(small_robot_files["json"])
    lib = cr_jax.simulate(robot, np.array([2.0, 1.0]), 0.02, sample_rate=1000.0)
    np.testing.assert_allclose(data["t"], np.asarray(lib.ts), rtol=0, atol=1e-15)
    np.testing.assert_allclose(data["tip_position"], np.asarray(lib.tip_position), rtol=1e-12,
                               atol=1e-15)
    assert np.array(data["q"]).shape == (21, 4, 3)
    assert data["energy_balance_error_max"] < 1e-6
    assert plot.read_bytes()[:8] == PNG_MAGIC


def _bad_files(tmp_path):
    bad_json = tmp_path / "bad.json"
    bad_json.write_text("{not json")
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("n_disks = [")
    wrong_keys = tmp_path / "wrong.json"
    wrong_keys.write_text(json.dumps({"n_disks": 3, "colour": "red"}))
    not_a_table = tmp_path / "list.json"
    not_a_table.write_text("[1, 2, 3]")
    return {"json": bad_json, "toml": bad_toml, "keys": wrong_keys, "list": not_a_table}


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["statics", "--tensions", "5", "0"], "expected 3 tensions"),
        (["statics", "--tensions", "5", "0", "0", "0"], "expected 3 tensions"),
        (["statics", "--tensions", "-1", "0", "0"], ">= 0"),
        (["statics", "--tensions", "nan", "0", "0"], "finite"),
        (["statics", "--tensions", "abc", "0", "0"], "invalid float"),
        (["statics", "--tensions", "1", "0", "0", "--friction", "sticky"], "invalid choice"),
        (["statics", "--tensions", "1", "0", "0", "--friction-iterations", "0"], ">= 1"),
        (["statics", "--tensions", "1", "0", "0", "--friction-iterations", "x"], "invalid int"),
        (["statics", "--tensions", "1", "0", "0", "--max-steps", "0"], ">= 1"),
        (["statics", "--tensions", "1", "0", "0", "--robot", "missing.json"], "not found"),
        (["statics", "--tensions", "1", "0", "0", "--robot", "robot.yaml"], ".json or .toml"),
        (["statics", "--tensions", "1", "0", "0", "--plot", "/no/such/dir/x.png"], "directory"),
        (["statics"], "--tensions"),
        (["frobnicate"], "invalid choice"),
        ([], "required"),
        (["paper"], "--out"),
        (["paper", "--out", "x", "--parts", "statics,kinetics"], "--parts"),
        (["paper", "--out", "x", "--parts", "dynamics", "--settle", "0.5"], "--settle"),
        (["paper", "--out", "x", "--dpi", "5"], "--dpi must be >= 10"),
        (["simulate", "--tensions", "1", "0", "0", "--duration", "0"], "--duration"),
        (["simulate", "--tensions", "1", "0", "--duration", "1"], "expected 3 tensions"),
        (["simulate", "--tensions", "1", "0", "0", "--duration", "1", "--rtol", "2"], "--rtol"),
        (["statics", "--tensions", "1", "0", "0", "--plot", "."], "is a directory"),
        (["statics", "--tensions", "1", "0", "0", "--plot", "a\x00b.png"], "cannot write"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, argv, fragment):
    code, out, err = run_cli(capsys, *argv)
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cr-jax: error: "), err
    assert fragment in lines[0]


@pytest.mark.parametrize("which, fragment", [("json", "not valid JSON"),
                                             ("toml", "not valid TOML"),
                                             ("keys", "unknown keys"),
                                             ("list", "top level")])
def test_malformed_robot_file_exits_2(capsys, tmp_path, which, fragment):
    path = _bad_files(tmp_path)[which]
    code, out, err = run_cli(capsys, "statics", "--tensions", 1, 0, 0, "--robot", path)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cr-jax: error: ") and fragment in lines[0]


@pytest.mark.parametrize("name, content, fragment", [
    ("deep.json", "[" * 100_000 + "]" * 100_000, "nested too deeply"),
    ("deep.toml", "a = " + "[" * 100_000 + "]" * 100_000, "nested too deeply"),
    ("binary.json", b"\xff\xfe\x00\x81\x00garbage", "not a UTF-8 text file"),
    ("huge.json", json.dumps({**cr_jax.paper_robot().to_dict(), "youngs_modulus": 10**400}),
     "wrong type"),
])
def test_hostile_robot_file_exits_2_without_traceback(capsys, tmp_path, name, content, fragment):
    """Issue 13, defect 2: a deeply nested file gave a RecursionError traceback."""
    path = tmp_path / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    code, out, err = run_cli(capsys, "statics", "--tensions", 1, 0, 0, "--robot", path)
    assert code == 2 and out == "" and "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cr-jax: error: robot file ")
    assert str(path) in lines[0] and fragment in lines[0]


def test_directory_as_input_file_exits_2(capsys, tmp_path):
    (tmp_path / "robot.json").mkdir()
    (tmp_path / "data.csv").mkdir()
    for argv, fragment in ((["statics", "--tensions", 1, 0, 0, "--robot", "robot.json"],
                            "robot.json is a directory"),
                           (["fit", "data.csv", "--out", tmp_path / "f.json"],
                            "data.csv is a directory")):
        argv = [tmp_path / a if str(a).endswith(("robot.json", "data.csv")) else a for a in argv]
        code, out, err = run_cli(capsys, *argv)
        assert code == 2 and out == "" and fragment in err and err.count("\n") == 1


class _Broken:
    def __init__(self, exception):
        self.exception = exception

    def parse_args(self, argv):
        raise self.exception


def test_unexpected_exception_is_one_line_with_exit_1(capsys, monkeypatch):
    """The last line of defence: a bug prints one line `internal error` and exits 1."""
    monkeypatch.setattr(cli, "build_parser", lambda: _Broken(RuntimeError("boom\nx")))
    code, out, err = run_cli(capsys, "statics")
    assert code == 1 and out == ""
    assert err == "cr-jax: error: internal error: RuntimeError: boom x\n"


def test_keyboard_interrupt_is_not_hidden(capsys, monkeypatch):
    monkeypatch.setattr(cli, "build_parser", lambda: _Broken(KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        main(["statics"])


def test_non_physical_robot_file_exits_2(capsys, tmp_path):
    data = cr_jax.paper_robot(n_disks=2).to_dict()
    data["segment_length"] = -0.03
    path = tmp_path / "negative.json"
    path.write_text(json.dumps(data))
    code, _, err = run_cli(capsys, "statics", "--tensions", 1, 0, 0, "--robot", path)
    assert code == 2 and "segment_length" in err and len(err.strip().splitlines()) == 1


def test_console_script_entry_point():
    script = pathlib.Path(sys.executable).with_name("cr-jax")
    assert script.exists(), "the cr-jax console script is not installed next to the interpreter"
    proc = subprocess.run([str(script), "statics", "--tensions", "1", "2"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.strip() == ("cr-jax: error: expected 3 tensions (one per cable of the "
                                   "robot), got 2")


@pytest.mark.parametrize("step", ["0", "-1e-3", "nan", "5"])
def test_simulate_bad_fixed_step_exits_2(capsys, step):
    code, out, err = run_cli(capsys, "simulate", "--tensions", 5, 0, 0, "--duration", 1,
                             "--solver", "ros34pw2", "--fixed-step", step)
    assert code == 2 and out == "" and "--fixed-step" in err and err.count("\n") == 1
