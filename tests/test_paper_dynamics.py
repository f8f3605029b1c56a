"""The paper dynamics reproduction (`cr-jax paper --parts dynamics`): physics consistency of the
numbers it reports (FFT against the modal analysis, symmetry, energy), files, and the analysis
helpers on signals with known answers."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest

from cr_jax import paper
from cr_jax.cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FIGURES = ("fig06_zero_beta.png", "fig07_zero_timelapse.png", "fig08_cable1_beta.png",
           "fig09_cable1_timelapse.png", "fig10_cable2_beta_gamma.png", "fig11_cable2_twist.png",
           "fig13_fft_disk1.png", "fig14_cable1_steady_state.png", "fig14_cable1_stiction.png",
           "fig19_cable2_steady_state.png")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One `cr-jax paper --parts dynamics` with 1-s cable steps (the full job runs 4 s)."""
    out = tmp_path_factory.mktemp("paper_dynamics")
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(["paper", "--out", str(out), "--parts", "dynamics", "--settle", "1",
                     "--dpi", "50"])
    summary = json.loads((out / "dynamics_summary.json").read_text())
    return {"code": code, "out": out, "stdout": stdout.getvalue(), "stderr": stderr.getvalue(),
            "summary": summary}


def test_job_writes_every_file_and_succeeds(run):
    assert run["code"] == 0, run["stderr"]
    s = run["summary"]
    assert s["all_succeeded"] is True and s["failures"] == []
    for name in FIGURES:
        data = (run["out"] / name).read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 5_000, name
    table = (run["out"] / "comparison.md").read_text()
    for key in ("drop", "spring up", "FFT", "Fig. 14", "Fig. 19", "Fig. 11"):
        assert key in table, key
    assert "nan" not in table.lower()
    # The comparison table: a row per paper result, four cells each (no stray '|' in a cell).
    lines = table.splitlines()
    start = lines.index("| quantity | paper | cr_jax | why they differ / agree |")
    block = lines[start: lines.index("", start)]
    assert len(block) >= 12 and all(ln.count("|") == 5 for ln in block)
    assert "zero actuation: drop" in run["stdout"]


def test_fft_brackets_the_linearised_first_mode(run):
    """The paper's FFT (2^15 points at 30 kHz) puts disk 1's peak in the two bins around the
    first in-plane bending mode of the modal analysis, as the paper's 3.66/4.58 Hz do."""
    z = run["summary"]["zero_actuation"]
    bin_hz = z["fft_bin_hz"]
    assert bin_hz == pytest.approx(30_000 / 2**15)
    f1 = z["first_mode_hz"]
    lo, hi = (b["hz"] for b in z["fft_bins_around_first_mode"])
    assert lo < f1 < hi and hi - lo == pytest.approx(bin_hz)
    assert z["fft_peaks"][0][0] in (pytest.approx(lo), pytest.approx(hi))
    # The finer (zero-padded) peak lies between the bins too.
    assert lo < z["fft_peak_zero_padded_hz"] < hi


def test_zero_actuation_timings_and_energy(run):
    z = run["summary"]["zero_actuation"]
    period = 1.0 / z["first_mode_hz"]
    # Measured at disk 1 (large swings only), the paper's 0.1342 s and 0.1036 s (0.4 % off);
    # their sum is disk 1's first cycle, a little shorter than the first mode's period.
    assert z["drop_s"] == pytest.approx(0.1342, rel=0.01)
    assert z["spring_up_s"] == pytest.approx(0.1036, rel=0.01)
    assert 0.9 * period < z["period_from_timings_s"] < period
    # Undamped, slack cables: the energy balance holds to the integrator's tolerance.
    assert z["energy_drift_relative_to_kinetic_max"] < 1e-6
    assert z["kinetic_max_J"] > 1e-5
    # Its mean shape lies near the static equilibrium (it oscillates about it).
    assert max(z["mean_vs_static_error_percent"]) < 2.0


def test_cable_steps_symmetry_and_energy(run):
    c1, c2 = run["summary"]["cable1_step"], run["summary"]["cable2_step"]
    # Cable 1 acts in the plane of gravity: no out-of-plane motion, no twist.
    assert c1["max_gamma_per_m"] < 1e-9 and c1["max_twist_rad"] < 1e-9
    assert abs(c1["tip_at_duration_mm"][1]) < 1e-6
    # Cable 2 bends out of plane (towards +y) and twists a little.
    assert c2["tip_mean_second_half_mm"][1] > 10.0
    assert 1e-4 < c2["max_twist_rad"] < 0.2
    for n in (c1, c2):
        assert n["friction_loss_J"] > 0 and n["damping_loss_J"] > 0
        assert n["cable_work_J"] > n["friction_loss_J"] + n["damping_loss_J"]
        assert n["balance_error_J"] < 1e-6 * n["cable_work_J"]
        # The static friction band is ordered along the bending direction.
        tips = n["static_tips_mm"]
        axis = 0 if n is c1 else 1
        assert tips["loading"][axis] < tips["none"][axis] < tips["unloading"][axis]
    # The first motion of cable 1: a disk dips below its start while the robot curls up.
    t = c1["timings"]
    assert t["dip_mm"] > 0 and 0 < t["down_s"] < t["first_tip_peak_s"] < 0.5
    # Fig. 14 with the stiction law: the same first motion (the contacts slide at the bound
    # while the robot curls up), friction factors in the band, the books closed with the
    # presliding energy.
    st = run["summary"]["cable1_step_stiction"]
    assert abs(st["timings"]["first_tip_peak_s"] - t["first_tip_peak_s"]) < 0.02
    assert np.all(np.abs(np.asarray(st["friction_factor_final"])) <= 1.0)
    assert st["friction_loss_J"] > 0 and st["presliding_energy_final_J"] > 0
    assert st["balance_error_J"] < 1e-4 * st["cable_work_J"]


# -- helpers on signals with known answers -------------------------------------------------------
def test_fft_of_a_sinusoid_peaks_in_its_bin():
    ts = np.linspace(0.0, 1.0, 1001)
    f = 7.0  # whole cycles over 1 s: the mean is exactly 0.5
    freqs, mag, n = paper.fft_magnitude(ts, 0.5 + np.sin(2 * np.pi * f * ts))
    assert n == 30_001 and freqs[1] == pytest.approx(30_000 / 2**15)
    peak = paper.spectral_peaks(freqs, mag, count=1)[0][0]
    assert abs(peak - f) < freqs[1]
    assert mag[0] == pytest.approx(0.5, rel=0.02)  # the mean
    with pytest.raises(ValueError, match="do not fit"):
        paper.fft_magnitude(np.linspace(0.0, 2.0, 11), np.zeros(11))


def test_timings_and_errors_on_known_signals():
    ts = np.linspace(0.0, 1.0, 10_001)
    x = -np.sin(2 * np.pi * 2.0 * ts)  # first minimum at 0.125 s, next maximum at 0.375 s
    t = paper.zero_actuation_timings(ts, x)
    assert t["drop_s"] == pytest.approx(0.125, abs=2e-4)
    assert t["spring_up_s"] == pytest.approx(0.25, abs=2e-4)
    ref = np.array([[0.0, 0.0, 1.0], [0.0, 3.0, 4.0]])
    err = paper.disk_errors_percent(ref + np.array([[0.0, 0.01, 0.0], [0.05, 0.0, 0.0]]), ref)
    np.testing.assert_allclose(err, [1.0, 1.0])
    with pytest.raises(ValueError, match="no local max"):
        paper.first_extremum(ts, ts, "max")
    # Ripples below 5 % of the range are not extrema of the motion.
    rippled = x + 0.02 * np.sin(2 * np.pi * 40.0 * ts)
    t = paper.zero_actuation_timings(ts, rippled)
    first = ts < 0.25  # the deepest point of the first swing, then the highest of the next
    i_min = int(np.argmin(np.where(first, rippled, np.inf)))
    i_max = int(np.argmax(np.where((ts > 0.25) & (ts < 0.5), rippled, -np.inf)))
    assert t["drop_index"] == i_min and t["spring_up_index"] == i_max
    with pytest.raises(ValueError, match="does not drop"):
        paper.zero_actuation_timings(ts, ts)
