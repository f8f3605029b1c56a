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
- `fig19_cable2_steady_state.png` — the same for cable 2;
- `dynamics_summary.json` (every number below, with definitions) and `comparison.md`, the
  paper's reported timings, frequencies and errors beside ours, with the reason for each
  difference.

Definitions (the paper does not give them; ours are stated in the summary):

- disk position error (%) = 100 |p_i − p_i,ref| / |p_i,ref| per disk, its maximum over disks;
- "steady-state component" of a 1-s response = the mean disk positions over its second half
  (0.5–1 s); the actuated cases are also run longer (`settle_duration`, default 4 s) to show
  where they actually come to rest;
- zero actuation: "drop" = release to the first minimum of the tip's x (gravity is along −x0),
  "spring up" = that minimum to the next maximum;
- cable-1 step: "downward" = start to the deepest dip of any disk's x below its start before
  the tip's first maximum, "upward" = from there to that maximum.
"""

from __future__ import annotations

import json
import pathlib
import time
from typing import Any

import jax
import numpy as np

from .._dynamics import StepTension, simulate
from .._io import to_jsonable
from .._model import Robot, paper_robot
from .._plots import draw_shape, draw_timelapse, new_figure, save_figure, setup_axes
from .._statics import solve_statics
from .._workflows import modal_analysis
from ._statics import FRICTION_MODES

#: What the paper reports for its dynamics (Sections V-B..V-D, VI-A, VI-B).
PAPER = {
    "zero_drop_s": 0.1342,
    "zero_spring_up_s": 0.1036,
    "fft_peaks_hz": (3.6621, 4.5776),
    "zero_dynamic_vs_fea_percent": 0.5188,
    "zero_static_vs_fea_percent": 0.4848,
    "cable1_down_s_text": 0.02682,
    "cable1_up_s_text": 0.14292,
    "cable1_down_s_caption": 0.0659,
    "cable1_up_s_caption": 0.0988,
    "cable2_steady_error_percent": 2.0926,
    "cable2_steady_error_disk": 5,
}
STEP_TENSION = 5.0  # N, the paper's actuated case studies
FFT_RATE = 30_000.0  # Hz, the paper's uniform resampling rate
FFT_POINTS = 2**15
SUBSEGMENTS = (2, 4, 6, 8)  # the paper's plotted subsegments (1-based)
N_FRAMES = 7  # frames per time-lapse panel, as in Figs. 7 and 9


# -- analysis (plain numpy on a finished trajectory) -------------------------------------------
def disk_errors_percent(positions, reference) -> np.ndarray:
    """100 |p_i − p_i,ref| / |p_i,ref| per disk, (N,) for positions/reference (N, 3) m."""
    p, r = np.asarray(positions), np.asarray(reference)
    return 100.0 * np.linalg.norm(p - r, axis=-1) / np.linalg.norm(r, axis=-1)


def fft_magnitude(ts, signal, rate: float = FFT_RATE, n_fft: int = FFT_POINTS):
    """The paper's FFT: `signal` (T,) at times `ts` (s) resampled linearly at `rate` Hz over
    [ts[0], ts[-1]], zero-padded to `n_fft` points. Returns (frequencies (n_fft//2+1,) Hz,
    magnitude |X_k| / number of samples, the samples used)."""
    ts, signal = np.asarray(ts, float), np.asarray(signal, float)
    n = int(np.floor((ts[-1] - ts[0]) * rate + 1e-9)) + 1
    if n > n_fft:
        raise ValueError(f"{n} samples at {rate} Hz do not fit a {n_fft}-point FFT")
    uniform = ts[0] + np.arange(n) / rate
    x = np.interp(uniform, ts, signal)
    spectrum = np.abs(np.fft.rfft(x, n_fft)) / n
    return np.fft.rfftfreq(n_fft, 1.0 / rate), spectrum, n


def spectral_peaks(freqs, magnitude, f_min: float = 0.5, f_max: float = 50.0, count: int = 3):
    """The `count` largest local maxima of `magnitude` in (f_min, f_max) Hz, by height:
    list of (frequency Hz, magnitude)."""
    f, m = np.asarray(freqs), np.asarray(magnitude)
    inner = np.arange(1, len(m) - 1)
    is_peak = (m[inner] >= m[inner - 1]) & (m[inner] >= m[inner + 1])
    idx = inner[is_peak & (f[inner] > f_min) & (f[inner] < f_max)]
    idx = idx[np.argsort(m[idx])[::-1][:count]]
    return [(float(f[i]), float(m[i])) for i in idx]


def first_extremum(ts, x, kind: str, start: int = 0) -> int:
    """Index of the first local minimum (`kind="min"`) or maximum of x (T,) at or after `start`."""
    x = np.asarray(x)
    sign = 1.0 if kind == "max" else -1.0
    for k in range(max(start, 1), len(x) - 1):
        if sign * x[k] >= sign * x[k - 1] and sign * x[k] > sign * x[k + 1]:
            return k
    raise ValueError(f"no local {kind} after t = {float(np.asarray(ts)[start]):.4f} s")


def zero_actuation_timings(ts, tip_x) -> dict[str, float]:
    """Drop (release → first minimum of tip x) and spring-up (→ next maximum) times, s."""
    ts = np.asarray(ts)
    i_min = first_extremum(ts, tip_x, "min")
    i_max = first_extremum(ts, tip_x, "max", i_min)
    return {"drop_s": float(ts[i_min] - ts[0]), "spring_up_s": float(ts[i_max] - ts[i_min]),
            "drop_index": i_min, "spring_up_index": i_max}


def step_timings(ts, disk_x) -> dict[str, Any]:
    """Cable-step phases from disk x positions (T, N): "downward" ends at the deepest dip of any
    disk below its start before the tip's first maximum; "upward" runs from there to that
    maximum."""
    ts, x = np.asarray(ts), np.asarray(disk_x)
    dx = x - x[0]
    i_peak = first_extremum(ts, x[:, -1], "max")
    window = dx[: i_peak + 1]
    i_down, disk = np.unravel_index(int(np.argmin(window)), window.shape)
    depth = float(window[i_down, disk])
    if depth >= 0:  # no disk moves down first
        i_down, disk, depth = 0, -1, 0.0
    return {"down_s": float(ts[i_down] - ts[0]), "up_s": float(ts[i_peak] - ts[i_down]),
            "dip_mm": float(-1e3 * depth), "dip_disk": int(disk) + 1, "down_index": int(i_down),
            "up_index": int(i_peak), "first_tip_peak_s": float(ts[i_peak] - ts[0])}


def _window_mean(ts, positions, t0: float, t1: float) -> np.ndarray:
    ts = np.asarray(ts)
    sel = (ts >= t0 - 1e-12) & (ts <= t1 + 1e-12)
    return np.asarray(positions)[sel].mean(axis=0)


# -- the job -------------------------------------------------------------------------------------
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
    log = log or (lambda _msg: None)
    if not 0 < duration <= settle_duration:
        raise ValueError(f"need 0 < duration <= settle_duration, got {duration}, "
                         f"{settle_duration}")
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    robot = paper_robot() if robot is None else robot
    if robot.n_cables < 2:
        raise ValueError("the paper job needs a robot with at least 2 cables")
    n_cables, n_disks = robot.n_cables, robot.n_disks
    if max(SUBSEGMENTS) > n_disks:
        raise ValueError(f"the paper plots subsegments {SUBSEGMENTS}; robot has {n_disks}")
    timings: dict[str, float] = {}
    failures: list[str] = []
    runs: dict[str, Any] = {}

    def run(name, tensions, t_end, sample_rate, **options):
        t0 = time.perf_counter()
        res = simulate(robot, tensions, t_end, sample_rate=sample_rate, rtol=rtol, **options)
        res = jax.block_until_ready(res)
        dt = time.perf_counter() - t0
        timings[f"{name}_s"] = dt
        stats = res.stats
        runs[name] = {"duration_s": t_end, "wall_s": dt, "success": res.success,
                      "message": res.message, **stats}
        log(f"dynamics: {name}: {t_end:g} s simulated in {dt:.1f} s wall "
            f"({stats['num_steps']} steps, {res.message})")
        if not res.success:
            failures.append(f"{name}: {res.message} after {stats['num_steps']} steps")
        return res

    step = np.zeros(n_cables)

    def step_in(cable):
        values = step.copy()
        values[cable] = STEP_TENSION
        return StepTension(values)

    # 1. zero actuation at the paper's FFT resampling rate (dense output of the solver)
    zero = run("zero_actuation", np.zeros(n_cables), duration, FFT_RATE, initial="straight",
               damping=False)
    # 2./3. the 5 N steps (one compilation for both: same profile type and output grid)
    c1 = run("cable1_step", step_in(0), settle_duration, 1000.0, initial="equilibrium")
    c2 = run("cable2_step", step_in(1), settle_duration, 1000.0, initial="equilibrium")

    # static references and linearised modes
    t0 = time.perf_counter()
    statics = {
        "zero": solve_statics(robot, step, friction="none", throw=False),
        "cable1": {m: solve_statics(robot, step_in(0).values, friction=m, throw=False)
                   for m in FRICTION_MODES},
        "cable2": {m: solve_statics(robot, step_in(1).values, friction=m, throw=False)
                   for m in FRICTION_MODES},
    }
    modes_zero = modal_analysis(robot, step, q=statics["zero"])
    modes_c1 = modal_analysis(robot, step_in(0).values, q=statics["cable1"]["none"])
    timings["statics_and_modes_s"] = time.perf_counter() - t0

    # -- numbers --------------------------------------------------------------------------------
    ts0 = np.asarray(zero.ts)
    p0 = np.asarray(zero.disk_positions)
    zt = zero_actuation_timings(ts0, p0[:, -1, 0])
    freqs, mag, n_samples = fft_magnitude(ts0, p0[:, 0, 0])
    peaks = spectral_peaks(freqs, mag)
    bin_hz = FFT_RATE / FFT_POINTS
    f1 = float(modes_zero.of_kind("in-plane bending")[0])
    # The same samples zero-padded 32x further: the peak of the continuous spectrum of the
    # 1-s record (still biased by the short window, but not quantised to 0.92 Hz bins).
    fine_f, fine_m, _ = fft_magnitude(ts0, p0[:, 0, 0], n_fft=32 * FFT_POINTS)
    fine_peak = spectral_peaks(fine_f, fine_m, count=1)[0][0]
    bins = [int(np.floor(f1 / bin_hz)), int(np.ceil(f1 / bin_hz))]
    en0 = zero.energies
    drift = float(np.max(np.abs(np.asarray(en0.balance_error))))
    kinetic_max = float(np.max(np.asarray(en0.kinetic)))
    zero_mean = _window_mean(ts0, p0, 0.0, duration)
    zero_vs_static = disk_errors_percent(zero_mean, statics["zero"].disk_positions)

    def step_numbers(res, key):
        ts = np.asarray(res.ts)
        p = np.asarray(res.disk_positions)
        in_plot = ts <= duration + 1e-12
        refs = {m: np.asarray(s.disk_positions) for m, s in statics[key].items()}
        mean = _window_mean(ts, p, 0.5 * duration, duration)
        final = p[-1]
        late = _window_mean(ts, p, ts[-1] - 0.5 * duration, ts[-1])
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

    n1, n2 = step_numbers(c1, "cable1"), step_numbers(c2, "cable2")

    summary: dict[str, Any] = {
        "description": "cr_jax reproduction of Rone & Ben-Tzvi (2014) dynamics: zero actuation, "
                       "5 N steps in cables 1 and 2",
        "definitions": {
            "disk_error_percent": "100 |p_i - p_i,ref| / |p_i,ref| per disk (max over disks)",
            "steady_state": f"mean disk positions over {0.5 * duration:g}-{duration:g} s",
            "zero_drop": "release to the first minimum of tip x; spring up: to the next maximum",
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
        "paper": PAPER,
        "zero_actuation": {
            **{k: zt[k] for k in ("drop_s", "spring_up_s")},
            "period_from_timings_s": zt["drop_s"] + zt["spring_up_s"],
            "fft_peaks": peaks,
            "fft_bin_hz": bin_hz,
            "fft_bins_around_first_mode": [
                {"bin": b, "hz": float(freqs[b]), "magnitude": float(mag[b])} for b in bins],
            "fft_peak_zero_padded_hz": float(fine_peak),
            "first_mode_hz": f1,
            "first_modes": [{"hz": float(f), "kind": k} for f, k in
                            zip(np.asarray(modes_zero.frequencies)[:8], modes_zero.kinds[:8])],
            "energy_drift_J": drift,
            "kinetic_max_J": kinetic_max,
            "energy_drift_relative_to_kinetic_max": drift / max(kinetic_max, 1e-300),
            "mean_vs_static_error_percent": zero_vs_static,
        },
        "cable1_step": {**n1,
                        "first_in_plane_mode_hz": float(modes_c1.of_kind("in-plane bending")[0]),
                        "first_modes": [
            {"hz": float(f), "kind": k, "damping_ratio": float(z)} for f, k, z in
            zip(np.asarray(modes_c1.frequencies)[:6], modes_c1.kinds[:6],
                np.asarray(modes_c1.damping_ratios)[:6])]},
        "cable2_step": n2,
        "runs": runs,
        "failures": failures,
        "all_succeeded": not failures,
    }

    # -- figures --------------------------------------------------------------------------------
    t0 = time.perf_counter()
    files = [
        _fig_coordinates(out / "fig06_zero_beta.png", zero, duration, (0,),
                         "Zero actuation: β of subsegments 2, 4, 6, 8 (cf. Fig. 6)", dpi),
        _fig_timelapse(out / "fig07_zero_timelapse.png", robot, zero,
                       [(0, zt["drop_index"], "drop"),
                        (zt["drop_index"], zt["spring_up_index"], "return")],
                       "Zero actuation: first drop and return (cf. Fig. 7)", dpi),
        _fig_coordinates(out / "fig08_cable1_beta.png", c1, duration, (0,),
                         "5 N step in cable 1: β of subsegments 2, 4, 6, 8 (cf. Fig. 8)", dpi),
        _fig_timelapse(out / "fig09_cable1_timelapse.png", robot, c1,
                       [(0, n1["timings"]["down_index"], "downward"),
                        (n1["timings"]["down_index"], n1["timings"]["up_index"], "upward")],
                       "5 N step in cable 1: first motions (cf. Fig. 9)", dpi),
        _fig_coordinates(out / "fig10_cable2_beta_gamma.png", c2, duration, (0, 1),
                         "5 N step in cable 2: β and γ of subsegments 2, 4, 6, 8 (cf. Fig. 10)",
                         dpi),
        _fig_coordinates(out / "fig11_cable2_twist.png", c2, duration, (2,),
                         "5 N step in cable 2: twist ε of subsegments 2, 4, 6, 8 (cf. Fig. 11)",
                         dpi),
        _fig_fft(out / "fig13_fft_disk1.png", freqs, mag, modes_zero, bin_hz, dpi),
        _fig_settle(out / "fig14_cable1_steady_state.png", robot, c1, statics["cable1"],
                    duration, ("xz",), "5 N in cable 1: where it settles (cf. Fig. 14)", dpi),
        _fig_settle(out / "fig19_cable2_steady_state.png", robot, c2, statics["cable2"],
                    duration, ("xz", "yz"), "5 N in cable 2: where it settles (cf. Fig. 19)",
                    dpi),
    ]
    timings["figures_s"] = time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - t_start
    summary["timings_s"] = timings
    summary["files"] = sorted(p.name for p in files) + ["dynamics_summary.json",
                                                        "comparison.md"]
    summary = to_jsonable(summary)
    (out / "dynamics_summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    (out / "comparison.md").write_text(comparison_table(summary))
    return summary


# -- figures -------------------------------------------------------------------------------------
_COORD = (("β", "1/m"), ("γ", "1/m"), ("ε", "rad"))


def _fig_coordinates(path, res, duration, coords, title, dpi):

    ts = np.asarray(res.ts)
    sel = ts <= duration + 1e-12
    q = np.asarray(res.q)[sel]
    fig, axes = new_figure(len(coords), width=6.5, height=4.0, title=title)
    for ax, c in zip(axes, coords):
        for k in SUBSEGMENTS:
            ax.plot(ts[sel], q[:, k - 1, c], linewidth=1.0, label=f"subsegment {k}")
        name, unit = _COORD[c]
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    return save_figure(fig, path, dpi=dpi)


def _frames(start, stop):
    return np.unique(np.linspace(start, stop, N_FRAMES).round().astype(int))


def _fig_timelapse(path, robot, res, phases, title, dpi):

    ts = np.asarray(res.ts)
    pos, rot = np.asarray(res.disk_positions), np.asarray(res.disk_rotations)
    radius = 1.24 * float(np.max(np.asarray(robot.hole_radius)))
    fig, axes = new_figure(len(phases), width=5.5, height=5.0, title=title)
    for ax, (i0, i1, name) in zip(axes, phases):
        idx = _frames(i0, i1)
        draw_timelapse(ax, pos[idx], rot[idx], times=ts[idx], disks=True, disk_radius=radius)
        setup_axes(ax, "xz", title=f"{name}: {ts[i0]:.4f}–{ts[i1]:.4f} s "
                                   f"({ts[i1] - ts[i0]:.4f} s)")
    return save_figure(fig, path, dpi=dpi)


def _fig_fft(path, freqs, mag, modes, bin_hz, dpi):

    fig, (ax,) = new_figure(1, width=7.5, height=4.5,
                            title="|FFT| of disk 1's x position, zero actuation (cf. Fig. 13)")
    sel = freqs <= 30.0
    ax.semilogy(freqs[sel], np.maximum(mag[sel], 1e-12), marker=".", linewidth=1.0,
                label=f"cr_jax, 2^15-point FFT at 30 kHz (bins {bin_hz:.4f} Hz)")
    for k, f in enumerate(PAPER["fft_peaks_hz"]):
        ax.axvline(f, color="tab:red", linestyle=":",
                   label="paper's peaks 3.6621, 4.5776 Hz" if k == 0 else None)
    # The release is in the x0-z0 plane, so only in-plane modes are excited.
    shown = [float(f) for f in np.asarray(modes.of_kind("in-plane bending")) if f <= 30.0]
    for k, f in enumerate(shown):
        ax.axvline(f, color="tab:green", linestyle="--", linewidth=0.8,
                   label="linearised in-plane bending modes (cr_jax)" if k == 0 else None)
        ax.annotate(f" {f:.3f} Hz", (f, ax.get_ylim()[1]), fontsize="small", rotation=90,
                    va="top", ha="left")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|X| / n (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="lower left")
    return save_figure(fig, path, dpi=dpi)


def _fig_settle(path, robot, res, statics, duration, views, title, dpi):

    ts = np.asarray(res.ts)
    pos = np.asarray(res.disk_positions)
    mean = _window_mean(ts, pos, 0.5 * duration, duration)
    radius = 1.24 * float(np.max(np.asarray(robot.hole_radius)))
    fig, axes = new_figure(1 + len(views), width=5.5, height=4.5, title=title)
    colors = {"none": "tab:blue", "loading": "tab:orange", "unloading": "tab:green"}
    ax = axes[0]
    tip = 1e3 * pos[:, -1]
    comp = 1 if "yz" in views else 0
    ax.plot(ts, tip[:, 0], color="k", linewidth=0.8, label="tip x (dynamics)")
    if comp == 1:
        ax.plot(ts, tip[:, 1], color="0.5", linewidth=0.8, label="tip y (dynamics)")
    for m, s in statics.items():
        for c in {0, comp}:
            ax.axhline(1e3 * float(s.tip_position[c]), color=colors[m], linestyle="--",
                       linewidth=1.0, label=f"static, friction {m}" if c == 0 else None)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("tip position (mm)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="x-small")
    for ax, view in zip(axes[1:], views):
        for m, s in statics.items():
            draw_shape(ax, s.disk_positions, s.disk_rotations, view=view, disk_radius=radius,
                       color=colors[m], linestyle="--", linewidth=1.0, disks=False,
                       label=f"static, friction {m}")
        draw_shape(ax, mean, None, view=view, color="k", linewidth=1.2,
                   label=f"dynamics, mean {0.5 * duration:g}–{duration:g} s")
        draw_shape(ax, pos[-1], None, view=view, color="tab:red", linewidth=1.2, marker="x",
                   label=f"dynamics at {ts[-1]:g} s")
        setup_axes(ax, view, title=f"{view[0]}–{view[1]} view")
        ax.legend(fontsize="x-small")
    return save_figure(fig, path, dpi=dpi)


# -- the comparison table ------------------------------------------------------------------------
def _worst(errors: list[float]) -> tuple[float, int]:
    e = np.asarray(errors, dtype=float)
    return float(np.max(e)), int(np.argmax(e)) + 1


def comparison_table(summary: dict[str, Any]) -> str:
    """Markdown: the paper's dynamic results beside ours, with the reason for each difference."""
    z, c1, c2 = summary["zero_actuation"], summary["cable1_step"], summary["cable2_step"]
    p = summary["paper"]
    dur = summary["options"]["duration_s"]
    settle = summary["options"]["settle_duration_s"]
    bins = ", ".join(f"{b['hz']:.4f}" for b in z["fft_bins_around_first_mode"]) + " Hz"
    mags = " / ".join(f"{1e3 * b['magnitude']:.2f}" for b in z["fft_bins_around_first_mode"])
    mags += " mm"
    e_zero, d_zero = _worst(z["mean_vs_static_error_percent"])

    def err(n, window, mode):
        e, d = _worst(n[window][mode])
        return f"{e:.2f} % (disk {d})"

    t1 = c1["timings"]
    mean_x, load_x = c1["tip_mean_second_half_mm"][0], c1["static_tips_mm"]["loading"][0]
    c1_side = "below" if mean_x < load_x else "above"
    rows = [
        ("Zero actuation: drop", f"{p['zero_drop_s']} s", f"{z['drop_s']:.4f} s",
         "Half a period of the first bending mode "
         f"({0.5 / z['first_mode_hz']:.4f} s at {z['first_mode_hz']:.3f} Hz) plus the higher "
         "modes excited by the release; the paper's drop + rise = "
         f"{p['zero_drop_s'] + p['zero_spring_up_s']:.4f} s is one period at "
         f"{1 / (p['zero_drop_s'] + p['zero_spring_up_s']):.2f} Hz, ours "
         f"{z['period_from_timings_s']:.4f} s."),
        ("Zero actuation: spring up", f"{p['zero_spring_up_s']} s", f"{z['spring_up_s']:.4f} s",
         "As above; the paper's asymmetric halves suggest a different extremum definition or "
         "a stiffer model (its first mode would be ~4.2 Hz)."),
        ("Zero actuation: FFT peaks of disk 1", f"{p['fft_peaks_hz'][0]}, "
         f"{p['fft_peaks_hz'][1]} Hz", f"bins {bins}: magnitude {mags} (largest local maximum "
         f"{z['fft_peaks'][0][0]:.4f} Hz); 32x zero-padded peak "
         f"{z['fft_peak_zero_padded_hz']:.3f} Hz",
         f"Same FFT (bins of {z['fft_bin_hz']:.4f} Hz): the energy sits in bins 4 and 5, which "
         f"bracket the linearised first in-plane mode {z['first_mode_hz']:.3f} Hz (cr_jax modal "
         "analysis); the paper reports the same two bins. A 1-s record cannot resolve the mode "
         "finer; the modal frequency is the precise number."),
        ("Zero actuation: energy", "constant (no dissipation)",
         f"balance drift {z['energy_drift_J']:.1e} J over {dur:g} s "
         f"({z['energy_drift_relative_to_kinetic_max']:.1e} of the largest kinetic energy)",
         "Agrees: no damping, slack cables carry no friction; the drift is the integrator's."),
        ("Zero actuation: steady state vs static", f"{p['zero_dynamic_vs_fea_percent']} % / "
         f"{p['zero_static_vs_fea_percent']} % (dynamic / static vs FEA)",
         f"{e_zero:.3f} % (disk {d_zero}, mean over 0–{dur:g} s vs our static)",
         "We have no FEA; the paper's two errors against FEA differ by 0.034 %, i.e. its "
         "dynamic mean and static shape nearly coincide, as ours do (the mean over a "
         "non-integer number of periods of several modes is not exactly the equilibrium)."),
        ("Cable 1 step: downward motion", f"{p['cable1_down_s_text']} s (text) / "
         f"{p['cable1_down_s_caption']} s (Fig. 9 caption)",
         f"{t1['down_s']:.4f} s (disk {t1['dip_disk']} dips {t1['dip_mm']:.1f} mm)",
         "The paper contradicts itself. In ours the tip never dips: the middle disks do, as the "
         "cable's distributed moment first bends the proximal part while the distal part lags."),
        ("Cable 1 step: upward motion", f"{p['cable1_up_s_text']} s (text) / "
         f"{p['cable1_up_s_caption']} s (caption)",
         f"{t1['up_s']:.4f} s (first tip peak at {t1['first_tip_peak_s']:.4f} s)",
         "Text and caption sum to 0.1697 / 0.1647 s; our first peak at "
         f"{t1['first_tip_peak_s']:.3f} s is half a period of the loaded first mode "
         f"({c1['first_in_plane_mode_hz']:.2f} Hz at 5 N)."),
        ("Cable 1 step: steady state (Fig. 14)", "at the loading bound (s = −1)",
         f"tip x: mean {dur / 2:g}–{dur:g} s {c1['tip_mean_second_half_mm'][0]:.1f} mm, mean "
         f"{c1['late_window_s'][0]:g}–{settle:g} s {c1['tip_late_mean_mm'][0]:.1f} mm; static "
         f"none {c1['static_tips_mm']['none'][0]:.1f}, loading "
         f"{c1['static_tips_mm']['loading'][0]:.1f}, unloading "
         f"{c1['static_tips_mm']['unloading'][0]:.1f} mm",
         "Saturated-viscous friction vanishes at rest and damping cannot move an equilibrium, "
         "so the only rest state of the dynamics is the frictionless equilibrium, and the run "
         f"approaches it: mean over the last {dur / 2:g} s vs frictionless "
         f"{err(c1, 'error_late_mean_percent', 'none')}, vs loading "
         f"{err(c1, 'error_late_mean_percent', 'loading')}. After {dur:g} s it still swings "
         f"(mean {dur / 2:g}–{dur:g} s vs frictionless "
         f"{err(c1, 'error_mean_second_half_percent', 'none')}, vs loading "
         f"{err(c1, 'error_mean_second_half_percent', 'loading')}), with its mean tip "
         f"{c1_side} the loading bound: a 1-s \"steady state\" is probably what the paper's "
         "Fig. 14 shows; its claim contradicts its own friction law."),
        ("Cable 2 step: steady state (Fig. 19)",
         f"max error {p['cable2_steady_error_percent']} % at disk "
         f"{p['cable2_steady_error_disk']} vs static",
         f"mean {dur / 2:g}–{dur:g} s vs static none "
         f"{err(c2, 'error_mean_second_half_percent', 'none')}, loading "
         f"{err(c2, 'error_mean_second_half_percent', 'loading')}; mean "
         f"{c2['late_window_s'][0]:g}–{settle:g} s vs none "
         f"{err(c2, 'error_late_mean_percent', 'none')}",
         "Same order as the paper (which does not say which static case or window it used). "
         "The swing across cable 2's bending plane changes its length only to second order and "
         "the slack cables carry no friction, so this case is damped more weakly than cable "
         f"1's and still swings at {settle:g} s (snapshot error vs frictionless "
         f"{err(c2, 'error_final_percent', 'none')}); its mean converges to the frictionless "
         "equilibrium like cable 1's."),
        ("Cable 2 step: twist (Fig. 11)", "small beside the curvatures",
         f"largest twist {c2['max_twist_rad']:.4f} rad, largest γ {c2['max_gamma_per_m']:.2f} 1/m",
         "Agrees qualitatively (gravity acting out of the bending plane twists the arm)."),
    ]
    lines = ["# cr_jax — paper dynamics beside the paper", "",
             f"rtol {summary['options']['rtol']:g}; cable steps from the zero-tension "
             "equilibrium with friction and damping; definitions in dynamics_summary.json.", "",
             "| quantity | paper | cr_jax | why they differ / agree |", "|---|---|---|---|"]
    lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    lines += ["", "## Energy of the actuated runs (J, over the whole run)", "",
              "| case | cable work | friction loss | damping loss | balance error | "
              "kinetic at end |", "|---|---|---|---|---|---|"]
    for name, n in (("cable 1", c1), ("cable 2", c2)):
        lines.append(f"| {name} | {n['cable_work_J']:.4g} | {n['friction_loss_J']:.4g} | "
                     f"{n['damping_loss_J']:.4g} | {n['balance_error_J']:.2e} | "
                     f"{n['kinetic_final_J']:.2e} |")
    lines += ["", "## Linearised modes at the zero-tension equilibrium", "",
              "| mode | Hz | kind |", "|---|---|---|"]
    lines += [f"| {k + 1} | {m['hz']:.3f} | {m['kind']} |" for k, m in
              enumerate(z["first_modes"])]
    lines += ["", "## Runs", "", "| run | simulated s | wall s | steps | status |",
              "|---|---|---|---|---|"]
    for name, r in summary["runs"].items():
        lines.append(f"| {name} | {r['duration_s']:g} | {r['wall_s']:.1f} | {r['num_steps']} | "
                     f"{r['message']} |")
    lines += ["", f"Failures: {summary['failures'] or 'none'}"]
    return "\n".join(lines) + "\n"
