"""Reproduction of the paper's dynamic results (Rone & Ben-Tzvi 2014, Sections V-B..V-D, VI-A/B).

`reproduce_dynamics(out_dir)` simulates the paper's three case studies with `simulate` and writes:

- `fig06_zero_beta.png` — zero actuation, released from β = −0.001 1/m: β of subsegments 2, 4,
  6, 8 over 1 s (no friction: the cables are slack; no damping: the paper adds its numerical
  damping only for the actuated cases);
- `fig07_zero_timelapse.png` — the first drop and the first return, 7 frames each;
- `fig08_cable1_beta.png`, `fig09_cable1_timelapse.png` — 5 N step in cable 1 from the
  zero-tension equilibrium, friction and damping on;
- `fig10_cable2_beta_gamma.png`, `fig11_cable2_twist.png` — the same in cable 2 (out of plane);
- `fig13_fft_disk1.png` — |FFT| of disk 1's x displacement in the zero-actuation run, done the
  paper's way (1 s resampled uniformly at 30 kHz, a 2¹⁵-point FFT: bins of 0.9155 Hz), beside
  the linearised natural frequencies (`modal_analysis`);
- `fig14_cable1_steady_state.png` — where the cable-1 response settles, against the static
  equilibria without friction and at the two friction bounds (s = ∓1);
  `fig14_cable1_stiction.png` — the same with the "stiction" friction law (friction that holds
  at rest), beside the paper's law: which one reproduces the paper's claim;
- `fig19_cable2_steady_state.png` — the same for cable 2;
- `dynamics_summary.json` (every number below, with definitions) and `comparison.md`, the
  paper's reported timings, frequencies and errors beside ours, with the reason for each
  difference (`_comparison.py`).

Definitions (the paper does not give them; ours are stated in the summary):

- disk position error (%) = 100 |p_i − p_i,ref| / |p_i,ref| per disk, its maximum over disks;
- "steady-state component" of a 1-s response = the mean disk positions over its second half
  (0.5–1 s); the actuated cases are also run longer (`settle_duration`, default 4 s) to show
  where they actually come to rest;
- zero actuation: "drop" = release to the first minimum of disk 1's x (gravity is along −x0),
  "spring up" = that minimum to the next maximum, counting swings of >= 5 % of the range only
  (`large_extrema`): the definition that reproduces the paper's two numbers to 0.4 %
  (`scripts/paper_timing_definitions.py` tried every disk and extremum rule);
- cable-1 step: "downward" = start to the deepest dip of any disk's x below its start before
  the tip's first maximum, "upward" = from there to that maximum.

The signal analysis is in `_analysis.py`, the figures in `_dynamics_figures.py`.
"""

from __future__ import annotations

import json
import pathlib
import time
from typing import Any

import jax
import numpy as np

from .._dynamics import Integrator, SimulationResult, StepTension, simulate
from .._io import to_jsonable
from .._model import ModelOptions, Robot, paper_robot
from .._statics import solve_statics
from .._workflows import ModalResult, modal_analysis
from ._analysis import (
    FFT_POINTS,
    FFT_RATE,
    disk_errors_percent,
    fft_magnitude,
    spectral_peaks,
    step_timings,
    window_mean,
    zero_actuation_timings,
)
from ._comparison import comparison_table
from ._dynamics_figures import coordinates_figure, fft_figure, settle_figure, timelapse_figure
from ._reference import FRICTION_MODES, PAPER_DYNAMICS, STEP_TENSION, SUBSEGMENTS


class CaseRunner:
    """Runs the case studies with `simulate` and keeps their records: wall times (`timings`),
    solver statistics (`runs`) and the failed integrations (`failures`)."""

    def __init__(self, robot: Robot, rtol: float, log):
        self.robot, self.rtol, self.log = robot, rtol, log
        self.timings: dict[str, float] = {}
        self.runs: dict[str, Any] = {}
        self.failures: list[str] = []

    def __call__(self, name, tensions, t_end, sample_rate, initial,
                 model: ModelOptions | None = None) -> SimulationResult:
        """Simulate `t_end` s with output at `sample_rate` Hz from `initial` with the equations
        `model`, recording it under `name`."""
        t0 = time.perf_counter()
        res = simulate(self.robot, tensions, t_end, sample_rate=sample_rate, initial=initial,
                       model=model, integrator=Integrator(rtol=self.rtol), throw=False)
        res = jax.block_until_ready(res)
        dt = time.perf_counter() - t0
        self.timings[f"{name}_s"] = dt
        stats = res.stats
        self.runs[name] = {"duration_s": t_end, "wall_s": dt, "success": res.success,
                           "message": res.message, **stats}
        self.log(f"dynamics: {name}: {t_end:g} s simulated in {dt:.1f} s wall "
                 f"({stats['num_steps']} steps, {res.message})")
        if not res.success:
            self.failures.append(f"{name}: {res.message} after {stats['num_steps']} steps")
        return res


def step_tensions(robot: Robot, cable: int) -> np.ndarray:
    """The paper's 5 N in `cable` (0-based), the others slack, (C,) N."""
    values = np.zeros(robot.n_cables)
    values[cable] = STEP_TENSION
    return values


def _check_job(robot: Robot | None, duration: float, settle_duration: float) -> Robot:
    if not 0 < duration <= settle_duration:
        raise ValueError(f"need 0 < duration <= settle_duration, got {duration}, "
                         f"{settle_duration}")
    robot = paper_robot() if robot is None else robot
    if robot.n_cables < 2:
        raise ValueError("the paper job needs a robot with at least 2 cables")
    if max(SUBSEGMENTS) > robot.n_disks:
        raise ValueError(f"the paper plots subsegments {SUBSEGMENTS}; robot has {robot.n_disks}")
    return robot


def static_references(robot: Robot):
    """The static equilibria the responses are compared with (zero tension; 5 N in cable 1 and
    in cable 2 for each friction mode) and the linearised modes at zero tension and at cable 1's
    frictionless equilibrium. Returns (statics dict, zero-tension modes, cable-1 modes)."""
    zero = np.zeros(robot.n_cables)
    statics = {
        "zero": solve_statics(robot, zero, friction_bound="none", throw=False),
        "cable1": {m: solve_statics(robot, step_tensions(robot, 0), friction_bound=m, throw=False)
                   for m in FRICTION_MODES},
        "cable2": {m: solve_statics(robot, step_tensions(robot, 1), friction_bound=m, throw=False)
                   for m in FRICTION_MODES},
    }
    modes_zero = modal_analysis(robot, zero, q=statics["zero"])
    modes_c1 = modal_analysis(robot, step_tensions(robot, 0), q=statics["cable1"]["none"])
    return statics, modes_zero, modes_c1


def zero_actuation_numbers(zero: SimulationResult, static_zero, modes: ModalResult,
                           duration: float) -> tuple[dict[str, Any], dict[str, Any]]:
    """The numbers of the zero-actuation run: timings, the paper's FFT of disk 1's x against
    the first in-plane mode, energy drift, mean shape against the static one.

    **Returns:** (the summary's `zero_actuation` record, the spectrum and timings the figures
    need: `freqs`, `magnitude`, `timings`, `n_samples`)."""
    ts0 = np.asarray(zero.ts)
    p0 = np.asarray(zero.disk_positions)
    zt = zero_actuation_timings(ts0, p0[:, 0, 0])  # disk 1, as the paper (see its FFT)
    tip_timings = zero_actuation_timings(ts0, p0[:, -1, 0])
    freqs, mag, n_samples = fft_magnitude(ts0, p0[:, 0, 0])
    peaks = spectral_peaks(freqs, mag)
    bin_hz = FFT_RATE / FFT_POINTS
    f1 = float(modes.of_kind("in-plane bending")[0])
    # The same samples zero-padded 32x further: the peak of the continuous spectrum of the
    # 1-s record (still biased by the short window, but not quantised to 0.92 Hz bins).
    fine_f, fine_m, _ = fft_magnitude(ts0, p0[:, 0, 0], n_fft=32 * FFT_POINTS)
    fine_peak = spectral_peaks(fine_f, fine_m, count=1)[0][0]
    bins = [int(np.floor(f1 / bin_hz)), int(np.ceil(f1 / bin_hz))]
    en0 = zero.energies
    drift = float(np.max(np.abs(np.asarray(en0.balance_error))))
    kinetic_max = float(np.max(np.asarray(en0.kinetic)))
    zero_mean = window_mean(ts0, p0, 0.0, duration)
    record = {
        **{k: zt[k] for k in ("drop_s", "spring_up_s")},
        "tip_timings_s": {k: tip_timings[k] for k in ("drop_s", "spring_up_s")},
        "period_from_timings_s": zt["drop_s"] + zt["spring_up_s"],
        "fft_peaks": peaks,
        "fft_bin_hz": bin_hz,
        "fft_bins_around_first_mode": [
            {"bin": b, "hz": float(freqs[b]), "magnitude": float(mag[b])} for b in bins],
        "fft_peak_zero_padded_hz": float(fine_peak),
        "first_mode_hz": f1,
        "first_modes": [{"hz": float(f), "kind": k} for f, k in
                        zip(np.asarray(modes.frequencies)[:8], modes.kinds[:8])],
        "energy_drift_J": drift,
        "kinetic_max_J": kinetic_max,
        "energy_drift_relative_to_kinetic_max": drift / max(kinetic_max, 1e-300),
        "mean_vs_static_error_percent": disk_errors_percent(zero_mean,
                                                            static_zero.disk_positions),
    }
    return record, {"freqs": freqs, "magnitude": mag, "timings": zt, "n_samples": n_samples}


def step_numbers(res: SimulationResult, statics: dict, duration: float) -> dict[str, Any]:
    """The numbers of a cable-step run against the static equilibria `statics` (friction mode
    -> `StaticsSolution`): first motions, tips and disk errors at the end of the plotted
    `duration`, over its second half and over the last half-`duration` of the run, energies."""
    ts = np.asarray(res.ts)
    p = np.asarray(res.disk_positions)
    in_plot = ts <= duration + 1e-12
    refs = {m: np.asarray(s.disk_positions) for m, s in statics.items()}
    mean = window_mean(ts, p, 0.5 * duration, duration)
    final = p[-1]
    late = window_mean(ts, p, ts[-1] - 0.5 * duration, ts[-1])
    en = res.energies
    return {
        "timings": step_timings(ts[in_plot], p[in_plot, :, 0]),
        "tip_at_duration_mm": 1e3 * p[in_plot][-1, -1],
        "tip_mean_second_half_mm": 1e3 * mean[-1],
        "tip_final_mm": 1e3 * final[-1],
        "static_tips_mm": {m: 1e3 * r[-1] for m, r in refs.items()},
        "error_mean_second_half_percent": {
            m: disk_errors_percent(mean, r) for m, r in refs.items()},
        "error_final_percent": {m: disk_errors_percent(final, r) for m, r in refs.items()},
        "error_late_mean_percent": {m: disk_errors_percent(late, r) for m, r in refs.items()},
        "tip_late_mean_mm": 1e3 * late[-1],
        "late_window_s": [float(ts[-1] - 0.5 * duration), float(ts[-1])],
        "max_twist_rad": float(np.max(np.abs(np.asarray(res.q)[in_plot, :, 2]))),
        "max_gamma_per_m": float(np.max(np.abs(np.asarray(res.q)[in_plot, :, 1]))),
        "friction_loss_J": float(np.asarray(en.friction_loss)[-1]),
        "damping_loss_J": float(np.asarray(en.damping_loss)[-1]),
        "cable_work_J": float(np.asarray(en.cable_work)[-1]),
        "balance_error_J": float(np.max(np.abs(np.asarray(en.balance_error)))),
        "kinetic_final_J": float(np.asarray(en.kinetic)[-1]),
    }


def stiction_numbers(res: SimulationResult, statics: dict, duration: float) -> dict[str, Any]:
    """`step_numbers` of the cable-1 step with the "stiction" law, and where its tip lies in
    the friction band: 0 at the loading, 1 at the unloading bound (tip x), at the end and as
    the mean of the last half-`duration`; the final friction factors of every contact."""
    numbers = step_numbers(res, statics, duration)
    lo = numbers["static_tips_mm"]["loading"][0]
    hi = numbers["static_tips_mm"]["unloading"][0]
    s_final = np.asarray(res.friction_factor)[-1]
    return {**numbers,
            "band_fraction_final": (numbers["tip_final_mm"][0] - lo) / (hi - lo),
            "band_fraction_late_mean": (numbers["tip_late_mean_mm"][0] - lo) / (hi - lo),
            "friction_factor_final": s_final,
            "presliding_energy_final_J": float(np.asarray(res.energies.presliding)[-1])}


def _cable1_modes(modes: ModalResult) -> dict[str, Any]:
    """The loaded (5 N in cable 1) first in-plane mode and the first six modes."""
    return {"first_in_plane_mode_hz": float(modes.of_kind("in-plane bending")[0]),
            "first_modes": [
                {"hz": float(f), "kind": k, "damping_ratio": float(z)} for f, k, z in
                zip(np.asarray(modes.frequencies)[:6], modes.kinds[:6],
                    np.asarray(modes.damping_ratios)[:6])]}


def _header(duration, settle_duration, rtol, n_samples) -> dict[str, Any]:
    """The summary's description, definitions, options and the paper's values."""
    bin_hz = FFT_RATE / FFT_POINTS
    return {
        "description": "cr_jax reproduction of Rone & Ben-Tzvi (2014) dynamics: zero actuation, "
                       "5 N steps in cables 1 and 2",
        "definitions": {
            "disk_error_percent": "100 |p_i - p_i,ref| / |p_i,ref| per disk (max over disks)",
            "steady_state": f"mean disk positions over {0.5 * duration:g}-{duration:g} s",
            "zero_drop": "release to the first minimum of disk 1's x; spring up: to the next "
                         "maximum (swings >= 5 % of the range)",
            "cable_step_down": "start to the deepest dip of any disk's x below its start before "
                               "the first maximum of tip x; up: from there to that maximum",
            "fft": f"disk 1 x position resampled linearly at {FFT_RATE:g} Hz over "
                   f"{duration:g} s ({n_samples} samples), zero-padded {FFT_POINTS}-point FFT, "
                   f"|X_k|/n; bin width {bin_hz:.4f} Hz",
        },
        "options": {"rtol": rtol, "duration_s": duration, "settle_duration_s": settle_duration,
                    "step_tension_N": STEP_TENSION,
                    "zero_actuation": "initial β = -0.001 1/m, no damping, cables slack",
                    "cable_steps": "from the zero-tension equilibrium, friction 'sat', "
                                   "Kelvin-Voigt damping"},
        "paper": PAPER_DYNAMICS,
    }


def _figures(out, robot, runs, statics, modes_zero, spectrum, n1, duration, dpi):
    """Write Figs. 6-11, 13, 14 (both friction laws) and 19; returns their paths."""
    zero, c1, c2, c1s = runs
    zt, down = spectrum["timings"], n1["timings"]
    bin_hz = FFT_RATE / FFT_POINTS
    return [
        coordinates_figure(out / "fig06_zero_beta.png", zero, duration, (0,),
                           "Zero actuation: β of subsegments 2, 4, 6, 8 (cf. Fig. 6)", dpi),
        timelapse_figure(out / "fig07_zero_timelapse.png", robot, zero,
                         [(0, zt["drop_index"], "drop"),
                          (zt["drop_index"], zt["spring_up_index"], "return")],
                         "Zero actuation: first drop and return (cf. Fig. 7)", dpi),
        coordinates_figure(out / "fig08_cable1_beta.png", c1, duration, (0,),
                           "5 N step in cable 1: β of subsegments 2, 4, 6, 8 (cf. Fig. 8)", dpi),
        timelapse_figure(out / "fig09_cable1_timelapse.png", robot, c1,
                         [(0, down["down_index"], "downward"),
                          (down["down_index"], down["up_index"], "upward")],
                         "5 N step in cable 1: first motions (cf. Fig. 9)", dpi),
        coordinates_figure(out / "fig10_cable2_beta_gamma.png", c2, duration, (0, 1),
                           "5 N step in cable 2: β and γ of subsegments 2, 4, 6, 8 "
                           "(cf. Fig. 10)", dpi),
        coordinates_figure(out / "fig11_cable2_twist.png", c2, duration, (2,),
                           "5 N step in cable 2: twist ε of subsegments 2, 4, 6, 8 "
                           "(cf. Fig. 11)", dpi),
        fft_figure(out / "fig13_fft_disk1.png", spectrum["freqs"], spectrum["magnitude"],
                   modes_zero, bin_hz, dpi),
        settle_figure(out / "fig14_cable1_steady_state.png", robot, c1, statics["cable1"],
                      duration, ("xz",), "5 N in cable 1: where it settles (cf. Fig. 14)", dpi),
        settle_figure(out / "fig14_cable1_stiction.png", robot, c1s, statics["cable1"],
                      duration, ("xz",), "5 N in cable 1 with the stiction law: where it "
                      "settles (cf. Fig. 14)", dpi),
        settle_figure(out / "fig19_cable2_steady_state.png", robot, c2, statics["cable2"],
                      duration, ("xz", "yz"),
                      "5 N in cable 2: where it settles (cf. Fig. 19)", dpi),
    ]


def reproduce_dynamics(
    out_dir,
    *,
    robot: Robot | None = None,
    duration: float = 1.0,
    settle_duration: float = 4.0,
    rtol: float = 1e-6,
    dpi: int = 150,
    log=None,
) -> dict[str, Any]:
    """Reproduce the paper's dynamics into `out_dir` (created if needed).

    **Arguments:** `robot` (default `paper_robot()`); `duration` (s) of the plotted responses
    (the paper's 1 s); `settle_duration` (s, >= duration) of the cable-step runs, whose first
    `duration` seconds are plotted; `rtol` of the integrations; `dpi` of the PNGs; `log`: a
    callable receiving progress lines (e.g. `print`).

    **Returns:** the summary dict also written to `dynamics_summary.json`; its `failures` lists
    any integration that did not succeed (the job does not raise on them).
    """
    t_start = time.perf_counter()
    robot = _check_job(robot, duration, settle_duration)
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    run = CaseRunner(robot, rtol, log or (lambda _msg: None))
    # 1. zero actuation at the paper's FFT resampling rate (dense output of the solver)
    zero = run("zero_actuation", np.zeros(robot.n_cables), duration, FFT_RATE,
               initial="straight", model=ModelOptions(damping=False))
    # 2./3. the 5 N steps (one compilation for both: same profile type and output grid)
    c1 = run("cable1_step", StepTension(step_tensions(robot, 0)), settle_duration, 1000.0,
             initial="equilibrium")
    c2 = run("cable2_step", StepTension(step_tensions(robot, 1)), settle_duration, 1000.0,
             initial="equilibrium")
    # 4. Fig. 14 again with friction that holds at rest (the "stiction" law; Tsit5, which is
    # faster than ROS34PW2 for this lightly damped robot: README, bench_dynamics --frictions)
    c1s = run("cable1_step_stiction", StepTension(step_tensions(robot, 0)), settle_duration,
              1000.0, initial="equilibrium", model=ModelOptions(friction="stiction"))
    timings = run.timings
    t0 = time.perf_counter()
    statics, modes_zero, modes_c1 = static_references(robot)
    timings["statics_and_modes_s"] = time.perf_counter() - t0

    zero_record, spectrum = zero_actuation_numbers(zero, statics["zero"], modes_zero, duration)
    n1 = step_numbers(c1, statics["cable1"], duration)
    summary: dict[str, Any] = {
        **_header(duration, settle_duration, rtol, spectrum["n_samples"]),
        "zero_actuation": zero_record,
        "cable1_step": {**n1, **_cable1_modes(modes_c1)},
        "cable2_step": step_numbers(c2, statics["cable2"], duration),
        "cable1_step_stiction": stiction_numbers(c1s, statics["cable1"], duration),
        "runs": run.runs,
        "failures": run.failures,
        "all_succeeded": not run.failures,
    }
    t0 = time.perf_counter()
    files = _figures(out, robot, (zero, c1, c2, c1s), statics, modes_zero, spectrum, n1, duration,
                     dpi)
    timings["figures_s"] = time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - t_start
    summary["timings_s"] = timings
    summary["files"] = sorted(p.name for p in files) + ["dynamics_summary.json",
                                                        "comparison.md"]
    summary = to_jsonable(summary)
    (out / "dynamics_summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    (out / "comparison.md").write_text(comparison_table(summary))
    return summary
