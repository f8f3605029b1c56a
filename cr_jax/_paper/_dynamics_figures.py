"""The figures of the paper's dynamics reproduction (Figs. 6-11, 13, 14, 19): coordinates over
time, time-lapses, the FFT and where the cable steps settle. Each writes one PNG and returns its
path."""

from __future__ import annotations

import numpy as np

from .._plots import draw_shape, draw_timelapse, new_figure, save_figure, setup_axes
from ._analysis import window_mean
from ._reference import N_FRAMES, PAPER_DYNAMICS, SUBSEGMENTS

_COORD = (("β", "1/m"), ("γ", "1/m"), ("ε", "rad"))


def coordinates_figure(path, res, duration, coords, title, dpi):
    """Coordinates `coords` (0 β, 1 γ, 2 ε) of the plotted subsegments over the first
    `duration` s."""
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
    """`N_FRAMES` sample indices from start to stop."""
    return np.unique(np.linspace(start, stop, N_FRAMES).round().astype(int))


def timelapse_figure(path, robot, res, phases, title, dpi):
    """One x-z time-lapse panel per phase (start index, stop index, name)."""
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


def fft_figure(path, freqs, mag, modes, bin_hz, dpi):
    """|FFT| of disk 1 beside the paper's peaks and the linearised in-plane modes."""
    fig, (ax,) = new_figure(1, width=7.5, height=4.5,
                            title="|FFT| of disk 1's x position, zero actuation (cf. Fig. 13)")
    sel = freqs <= 30.0
    ax.semilogy(freqs[sel], np.maximum(mag[sel], 1e-12), marker=".", linewidth=1.0,
                label=f"cr_jax, 2^15-point FFT at 30 kHz (bins {bin_hz:.4f} Hz)")
    for k, f in enumerate(PAPER_DYNAMICS["fft_peaks_hz"]):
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


def settle_figure(path, robot, res, statics, duration, views, title, dpi):
    """Where a step response settles: tip against time and the mean/final shapes beside the
    static equilibria of each friction mode."""
    ts = np.asarray(res.ts)
    pos = np.asarray(res.disk_positions)
    mean = window_mean(ts, pos, 0.5 * duration, duration)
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
