"""`cr-jax sweep` and `cr-jax fit`, run in-process through `cr_jax.cli.main`: outputs, exit
codes (0 ok, 2 bad input with a one-line error, 3 not converged) and the agreement of the
CSV/JSON with the library.

Compile budget: the paper robot and the example data, so the sweep reuses the compiled
continuation block and the fit the derivative kernel of the other workflow tests.
"""

from __future__ import annotations

import csv
import json
import pathlib

import numpy as np
import pytest

import cr_jax
from cr_jax.cli import main

EXAMPLES = pathlib.Path(__file__).parents[1] / "examples"
pytestmark = pytest.mark.optimised  # long fits and simulations (conftest.py)


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_help_lists_every_subcommand(capsys):
    code, out, err = run(capsys, "--help")
    assert code == 0 and err == ""
    for name in ("statics", "paper", "simulate", "sweep", "fit", "plan"):
        assert f"    {name} " in out, name
    code, out, _ = run(capsys, "sweep", "--help")
    assert code == 0 and "--dynamics DURATION" in out and "--friction-iterations K" in out


def read_rows(path):
    lines = [ln for ln in pathlib.Path(path).read_text().splitlines() if not ln.startswith("#")]
    return list(csv.DictReader(lines))


def test_sweep_cycle_writes_csv_and_plot(capsys, tmp_path):
    out, plot = tmp_path / "sweep.csv", tmp_path / "sweep.png"
    code, text, err = run(capsys, "sweep", "--cable", 1, "--from", 0, "--to", 10, "--steps", 30,
                          "--friction", "cycle", "--out", out, "--plot", plot)
    assert code == 0, err
    assert "60 equilibria, 60 converged" in text and "hysteresis" in text
    rows = read_rows(out)
    assert len(rows) == 60
    assert list(rows[0]) == cr_jax.sweep_columns(3, 8)
    assert [r["friction"] for r in rows] == ["loading"] * 30 + ["unloading"] * 30
    assert all(r["success"] == "true" for r in rows)
    # The rows are the library's continuation (same compiled block, same numbers).
    lib = cr_jax.hysteresis_loop(cr_jax.paper_robot(), 1, 10.0, 30)
    tip = np.array([[float(r[f"tip_{a}_m"]) for a in "xyz"] for r in rows])
    np.testing.assert_allclose(tip, np.asarray(lib.tip_position), rtol=1e-11, atol=1e-15)
    disk3 = np.array([[float(r[f"disk3_{a}_m"]) for a in "xyz"] for r in rows])
    np.testing.assert_allclose(disk3, np.asarray(lib.disk_positions)[:, 2], rtol=1e-11,
                               atol=1e-15)
    assert plot.stat().st_size > 10_000


def test_sweep_json_summary_and_held_tensions(capsys, tmp_path):
    out = tmp_path / "s.csv"
    code, text, err = run(capsys, "sweep", "--cable", 2, "--to", 6, "--steps", 10,
                          "--friction", "unloading", "--tensions", 1, 0, 0.5, "--out", out,
                          "--json")
    assert code == 0, err
    summary = json.loads(text)
    assert summary["equilibria"] == 10 and summary["success"] == 10
    rows = read_rows(out)
    assert {r["T1_N"] for r in rows} == {"1"} and {r["T3_N"] for r in rows} == {"0.5"}
    assert float(rows[-1]["T2_N"]) == 6.0 and {r["friction"] for r in rows} == {"unloading"}


def test_decreasing_sweep_is_the_unloading_branch(capsys, tmp_path):
    """Issue 13, defect 14: `--from 10 --to 0` was labelled loading without a word. Without
    --friction the direction picks the branch; an explicit bound against it warns."""
    out = tmp_path / "down.csv"
    code, text, err = run(capsys, "sweep", "--cable", 1, "--from", 10, "--to", 0, "--steps", 10,
                          "--out", out, "--json")
    assert code == 0 and err == "" and json.loads(text)["friction"] == "unloading"
    rows = read_rows(out)
    assert {r["friction"] for r in rows} == {"unloading"} and float(rows[0]["T1_N"]) == 10.0
    code, _, err = run(capsys, "sweep", "--cable", 1, "--from", 10, "--to", 0, "--steps", 10,
                       "--friction", "loading", "--out", out)
    assert code == 0 and {r["friction"] for r in read_rows(out)} == {"loading"}
    assert err.count("\n") == 1 and err.startswith(
        "cr-jax: warning: --friction loading on a decreasing sweep"
    )
    assert "is the unloading branch" in err


def test_sweep_reports_non_convergence_with_exit_3(capsys, tmp_path):
    out = tmp_path / "s.csv"
    code, _, err = run(capsys, "sweep", "--cable", 1, "--from", 480, "--to", 500, "--steps", 3,
                       "--out", out)
    assert code == 3
    assert "did not converge" in err
    assert any(r["success"] == "false" for r in read_rows(out))


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--cable", 4, "--to", 10], "--cable must be in 1..3"),
        (["--cable", 1, "--to", 10, "--steps", 1], "--steps must be >= 2"),
        (["--cable", 1, "--to", -1], "--to must be a finite tension"),
        (["--cable", 1, "--from", 5, "--to", 5, "--friction", "cycle"], "--to > --from"),
        (["--cable", 1, "--to", 10, "--tensions", 1, 2], "expected 3 tensions"),
        (["--cable", 1, "--to", 10, "--friction-iterations", 0], "--friction-iterations"),
        (["--cable", 1, "--to", 10, "--friction", "sticky"], "invalid choice"),
        (["--cable", 1, "--to", 10, "--robot", "nope.json"], "not found"),
        (["--cable", 1, "--to", 10, "--plot", "x.gif"], "should end in"),
    ],
)
def test_sweep_bad_input_exits_2_with_one_line(capsys, tmp_path, args, match):
    code, _, err = run(capsys, "sweep", *args, "--out", tmp_path / "s.csv")
    assert code == 2
    assert err.startswith("cr-jax: error:") and err.count("\n") == 1 and match in err


def test_sweep_missing_output_directory(capsys, tmp_path):
    code, _, err = run(capsys, "sweep", "--cable", 1, "--to", 1, "--out",
                       tmp_path / "no" / "s.csv")
    assert code == 2 and "does not exist" in err


@pytest.mark.parametrize("command, out_name", [
    (["sweep", "--cable", 1, "--to", 10, "--steps", 30], "s.csv"),
    (["fit", EXAMPLES / "example_measurements.csv"], "fit.json"),
])
def test_bad_plot_path_is_found_before_anything_is_written(capsys, tmp_path, command, out_name):
    """Issue 13, defect 10: sweep wrote its CSV (fit its JSON), then exited 2 on the plot."""
    out, plot = tmp_path / out_name, tmp_path / ("x" * 300 + ".png")
    code, text, err = run(capsys, *command, "--out", out, "--plot", plot)
    assert code == 2 and text == "" and "--plot: cannot write" in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", [
    ["sweep", "--cable", 1, "--to", 10, "--out", "{d}/a.png", "--plot", "{d}/a.png"],
    ["fit", EXAMPLES / "example_measurements.csv", "--out", "{d}/a.json", "--save-robot",
     "{d}/a.json"],
])
def test_two_outputs_naming_one_file_exit_2(capsys, tmp_path, command):
    code, _, err = run(capsys, *[str(a).format(d=tmp_path) for a in command])
    assert code == 2 and "name the same file" in err and list(tmp_path.iterdir()) == []


def test_fit_writes_json_plot_and_robot(capsys, tmp_path):
    out, plot, robot = tmp_path / "fit.json", tmp_path / "fit.png", tmp_path / "fitted.json"
    code, text, err = run(capsys, "fit", EXAMPLES / "example_measurements.csv", "--params",
                          "E,G,mu", "--noise-mm", 0.1, "--out", out, "--plot", plot,
                          "--save-robot", robot)
    assert code == 0, err
    assert err == ""  # the matched model raises no warning
    result = json.loads(out.read_text())
    truth = json.loads((EXAMPLES / "example_truth.json").read_text())["true_parameters"]
    for name, leaf in (("E", "youngs_modulus"), ("G", "shear_modulus"),
                       ("mu", "friction_coefficient")):
        lo, hi = result["parameters"][name]["ci95"]
        assert lo <= truth[leaf] <= hi
        assert name in text
    assert result["success"] and len(result["sample_rms_m"]) == 20
    assert result["num_steps"] >= 1 and "converged" not in result and "iterations" not in result
    fitted = cr_jax.load_robot(robot)
    np.testing.assert_allclose(float(fitted.friction_coefficient),
                               result["parameters"]["mu"]["value"], rtol=1e-12)
    assert plot.stat().st_size > 10_000


def test_fit_mismatch_warns(capsys, tmp_path):
    code, _, err = run(capsys, "fit", EXAMPLES / "mismatch_gravity.csv", "--params", "E,G,mu",
                       "--noise-mm", 0.1, "--out", tmp_path / "fit.json")
    assert code == 0
    assert "cr-jax: warning:" in err and "model mismatch" in err
    saved = json.loads((tmp_path / "fit.json").read_text())
    assert any("model mismatch" in w for w in saved["warnings"])


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ([EXAMPLES / "example_measurements.csv", "--params", "E,foo"], "unknown parameters"),
        ([EXAMPLES / "missing.csv"], "not found"),
        ([EXAMPLES / "example_truth.json"], "expected a .csv"),
        ([EXAMPLES / "example_measurements.csv", "--noise-mm", 0], "--noise-mm must be > 0"),
        ([EXAMPLES / "example_measurements.csv", "--max-steps", 0], "--max-steps"),
    ],
)
def test_fit_bad_input_exits_2(capsys, tmp_path, args, match):
    code, _, err = run(capsys, "fit", *args, "--out", tmp_path / "fit.json")
    assert code == 2 and err.count("\n") == 1 and match in err


def test_fit_data_in_mm_labelled_as_m_exits_2(capsys, tmp_path):
    text = (EXAMPLES / "example_measurements.csv").read_text().splitlines()
    rows = [ln for ln in text if not ln.startswith("#")]
    header, body = rows[0], rows[1:]
    scaled = []
    for line in body:
        cells = line.split(",")
        scaled.append(",".join(cells[:4] + [repr(1e3 * float(c)) for c in cells[4:]]))
    bad = tmp_path / "mm.csv"
    bad.write_text("\n".join([header] + scaled) + "\n")
    code, _, err = run(capsys, "fit", bad, "--out", tmp_path / "fit.json")
    assert code == 2 and "mm or cm" in err


def test_fit_with_an_implausible_rms_exits_3_unless_forced(capsys, tmp_path):
    """Issue 13, defect 12: metres in `_mm` columns fitted to 136 mm RMS with exit code 0."""
    lines = (EXAMPLES / "example_measurements.csv").read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if not ln.startswith("#"))
    lines[k] = lines[k].replace("_m,", "_mm,").removesuffix("_m") + "_mm"
    data = tmp_path / "metres_as_mm.csv"
    data.write_text("\n".join(lines) + "\n")
    code, _, err = run(capsys, "fit", data, "--params", "E,G,mu", "--out", tmp_path / "a.json")
    assert code == 3
    why = err.strip().splitlines()[-1]
    assert why.startswith("cr-jax: warning: the fit is not plausible: RMS residual ")
    assert "> 5 % of the 240 mm robot" in why and "--force" in why
    assert json.loads((tmp_path / "a.json").read_text())["rms_m"] > 0.1
    code, _, err = run(capsys, "fit", data, "--params", "E,G,mu", "--out", tmp_path / "b.json",
                       "--force")
    assert code == 0 and "not plausible" not in err and "implausible RMS" in err


# -- sweep --dynamics ------------------------------------------------------------------------------
# A 3-disk robot, 401 samples (0.05 s at 8 kHz) and chunks of 2: the compilation of
# tests/test_dynamics_batch.py's batch.
DYN_ARGS = ("--cable", 1, "--from", 0, "--to", 6, "--steps", 4, "--dynamics", 0.05,
            "--sample-rate", 8000, "--rtol", 1e-7, "--chunk-size", 2)


@pytest.fixture(scope="module")
def robot3_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("robot") / "robot3.json"
    cr_jax.save_robot(cr_jax.paper_robot(n_disks=3), path)
    return path


def test_sweep_dynamics_writes_csv_and_plot(capsys, tmp_path, robot3_file):

    out, plot = tmp_path / "dyn.csv", tmp_path / "dyn.png"
    code, text, err = run(capsys, "sweep", *DYN_ARGS, "--robot", robot3_file, "--out", out,
                          "--plot", plot, "--json")
    assert code == 0, err
    summary = json.loads(text)
    assert summary["mode"] == "dynamics" and summary["profiles"] == 4
    assert summary["successful"] == 4 and summary["friction"] == "sat"
    rows = read_rows(out)
    assert list(rows[0]) == cr_jax.dynamics_columns(3) and len(rows) == 4
    assert [float(r["T1_N"]) for r in rows] == [0.0, 2.0, 4.0, 6.0]
    assert {r["status"] for r in rows} == {"successful"}
    # The rows are the library's batch (same compilation, same numbers).
    robot = cr_jax.paper_robot(n_disks=3)
    lib = cr_jax.simulate(
        robot,
        cr_jax.tension_path(robot, 1, 0.0, 6.0, 4),
        0.05,
        sample_rate=8000,
        integrator=cr_jax.Integrator(rtol=1e-7),
        batching=cr_jax.Batching(chunk_size=2),
    )
    tip = np.array([[float(r[f"tip_{a}_m"]) for a in "xyz"] for r in rows])
    np.testing.assert_allclose(tip, np.asarray(lib.tip_position)[:, -1], rtol=1e-11,
                               atol=1e-15)
    peak = np.array([float(r["peak_tip_displacement_m"]) for r in rows])
    np.testing.assert_allclose(peak, lib.tip_displacement().max(axis=1), rtol=1e-11, atol=1e-15)
    assert [int(r["steps"]) for r in rows] == np.asarray(lib.num_steps).tolist()
    # Physics: no pull, no motion (the start is the equilibrium); more pull, more motion.
    assert peak[0] < 1e-9 and np.all(np.diff(peak) > 0)
    assert plot.stat().st_size > 10_000


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (("--dynamics", 0), "--dynamics must be a positive duration"),
        (("--dynamics", 0.1, "--friction", "cycle"), "static friction bound"),
        (("--dynamics", 0.1, "--rtol", 2), "--rtol"),
        (("--dynamics", 0.1, "--chunk-size", 0), "--chunk-size"),
        (("--dynamics", 1e4), "at most 1000000 output samples"),
    ],
)
def test_sweep_dynamics_bad_input_exits_2(capsys, tmp_path, extra, match):
    code, _, err = run(capsys, "sweep", "--cable", 1, "--to", 2, "--steps", 3, *extra, "--out",
                       tmp_path / "d.csv")
    assert code == 2 and err.count("\n") == 1 and match in err
