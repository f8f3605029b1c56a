"""`comparison.md` of the dynamics reproduction: the paper's timings, frequencies and errors
beside ours, with the reason for each difference, then the energies, modes and runs. Reads only
the summary dict (`dynamics_summary.json`)."""

from __future__ import annotations

from typing import Any

import numpy as np

Row = tuple[str, str, str, str]  # quantity, paper, cr_jax, why they differ / agree


def _worst(errors: list[float]) -> tuple[float, int]:
    """Largest disk error (%) and its disk (1-based)."""
    e = np.asarray(errors, dtype=float)
    return float(np.max(e)), int(np.argmax(e)) + 1


def _err(n: dict[str, Any], window: str, mode: str) -> str:
    """"E % (disk D)": the largest disk error of a cable step for an averaging window and the
    static reference of friction `mode`."""
    e, d = _worst(n[window][mode])
    return f"{e:.2f} % (disk {d})"


def _zero_actuation_rows(summary: dict[str, Any]) -> list[Row]:
    """Drop and spring-up times, FFT peaks, energy and mean shape of the zero-actuation run."""
    z, p = summary["zero_actuation"], summary["paper"]
    dur = summary["options"]["duration_s"]
    bins = ", ".join(f"{b['hz']:.4f}" for b in z["fft_bins_around_first_mode"]) + " Hz"
    mags = " / ".join(f"{1e3 * b['magnitude']:.2f}" for b in z["fft_bins_around_first_mode"])
    mags += " mm"
    e_zero, d_zero = _worst(z["mean_vs_static_error_percent"])
    return [
        ("Zero actuation: drop", f"{p['zero_drop_s']} s", f"{z['drop_s']:.4f} s (disk 1)",
         "Measured as the paper must have: at disk 1, the disk of its FFT, from the release to "
         "the first large minimum of x (swings of >= 5 % of the range; the higher modes ripple "
         f"on the first). At the tip the same rule gives {z['tip_timings_s']['drop_s']:.4f} s "
         f"and {z['tip_timings_s']['spring_up_s']:.4f} s: the outer disks lag "
         "(scripts/paper_timing_definitions.py tries every disk and rule)."),
        ("Zero actuation: spring up", f"{p['zero_spring_up_s']} s",
         f"{z['spring_up_s']:.4f} s (disk 1)",
         "As above, to the next large maximum. Drop + rise "
         f"{z['period_from_timings_s']:.4f} s (paper "
         f"{p['zero_drop_s'] + p['zero_spring_up_s']:.4f} s) is disk 1's first cycle, shorter "
         f"than the first mode's period {1 / z['first_mode_hz']:.4f} s: the higher modes shift "
         "the first extremes."),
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
    ]


def _cable_step_rows(summary: dict[str, Any]) -> list[Row]:
    """First motions and settling of the 5 N steps in cables 1 and 2, and cable 2's twist."""
    c1, c2, p = summary["cable1_step"], summary["cable2_step"], summary["paper"]
    dur = summary["options"]["duration_s"]
    settle = summary["options"]["settle_duration_s"]
    t1 = c1["timings"]
    mean_x, load_x = c1["tip_mean_second_half_mm"][0], c1["static_tips_mm"]["loading"][0]
    c1_side = "below" if mean_x < load_x else "above"
    return [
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
         f"{_err(c1, 'error_late_mean_percent', 'none')}, vs loading "
         f"{_err(c1, 'error_late_mean_percent', 'loading')}. After {dur:g} s it still swings "
         f"(mean {dur / 2:g}–{dur:g} s vs frictionless "
         f"{_err(c1, 'error_mean_second_half_percent', 'none')}, vs loading "
         f"{_err(c1, 'error_mean_second_half_percent', 'loading')}), with its mean tip "
         f"{c1_side} the loading bound: a 1-s \"steady state\" is probably what the paper's "
         "Fig. 14 shows; its claim contradicts its own friction law."),
        _stiction_row(summary),
        ("Cable 2 step: steady state (Fig. 19)",
         f"max error {p['cable2_steady_error_percent']} % at disk "
         f"{p['cable2_steady_error_disk']} vs static",
         f"mean {dur / 2:g}–{dur:g} s vs static none "
         f"{_err(c2, 'error_mean_second_half_percent', 'none')}, loading "
         f"{_err(c2, 'error_mean_second_half_percent', 'loading')}; mean "
         f"{c2['late_window_s'][0]:g}–{settle:g} s vs none "
         f"{_err(c2, 'error_late_mean_percent', 'none')}",
         "Same order as the paper (which does not say which static case or window it used). "
         "The swing across cable 2's bending plane changes its length only to second order and "
         "the slack cables carry no friction, so this case is damped more weakly than cable "
         f"1's and still swings at {settle:g} s (snapshot error vs frictionless "
         f"{_err(c2, 'error_final_percent', 'none')}); its mean converges to the frictionless "
         "equilibrium like cable 1's."),
        ("Cable 2 step: twist (Fig. 11)", "small beside the curvatures",
         f"largest twist {c2['max_twist_rad']:.4f} rad, largest γ {c2['max_gamma_per_m']:.2f} 1/m",
         "Agrees qualitatively (gravity acting out of the bending plane twists the arm)."),
    ]


def _stiction_row(summary: dict[str, Any]) -> Row:
    """Fig. 14 with the "stiction" law: where the step comes to rest in the friction band."""
    st, dur = summary["cable1_step_stiction"], summary["options"]["duration_s"]
    settle = summary["options"]["settle_duration_s"]
    s_final = np.asarray(st["friction_factor_final"])
    return (
        "Cable 1 step, stiction law (Fig. 14)", "at the loading bound (s = −1)",
        f"tip x: mean {dur / 2:g}–{dur:g} s {st['tip_mean_second_half_mm'][0]:.1f} mm, mean "
        f"{st['late_window_s'][0]:g}–{settle:g} s {st['tip_late_mean_mm'][0]:.1f} mm, at "
        f"{settle:g} s {st['tip_final_mm'][0]:.1f} mm: {100 * st['band_fraction_final']:.0f} % "
        f"of the way from the loading to the unloading bound (late mean "
        f"{100 * st['band_fraction_late_mean']:.0f} %); contacts' friction factors at the end "
        f"{s_final.min():.2f} to {s_final.max():.2f}",
        "With friction that holds at rest the robot can rest anywhere in the band, but a step "
        "still overshoots and rings (the damping is light), the contacts slide both ways, and "
        "the ring-down, not the loading, decides where the robot sticks. A slow ramp to 5 N "
        "does end at the loading bound and stays there (docs/model.md §6.5). So neither "
        "friction law makes a step settle at the loading bound: the paper's claim fits a "
        "quasi-static loading.")


def comparison_table(summary: dict[str, Any]) -> str:
    """Markdown: the paper's dynamic results beside ours, with the reason for each difference."""
    z = summary["zero_actuation"]
    c1, c2 = summary["cable1_step"], summary["cable2_step"]
    rows = _zero_actuation_rows(summary) + _cable_step_rows(summary)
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
