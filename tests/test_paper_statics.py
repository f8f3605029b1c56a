"""The paper statics reproduction (`cr-jax paper`): files, Table II, shapes; plot helpers."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math

import numpy as np
import pytest

from cr_jax import PAPER_TABLE2
from cr_jax import plotting as _plotting
from cr_jax.cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FIGURES = ("fig17_cable1_shapes.png", "cable2_5N.png", "gravity_only.png")


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    """One full run of `cr-jax paper` (it reuses the solvers compiled by the CLI tests)."""
    out = tmp_path_factory.mktemp("paper")
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(["paper", "--out", str(out), "--parts", "statics", "--dpi", "60"])
    summary = json.loads((out / "summary.json").read_text())
    return {"code": code, "out": out, "stdout": stdout.getvalue(), "stderr": stderr.getvalue(),
            "summary": summary}


def test_job_writes_every_file_and_converges(paper_run):
    assert paper_run["code"] == 0, paper_run["stderr"]
    out, summary = paper_run["out"], paper_run["summary"]
    for name in ("table2.csv", "table2.md", "summary.json", "report.md", *FIGURES):
        assert (out / name).is_file(), name
    for name in FIGURES:
        data = (out / name).read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 5_000, name
    assert summary["all_success"] is True and summary["failures"] == []
    assert all(c["success"] and c["residual"] < 1e-8 for c in summary["cases"])
    # 1 gravity + 12 cable-1 + 3 cable-2 exact-friction solves, 8 with 3-iteration friction
    assert len(summary["cases"]) == 24
    assert summary["timings_s"]["total_s"] > 0
    assert "Table II" in paper_run["stdout"]


def test_table2_in_shape(paper_run):
    with open(paper_run["out"] / "table2.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["iteration"]) for r in rows] == list(range(1, 10))
    ours = np.array([float(r["error_percent"]) for r in rows])
    paper = np.array([float(r["paper_error_percent"]) for r in rows])
    np.testing.assert_allclose(paper, PAPER_TABLE2)
    assert ours[0] == pytest.approx(33.47, rel=0.05)  # constant-tension guess
    assert ours[2] < 1.0  # the paper's reason for 3 iterations
    assert np.all(np.diff(ours) < 0)
    # Geometric convergence, entry by entry within 15 % of the paper's (it is a different solver
    # and tolerance, but the same model and definition).
    np.testing.assert_allclose(ours, paper, rtol=0.15)
    assert all(int(r["max_subsegment"]) == 8 for r in rows)  # as in the paper
    md = (paper_run["out"] / "table2.md").read_text()
    assert "33.47" in md and "| 9 |" in md


def test_table2_first_iteration_is_the_capstan_law(paper_run):
    """Iteration 1 keeps 10 N; the limit is 10 N e^{-μΣη}, so the error is e^{μΣη} - 1."""
    t2 = paper_run["summary"]["table2"]
    eta = np.radians(np.array(t2["contact_angles_deg_cable1"]))
    mu = paper_run["summary"]["robot"]["friction_coefficient"]
    expected = 100.0 * math.expm1(mu * eta.sum())
    assert t2["rows"][0]["error_percent"] == pytest.approx(expected, rel=1e-9)
    tensions = np.array(t2["exact_tensions_cable1"])
    np.testing.assert_allclose(tensions, 10.0 * np.exp(-mu * np.concatenate([[0], np.cumsum(eta)])),
                               rtol=1e-12)
    # Same table at the equilibrium solved with the paper's 3-iteration friction: nearly equal.
    at3 = t2["at_3_iteration_equilibrium"]["error_percent"]
    np.testing.assert_allclose(at3, [r["error_percent"] for r in t2["rows"]], rtol=0.02)


def test_shapes_physics(paper_run):
    s = paper_run["summary"]
    assert all(s["checks"].values()), s["checks"]
    tips = {m: np.array(v) for m, v in s["fig17"]["tip_positions"].items()}
    assert all(t.shape == (4, 3) for t in tips.values())
    bend = {m: np.array(v) for m, v in s["fig17"]["tip_bend_deg"].items()}
    # Cable 1 bends the robot toward +x0, more with more tension; friction brackets the shape.
    assert np.all(tips["loading"][:, 0] > 0) and np.all(np.abs(tips["none"][:, 1]) < 1e-12)
    assert np.all(np.diff(bend["none"]) > 0)
    assert np.all(bend["loading"] < bend["none"]) and np.all(bend["none"] < bend["unloading"])
    # Cable 2 (hole at 120 deg) pulls toward -x0 and +y0: out of the gravity plane.
    c2 = np.array(s["cable2_5N"]["loading"]["tip_position"])
    g = np.array(s["gravity_only"]["tip_position"])
    assert c2[1] > 0.05 and c2[0] < g[0] < 0
    # The paper's 3-iteration friction moves the tips by far less than a millimetre.
    diffs = s["three_iteration_friction"]["tip_difference_to_exact_mm"]
    assert len(diffs) == 8 and max(diffs.values()) < 1.0 and min(diffs.values()) > 0.0


def test_disk_segments_follow_the_rotations():
    c, s_ = math.cos(0.3), math.sin(0.3)
    ry = np.array([[c, 0, s_], [0, 1, 0], [-s_, 0, c]])  # tilt about y0 by 0.3 rad
    seg = _plotting.disk_segments(np.zeros((2, 3)), np.stack([np.eye(3), ry]), 0.01, "xz")
    # view "xz": horizontal z0, vertical x0; an untilted disk stands vertical, 20 mm long
    np.testing.assert_allclose(seg[0], [[0.0, -0.01], [0.0, 0.01]], atol=1e-15)
    d = seg[1, 1] - seg[1, 0]
    assert np.linalg.norm(d) == pytest.approx(0.02)
    assert math.atan2(-d[0], d[1]) == pytest.approx(0.3)  # perpendicular to the tilted axis
    with pytest.raises(ValueError, match="view"):
        _plotting.disk_segments(np.zeros((1, 3)), np.eye(3)[None], 0.01, "zz")


def test_timelapse_and_shape_figure(tmp_path):
    n, frames = 5, 4
    t = np.linspace(0.0, 1.0, frames)
    z = 0.03 * np.arange(1, n + 1)
    pos = np.stack([np.stack([-k * 1e-3 * z**2 / 0.03, 0 * z, z], -1) for k in range(frames)])
    rot = np.broadcast_to(np.eye(3), (frames, n, 3, 3))
    fig, (ax,) = _plotting.new_figure(1)
    lines = _plotting.draw_timelapse(ax, pos, rot, times=t, disks=True)
    assert len(lines) == frames and lines[0].get_color() != lines[-1].get_color()
    np.testing.assert_allclose(lines[-1].get_xdata()[1:], 1e3 * z)  # mm, base prepended
    path = _plotting.save_figure(fig, tmp_path / "lapse.png", dpi=40)
    assert path.read_bytes()[:8] == PNG_MAGIC
    fig = _plotting.shape_figure([{"positions": pos[-1], "rotations": rot[-1], "label": "a"}],
                                 views=("xz", "yz", "xy"))
    assert len(fig.axes) == 3
