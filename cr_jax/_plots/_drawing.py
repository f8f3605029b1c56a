"""Drawing robot shapes with matplotlib (no pyplot, no global backend switch).

Every function works on plain arrays, so statics, dynamics and user code can share them:

- `positions` (N, 3) m: disk centres of disks 1..N in the base frame (the base disk 0 at the
  origin is added unless `include_base=False`), e.g. `StaticsSolution.disk_positions`.
- `rotations` (N, 3, 3): disk orientations (columns = disk axes in the base frame), optional.

Views name the base-frame plane that is drawn. The robot axis z0 is always horizontal; x0 (gravity
points along -x0) or y0 is vertical:

- `"xz"`: side view, horizontal z0, vertical x0 (the paper's Figs. 14-17);
- `"yz"`: top view, horizontal z0, vertical y0;
- `"xy"`: end view from the base, horizontal y0, vertical x0.

Lengths are drawn in millimetres (`scale=1e3`). A disk is drawn as the segment that its circle
shows when seen edge-on in the view, so its slope is the disk's orientation. Figures are created
with `matplotlib.figure.Figure` (Agg canvas) and written with `save_figure`; nothing is shown.
"""

from __future__ import annotations

import pathlib
from collections.abc import Mapping, Sequence

import numpy as np

# view -> (index of the horizontal axis, index of the vertical axis, index of the view direction)
VIEWS = {"xz": (2, 0, 1), "yz": (2, 1, 0), "xy": (1, 0, 2)}
_AXIS = "xyz"
DEFAULT_DISK_RADIUS = 0.0155  # m, the prototype's 31 mm disks


def _view(view: str) -> tuple[int, int, int]:
    try:
        return VIEWS[view]
    except KeyError:
        raise ValueError(f"view must be one of {sorted(VIEWS)}, got {view!r}") from None


def with_base(positions, rotations=None, include_base: bool = True):
    """Prepend the base disk (origin, identity) to positions (N, 3) and rotations (N, 3, 3)."""
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    r = None if rotations is None else np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
    if r is not None and r.shape[0] != p.shape[0]:
        raise ValueError(f"positions {p.shape} and rotations {r.shape} disagree on the disk count")
    if include_base:
        p = np.concatenate([np.zeros((1, 3)), p])
        if r is not None:
            r = np.concatenate([np.eye(3)[None], r])
    return p, r


def disk_segments(positions, rotations, radius: float = DEFAULT_DISK_RADIUS, view: str = "xz"):
    """End points (M, 2, 2) in view coordinates (m) of each disk seen edge-on in `view`.

    The segment runs along `view direction × disk normal` (the direction in which the disk's circle
    has its full radius in the projection); a disk facing the viewer falls back to its own x axis.
    """
    h, v, d = _view(view)
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    r = np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
    look = np.zeros(3)
    look[d] = 1.0
    normal = r[:, :, 2]
    along = np.cross(look, normal)
    size = np.linalg.norm(along, axis=-1, keepdims=True)
    fallback = r[:, :, 0]
    along = np.where(size > 1e-9, along / np.where(size > 1e-9, size, 1.0), fallback)
    ends = np.stack([p - radius * along, p + radius * along], axis=1)  # (M, 2, 3)
    return ends[..., [h, v]]


def setup_axes(ax, view: str = "xz", unit: str = "mm", title: str | None = None):
    """Axis labels, equal aspect and a light grid for a shape plot."""
    h, v, _ = _view(view)
    ax.set_xlabel(f"{_AXIS[h]}0 ({unit})")
    ax.set_ylabel(f"{_AXIS[v]}0 ({unit})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    if title:
        ax.set_title(title)
    return ax


def draw_shape(
    ax,
    positions,
    rotations=None,
    *,
    view: str = "xz",
    include_base: bool = True,
    disks: bool = True,
    disk_radius: float = DEFAULT_DISK_RADIUS,
    scale: float = 1e3,
    color=None,
    linestyle: str = "-",
    linewidth: float = 1.5,
    marker: str | None = "o",
    alpha: float = 1.0,
    label: str | None = None,
    zorder: float = 2.0,
):
    """Draw the backbone through the disk centres and (with rotations) each disk as a segment.

    **Returns:** the backbone `Line2D` (its colour is reused for the disks).
    """
    h, v, _ = _view(view)
    p, r = with_base(positions, rotations, include_base)
    (line,) = ax.plot(
        scale * p[:, h], scale * p[:, v], linestyle=linestyle, linewidth=linewidth, marker=marker,
        markersize=3, color=color, alpha=alpha, label=label, zorder=zorder,
    )
    if disks and r is not None:
        from matplotlib.collections import LineCollection

        segs = scale * disk_segments(p, r, disk_radius, view)
        ax.add_collection(
            LineCollection(segs, colors=[line.get_color()], linewidths=1.3 * linewidth,
                           alpha=alpha, zorder=zorder)
        )
    return line


def hole_paths(robot, positions, rotations, include_base: bool = True) -> list[np.ndarray]:
    """Cable paths: for each cable j the hole positions (tie_disk[j] + 1, 3) m, base to tie disk."""
    p, r = with_base(positions, rotations, include_base)
    holes = p[:, None, :] + np.einsum("nab,cb->nca", r, np.asarray(robot.hole_vectors))
    offset = 0 if include_base else 1
    return [holes[: tie + 1 - offset, j] for j, tie in enumerate(robot.tie_disk)]


def draw_cables(
    ax,
    robot,
    positions,
    rotations,
    *,
    view: str = "xz",
    cables: Sequence[int] | None = None,
    include_base: bool = True,
    scale: float = 1e3,
    colors: Sequence | None = None,
    linewidth: float = 0.8,
    linestyle: str = "-",
    alpha: float = 0.8,
    label: bool = True,
):
    """Draw the straight cable segments between the holes (cables: 0-based indices, default all)."""
    h, v, _ = _view(view)
    paths = hole_paths(robot, positions, rotations, include_base)
    chosen = range(len(paths)) if cables is None else cables
    palette = colors or ["tab:red", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:cyan"]
    lines = []
    for j in chosen:
        path = paths[j]
        (ln,) = ax.plot(
            scale * path[:, h], scale * path[:, v], color=palette[j % len(palette)],
            linewidth=linewidth, linestyle=linestyle, alpha=alpha,
            label=f"cable {j + 1}" if label else None, zorder=1.5,
        )
        lines.append(ln)
    return lines


def fill_between_shapes(
    ax, positions_a, positions_b, *, view: str = "xz", include_base: bool = True,
    scale: float = 1e3, color=None, alpha: float = 0.2, label: str | None = None,
):
    """Shade the region between two backbones (e.g. the loading and unloading friction bounds).

    The polygon runs along shape a from base to tip, across to b's tip and back along b.
    """
    h, v, _ = _view(view)
    a, _ = with_base(positions_a, None, include_base)
    b, _ = with_base(positions_b, None, include_base)
    ring = np.concatenate([a, b[::-1]])
    (patch,) = ax.fill(scale * ring[:, h], scale * ring[:, v], color=color, alpha=alpha,
                       linewidth=0, label=label, zorder=1.0)
    return patch


def draw_timelapse(
    ax, positions_t, rotations_t=None, *, view: str = "xz", times=None, cmap: str = "viridis",
    disks: bool = False, disk_radius: float = DEFAULT_DISK_RADIUS, scale: float = 1e3,
    linewidth: float = 1.0, colorbar: bool = True,
):
    """Overlay shapes (T, N, 3) [and rotations (T, N, 3, 3)] coloured by time (for dynamics).

    **Returns:** the list of backbone lines; with `times` and `colorbar`, a colour bar is added.
    """
    from matplotlib import cm, colors

    pt = np.asarray(positions_t, dtype=float)
    n_frames = pt.shape[0]
    t = np.arange(n_frames, dtype=float) if times is None else np.asarray(times, dtype=float)
    norm = colors.Normalize(vmin=float(t.min()), vmax=float(t.max()) if t.max() > t.min() else 1.0)
    mapper = cm.ScalarMappable(norm=norm, cmap=cmap)
    lines = []
    for k in range(n_frames):
        rot = None if rotations_t is None else np.asarray(rotations_t[k])
        lines.append(
            draw_shape(ax, pt[k], rot, view=view, disks=disks, disk_radius=disk_radius,
                       scale=scale, color=mapper.to_rgba(t[k]), linewidth=linewidth, marker=None)
        )
    if colorbar and times is not None:
        ax.figure.colorbar(mapper, ax=ax, label="time (s)")
    return lines


def new_figure(n_panels: int = 1, *, width: float = 6.0, height: float = 4.5, title=None):
    """A `Figure` (Agg) with `n_panels` axes side by side; returns (fig, list of axes)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * n_panels, height), layout="constrained")
    axes = [fig.add_subplot(1, n_panels, k + 1) for k in range(n_panels)]
    if title:
        fig.suptitle(title)
    return fig, axes


def shape_figure(
    shapes: Sequence[Mapping],
    *,
    views: Sequence[str] = ("xz", "yz"),
    robot=None,
    cables: Sequence[int] | None = None,
    disk_radius: float | None = None,
    title: str | None = None,
):
    """One panel per view with every shape drawn in it.

    `shapes`: mappings with `positions` (N, 3) and optionally `rotations`, `label`, `color`,
    `linestyle`. With `robot`, the cable paths of the first shape are drawn too (`cables`: 0-based
    indices, default all). Returns the `Figure`.
    """
    if disk_radius is None:
        disk_radius = (
            1.24 * float(np.max(np.asarray(robot.hole_radius)))
            if robot is not None else DEFAULT_DISK_RADIUS
        )
    fig, axes = new_figure(len(views), title=title)
    for ax, view in zip(axes, views):
        for shape in shapes:
            draw_shape(
                ax, shape["positions"], shape.get("rotations"), view=view, disk_radius=disk_radius,
                color=shape.get("color"), linestyle=shape.get("linestyle", "-"),
                label=shape.get("label"),
            )
        if robot is not None and shapes and shapes[0].get("rotations") is not None:
            draw_cables(ax, robot, shapes[0]["positions"], shapes[0]["rotations"], view=view,
                        cables=cables)
        setup_axes(ax, view, title=f"{view[0]}–{view[1]} view")
        if any(s.get("label") for s in shapes) or robot is not None:
            ax.legend(fontsize="small")
    return fig


def save_figure(fig, path, dpi: int = 150) -> pathlib.Path:
    """Write a figure (format from the extension, PNG if none) and return the path written
    (matplotlib appends `.png` to a name without an extension)."""
    path = pathlib.Path(path)
    fig.savefig(path, dpi=dpi)
    return path if path.suffix else path.with_name(path.name + ".png")
