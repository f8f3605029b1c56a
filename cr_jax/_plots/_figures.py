"""Figures of results: sweeps (with their hysteresis loops), batches of step responses, and
identification fits. Each function returns a matplotlib `Figure`; nothing here computes a
physical quantity."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .._dynamics import BatchSimulationResult
    from .._io import Measurements
    from .._model import Robot
    from .._workflows import FitResult, SweepResult

from .._workflows import tip_bend_angles
from ._drawing import new_figure


def sweep_figure(result: SweepResult, cable: int, title: str | None = None):
    """Tip x0, tip z0 (mm) and tip bend (deg) against the tension of `cable` (1-based), one line
    per run of a friction mode in path order: a loading-unloading cycle shows its hysteresis
    loop, closed at the turning tension by the jump between the bounds. A displacement sweep
    is drawn against the displacement of `cable` (mm) instead. Returns a `Figure`."""
    if result.displacements is None:
        t, axis = np.asarray(result.tensions)[:, cable - 1], f"tension of cable {cable} (N)"
    else:
        t = 1e3 * np.asarray(result.displacements)[:, cable - 1]
        axis = f"displacement of cable {cable} (mm)"
    tip = 1e3 * np.asarray(result.tip_position)
    values = [(tip[:, 0], "tip x0 (mm)"), (tip[:, 2], "tip z0 (mm)"),
              (tip_bend_angles(result), "tip bend in x0-z0 (deg)")]
    labels = result.friction_labels
    conv = np.asarray(result.success)
    colors = {"loading": "tab:blue", "unloading": "tab:red", "none": "tab:gray",
              "custom": "tab:green"}
    fig, axes = new_figure(3, width=4.6, height=4.0, title=title)
    for ax, (y, name) in zip(axes, values):
        start = 0
        seen = set()
        for k in range(1, len(t) + 1):
            if k == len(t) or labels[k] != labels[start]:
                mode = labels[start]
                # Each later run starts at the previous point: the jump between bounds is drawn.
                seg = slice(max(start - 1, 0), k)
                ax.plot(t[seg], y[seg], "-o", ms=2.5, color=colors[mode],
                        label=None if mode in seen else mode)
                seen.add(mode)
                start = k
        if not conv.all():
            ax.plot(t[~conv], y[~conv], "kx", ms=7, label="not converged")
        ax.set_xlabel(axis)
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    return fig


def dynamics_sweep_figure(result: BatchSimulationResult, tensions, cable: int, title=None):
    """Final tip x0, z0 (mm) and peak tip displacement (mm) of a batch of step responses against
    the tension of `cable` (1-based); failed integrations marked x. Returns a `Figure`."""
    t = np.asarray(tensions)[:, cable - 1]
    tip = 1e3 * np.asarray(result.tip_position)[:, -1]  # (B, 3) at the last output time
    peak = 1e3 * np.nanmax(np.where(np.isfinite(result.tip_displacement()),
                                    result.tip_displacement(), np.nan), axis=1)
    ok = result.success
    duration = float(np.asarray(result.ts)[0, -1] - np.asarray(result.ts)[0, 0])
    values = [(tip[:, 0], f"tip x0 at t = {duration:g} s (mm)"),
              (tip[:, 2], f"tip z0 at t = {duration:g} s (mm)"),
              (peak, "peak tip displacement (mm)")]
    fig, axes = new_figure(3, width=4.6, height=4.0, title=title)
    for ax, (y, name) in zip(axes, values):
        ax.plot(t[ok], y[ok], "-o", ms=2.5, color="tab:blue", label="step response")
        if not ok.all():
            ax.plot(t[~ok], np.nan_to_num(y[~ok]), "kx", ms=7, label="integration failed")
        ax.set_xlabel(f"step tension of cable {cable} (N)")
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    return fig


def fit_figure(result: FitResult, data: Measurements, robot: Robot | None = None,
               max_samples: int = 12, title: str | None = None):
    """Measured (markers) and fitted (lines) shapes, side (x-z) and top (y-z) views, plus the
    per-sample RMS error. Returns a `Figure`."""
    fig, axes = new_figure(3, width=4.6, height=4.2, title=title)
    pred = 1e3 * np.asarray(result.predicted)
    meas = 1e3 * np.asarray(data.positions)
    order = np.argsort(np.asarray(data.disks))
    shown = np.linspace(0, data.n_samples - 1, min(max_samples, data.n_samples)).astype(int)
    import matplotlib

    cmap = matplotlib.colormaps["viridis"]
    for ax, (h, v, name) in zip(axes[:2], ((2, 0, "x"), (2, 1, "y"))):
        for idx, k in enumerate(shown):
            color = cmap(idx / max(len(shown) - 1, 1))
            off = 1e3 * np.asarray(result.offset)
            line_p = np.concatenate([off[None], pred[k, order]])
            ax.plot(line_p[:, h], line_p[:, v], "-", color=color, lw=1.2,
                    label="fitted" if idx == 0 else None)
            ax.plot(meas[k, order, h], meas[k, order, v], "o", mfc="none", color=color, ms=4,
                    label="measured" if idx == 0 else None)
        ax.set_xlabel("z0 (mm)")
        ax.set_ylabel(f"{name}0 (mm)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    axes[2].bar(np.arange(data.n_samples), 1e3 * np.asarray(result.sample_rms),
                color=["tab:blue" if s < 0 else "tab:red" if s > 0 else "tab:gray"
                       for s in data.friction])
    axes[2].axhline(1e3 * result.sigma * math.sqrt(3), color="k", lw=0.8, ls="--",
                    label="sqrt(3) sigma (noise level)")
    axes[2].set_xlabel("sample (blue loading, red unloading, grey none)")
    axes[2].set_ylabel("RMS disk position error (mm)")
    axes[2].legend(fontsize="small")
    axes[2].grid(True, alpha=0.3)
    return fig
