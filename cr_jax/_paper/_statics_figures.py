"""The figures of the paper's statics reproduction: Fig. 17 (cable 1 with its friction band),
cable 2 at 5 N out of plane, and the gravity-only shape. Each writes one PNG into `out` and
returns its path."""

from __future__ import annotations

import numpy as np

from .._plots import (
    draw_cables,
    draw_shape,
    fill_between_shapes,
    new_figure,
    save_figure,
    setup_axes,
)
from ._reference import FRICTION_MODES


def fig17_figure(out, robot, shapes, gravity, disk_radius, dpi):
    """`fig17_cable1_shapes.png`: cable 1 at each tension (`shapes`: tension -> friction mode ->
    solution) with the loading-unloading band shaded, beside the gravity-only shape."""
    from matplotlib.lines import Line2D

    fig, (ax,) = new_figure(1, width=8.0, height=6.0,
                            title="Cable 1 static equilibria with friction (cf. Fig. 17)")
    palette = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"]
    styles = {"none": "-", "loading": "--", "unloading": ":"}
    draw_shape(ax, gravity.disk_positions, gravity.disk_rotations, disk_radius=disk_radius,
               color="0.5", linewidth=1.0, label="0 N (gravity only)")
    for k, (tension, by_mode) in enumerate(shapes.items()):
        color = palette[k % len(palette)]
        fill_between_shapes(ax, by_mode["loading"].disk_positions,
                            by_mode["unloading"].disk_positions, color=color, alpha=0.18)
        for mode, sol in by_mode.items():
            draw_shape(ax, sol.disk_positions, sol.disk_rotations, disk_radius=disk_radius,
                       color=color, linestyle=styles[mode], linewidth=1.2,
                       disks=(mode == "none"), marker="o" if mode == "none" else None,
                       label=f"{tension:g} N" if mode == "none" else None)
    setup_axes(ax, "xz")
    handles, _ = ax.get_legend_handles_labels()
    handles += [Line2D([], [], color="k", linestyle=styles[m], label=f"friction: {m}")
                for m in FRICTION_MODES]
    handles.append(Line2D([], [], color="k", alpha=0.3, linewidth=8,
                          label="band: loading ↔ unloading"))
    ax.legend(handles=handles, fontsize="small", loc="best")
    return save_figure(fig, out / "fig17_cable1_shapes.png", dpi=dpi)


def cable2_figure(out, robot, by_mode, gravity, disk_radius, dpi):
    """`cable2_5N.png`: cable 2 at 5 N for each friction mode, side and top views."""
    fig, axes = new_figure(2, title="Cable 2 at 5 N (out of plane)")
    colors = {"none": "tab:blue", "loading": "tab:orange", "unloading": "tab:green"}
    for ax, view in zip(axes, ("xz", "yz")):
        draw_shape(ax, gravity.disk_positions, gravity.disk_rotations, view=view,
                   disk_radius=disk_radius, color="0.6", linewidth=1.0, label="gravity only")
        for mode, sol in by_mode.items():
            draw_shape(ax, sol.disk_positions, sol.disk_rotations, view=view,
                       disk_radius=disk_radius, color=colors[mode], label=f"friction: {mode}")
        load = by_mode["loading"]
        draw_cables(ax, robot, load.disk_positions, load.disk_rotations, view=view, cables=[1],
                    colors=["k"] * robot.n_cables, label=False, linewidth=0.7)
        setup_axes(ax, view, title=f"{view[0]}–{view[1]} view (cable 2 path of the loading case)")
        ax.legend(fontsize="small")
    return save_figure(fig, out / "cable2_5N.png", dpi=dpi)


def gravity_figure(out, robot, gravity, disk_radius, dpi):
    """`gravity_only.png`: the zero-actuation equilibrium beside the straight robot."""
    fig, (ax,) = new_figure(1, width=7.0, height=4.0, title="Zero actuation: gravity only")
    straight = np.zeros((robot.n_disks, 3))
    straight[:, 2] = np.cumsum(np.asarray(robot.segment_length))
    draw_shape(ax, straight, None, color="0.7", linestyle=":", label="straight (no gravity)")
    draw_shape(ax, gravity.disk_positions, gravity.disk_rotations, disk_radius=disk_radius,
               color="tab:blue", label="gravity only (g along -x0)")
    draw_cables(ax, robot, gravity.disk_positions, gravity.disk_rotations, label=True)
    tip = 1e3 * np.asarray(gravity.tip_position)
    ax.annotate(f"tip x = {tip[0]:.2f} mm", xy=(tip[2], tip[0]), xytext=(tip[2] - 80, tip[0] - 25),
                arrowprops={"arrowstyle": "->"})
    setup_axes(ax, "xz")
    ax.legend(fontsize="small")
    return save_figure(fig, out / "gravity_only.png", dpi=dpi)
