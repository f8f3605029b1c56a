"""Measured static shapes: the measurement CSV format (see `read_measurements`) and its checks
against a robot.

Measurement files (CSV, one row per measured equilibrium):

- Lines starting with `#` are comments (put the provenance there, e.g. "SYNTHETIC data").
- Inputs, one column per cable for all C cables: tensions `T1_N, T2_N, ..., TC_N` (the applied
  base tension, N, >= 0) and/or displacements `D1_<u>, ..., DC_<u>` (how far the motor has
  pulled each cable in at the base since the straight robot, unit `<u>` in `m`, `mm` or `cm`;
  negative = paid out). With displacements the fit's model is displacement control
  (`solve_statics` of `Displacements`) and measured tensions, if present too, are data.
- `friction` (optional): `loading`, `unloading` or `none` (any letter case) — the friction bound
  of the sample (loading = the tension was increasing when the shape was recorded). Default:
  `loading`.
- Positions, in the robot's base frame (z0 along the straight robot, gravity along -x0) unless
  the fit registers an unknown measurement frame (`measurement_frame=True`):
  `disk{i}_x_<u>, disk{i}_y_<u>, disk{i}_z_<u>` for any disks i in 1..N and/or
  `tip_x_<u>, tip_y_<u>, tip_z_<u>` (= disk N), unit `<u>` in `m`, `mm` or `cm` (converted to m).
  A disk needs all three components. Every row needs every listed value (no blanks, no NaN),
  unless `allow_missing=True`: then a blank (or `nan`) position cell marks that disk of that row
  as missing (any blank component drops the whole marker); a row with no marker left is an
  error, and inputs and tensions are never missing.
- Any other column (e.g. `sample`, `residual_Nm`, `success`) is ignored, so the CSV that
  `cr-jax sweep` writes is itself a valid measurement file.

The file is UTF-8 text, with or without a byte-order mark (Excel's "CSV UTF-8"). Bad files
raise a one-line `ValueError` naming the file, the line (its line number in the file, comments
and blank lines counted, as an editor shows it) and the column. Positions that cannot belong to the
robot (farther from the base than 1.5 robot lengths; in a measurement frame, farther than that
from their centroid) raise a `ValueError` that suggests a unit mistake (mm labelled as m).
"""

from __future__ import annotations

import csv
import pathlib

import equinox as eqx
import numpy as np

from .._model import FRICTION_MODES, Robot
from ._measurement_rows import UNITS_TO_M as UNITS_TO_M
from ._measurement_rows import check_columns, header_columns, parse_row

#: A position farther than this many robot lengths from the base is rejected as a unit error.
PLAUSIBLE_REACH = 1.5


class Measurements(eqx.Module):
    """Measured static shapes.

    - `tensions` (S, C) N, or None when only displacements were recorded; `friction` (S,)
      friction factor s (-1 loading, +1 unloading, 0 none).
    - `positions` (S, D, 3) m (base frame, or the measurement frame of a registered fit); NaN
      where a marker is missing.
    - `disks`: static tuple of the measured disks (1-based; -1 = the tip column, resolved to N
      by `check_measurements`, which `fit_parameters` and `read_measurements(..., robot)` call).
    - `comments`: static tuple of the file's comment lines (provenance).
    - `displacements` (S, C) m or None: the cables' base displacements (displacement control).
    - `present` (S, D) bool or None (= all present): which markers were measured.
    """

    tensions: np.ndarray | None
    friction: np.ndarray
    positions: np.ndarray
    disks: tuple[int, ...] = eqx.field(static=True)
    comments: tuple[str, ...] = eqx.field(static=True, default=())
    displacements: np.ndarray | None = None
    present: np.ndarray | None = None

    @property
    def n_samples(self) -> int:
        return int(np.shape(self.positions)[0])

    @property
    def friction_labels(self) -> list[str]:
        names = {v: k for k, v in FRICTION_MODES.items()}
        return [names[float(s)] for s in self.friction]

    @property
    def present_mask(self) -> np.ndarray:
        """(S, D) bool: which markers were measured (all of them when `present` is None)."""
        if self.present is None:
            return np.ones(np.shape(self.positions)[:2], dtype=bool)
        return np.asarray(self.present, dtype=bool)

    @property
    def has_missing(self) -> bool:
        return not bool(np.all(self.present_mask))

    def subset(self, index) -> Measurements:
        """Rows `index` (slice, indices or mask)."""
        pick = lambda x: None if x is None else x[index]  # noqa: E731
        return Measurements(pick(self.tensions), self.friction[index], self.positions[index],
                            self.disks, self.comments, pick(self.displacements),
                            pick(self.present))


def _read_lines(path: pathlib.Path) -> tuple[list[str], list[tuple[int, str]]]:
    """The comment lines (without `#`) and the other non-blank lines with their line numbers."""
    comments, lines = [], []
    try:  # utf-8-sig: a byte-order mark (Excel's "CSV UTF-8") is not part of the first name
        with path.open(newline="", encoding="utf-8-sig") as fh:
            for number, line in enumerate(fh, start=1):
                stripped = line.strip()
                if stripped.startswith("#"):
                    comments.append(stripped.lstrip("#").strip())
                elif stripped:
                    lines.append((number, line))
    except UnicodeDecodeError as err:
        raise ValueError(f"{path}: not a UTF-8 text (CSV) file ({err.reason} at byte "
                         f"{err.start})") from err
    except OSError as err:
        raise ValueError(f"{path}: cannot read it: {err.strerror or err}") from err
    if not lines:
        raise ValueError(f"{path}: no header line (empty file?)")
    return comments, lines


def _stack(values):
    return None if values[0] is None else np.asarray(values, dtype=np.float64)


def read_measurements(path, robot: Robot | None = None, default_friction: str = "loading", *,
                      allow_missing: bool = False,
                      measurement_frame: bool = False) -> Measurements:
    """Read a measurement CSV (format in the module docstring). With `robot`, also check it
    against the robot (`check_measurements`, with `measurement_frame`: positions in an unknown
    frame that the fit registers). `allow_missing`: blank position cells are missing markers
    (`Measurements.present`) instead of an error. Raises `ValueError` for any problem."""
    path = pathlib.Path(path)
    if path.is_dir():
        raise ValueError(f"measurement file {path} is a directory, expected a CSV file")
    if not path.is_file():
        raise ValueError(f"measurement file not found: {path}")
    if default_friction not in FRICTION_MODES:
        raise ValueError(f"default friction must be one of {sorted(FRICTION_MODES)}")
    comments, lines = _read_lines(path)
    try:
        rows = list(csv.reader([ln for _, ln in lines]))
    except csv.Error as err:  # e.g. a field over the csv module's size limit
        raise ValueError(f"{path}: not a readable CSV file ({err})") from err
    header = [h.strip() for h in rows[0]]
    cols = header_columns(path, header)
    n_cables = check_columns(path, cols)
    if not rows[1:]:
        raise ValueError(f"{path}: no data rows")
    parsed = [parse_row(path, row, line_no, header, cols, n_cables, default_friction,
                        allow_missing) for row, (line_no, _) in zip(rows[1:], lines[1:])]
    present = np.asarray([r.present for r in parsed], dtype=bool)
    disks = tuple(-1 if k == "tip" else k for k in cols.keys)
    data = Measurements(_stack([r.tensions for r in parsed]),
                        np.asarray([r.friction for r in parsed]),
                        np.asarray([r.positions for r in parsed], dtype=np.float64), disks,
                        tuple(comments), _stack([r.displacements for r in parsed]),
                        None if present.all() else present)
    if robot is None:
        return data
    return check_measurements(data, robot, measurement_frame=measurement_frame)


def _per_cable(values, name: str, s: int, c: int, non_negative: bool):
    if values is None:
        return None
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != c:
        raise ValueError(f"measurements have {v.shape[-1]} {name} columns, the robot has "
                         f"{c} cables")
    if v.shape[0] != s:
        raise ValueError(f"measured {name}: {v.shape[0]} rows for {s} samples")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"measured {name} contain NaN or infinite values")
    if non_negative and np.any(v < 0):
        raise ValueError("measured tensions must be >= 0 N")
    return v


def _merge_duplicate_disks(p, present, disks):
    """A tip column and a disk-N column may both be present (the sweep CSV has both): they must
    agree where both were measured; one column is kept, measured where either was."""
    keep, seen = [], {}
    p, present = p.copy(), present.copy()
    for k, d in enumerate(disks):
        if d in seen:
            j = seen[d]
            both = present[:, k] & present[:, j]
            if np.any(np.abs(p[both, k] - p[both, j]) > 1e-9):
                raise ValueError(f"tip and disk{d} columns disagree (both are disk {d})")
            fill = present[:, k] & ~present[:, j]
            p[fill, j], present[fill, j] = p[fill, k], True
            continue
        seen[d] = k
        keep.append(k)
    return p[:, keep], present[:, keep], [disks[k] for k in keep]


def _check_reach(p, present, robot: Robot, measurement_frame: bool) -> None:
    length = float(np.sum(np.asarray(robot.segment_length)))
    points = p[present]
    centre = np.mean(points, axis=0) if measurement_frame else np.zeros(3)
    reach = float(np.max(np.linalg.norm(points - centre, axis=-1)))
    if reach > PLAUSIBLE_REACH * length:
        where = "their centroid" if measurement_frame else "the base"
        raise ValueError(
            f"measured positions reach {reach:.4g} m from {where}, but the robot is only "
            f"{length:.4g} m long: are the positions in mm or cm but labelled _m? (use column "
            f"names like tip_x_mm for millimetres)")


def check_measurements(data: Measurements, robot: Robot, *,
                       measurement_frame: bool = False) -> Measurements:
    """Check measurements against a robot and resolve `tip` to disk N.

    Raises `ValueError` for a cable-count mismatch, no inputs (neither tensions nor
    displacements), disks outside 1..N, a tip column that disagrees with disk N, non-finite
    values (except at missing markers, `present` False), a row without any marker, or positions
    farther from the base than 1.5 x the robot length (almost always mm or cm labelled as m;
    with `measurement_frame`, the distance from the points' centroid is checked instead).
    """
    c, n = robot.n_cables, robot.n_disks
    p = np.asarray(data.positions, dtype=np.float64)
    if p.ndim != 3 or p.shape[1] != len(data.disks) or p.shape[2] != 3:
        raise ValueError(f"measured positions: expected shape (S, {len(data.disks)}, 3), got "
                         f"{p.shape}")
    s = p.shape[0]
    if data.tensions is None and data.displacements is None:
        raise ValueError("measurements need tensions or displacements (the inputs)")
    t = _per_cable(data.tensions, "tension", s, c, non_negative=True)
    d = _per_cable(data.displacements, "displacement", s, c, non_negative=False)
    present = data.present_mask
    if present.shape != p.shape[:2]:
        raise ValueError(f"present: expected shape {p.shape[:2]}, got {present.shape}")
    if not np.all(np.isfinite(p[present])):
        raise ValueError("measurements contain NaN or infinite values")
    if not np.all(present.any(axis=1)):
        raise ValueError(f"measured rows {np.flatnonzero(~present.any(axis=1)).tolist()} have "
                         "no marker left (every disk missing)")
    fr = np.asarray(data.friction, dtype=np.float64)
    if fr.shape != (s,) or not np.all(np.isin(fr, list(FRICTION_MODES.values()))):
        raise ValueError("friction must be -1 (loading), 0 (none) or +1 (unloading) per sample")
    disks = [n if k == -1 else int(k) for k in data.disks]
    bad = [k for k in disks if not 1 <= k <= n]
    if bad:
        raise ValueError(f"measured disks {bad} do not exist: the robot has disks 1..{n}")
    p, present, disks = _merge_duplicate_disks(p, present, disks)
    _check_reach(p, present, robot, measurement_frame)
    p = np.where(present[..., None], p, np.nan)
    return Measurements(t, fr, p, tuple(disks), data.comments, d,
                        None if present.all() else present)


def measurement_columns(n_cables: int, disks, *, tensions: bool = True,
                        displacements: bool = False) -> list[str]:
    """Header of `write_measurements`: tensions (N) and/or displacements (mm), friction, disk
    positions in m."""
    cols = [f"T{j + 1}_N" for j in range(n_cables)] if tensions else []
    cols += [f"D{j + 1}_mm" for j in range(n_cables)] if displacements else []
    cols += ["friction"]
    return cols + [f"disk{d}_{a}_m" for d in disks for a in "xyz"]


def write_measurements(path, data: Measurements, comments=None) -> pathlib.Path:
    """Write measurements in the CSV format of this module (positions in m, displacements in
    mm; missing markers as blank cells)."""
    path = pathlib.Path(path)
    lines = list(data.comments if comments is None else comments)
    inputs = [x for x in (data.tensions, data.displacements) if x is not None]
    c = np.shape(inputs[0])[1]
    present = data.present_mask
    with path.open("w", newline="") as fh:
        for line in lines:
            fh.write(f"# {line}\n")
        w = csv.writer(fh)
        w.writerow(measurement_columns(c, data.disks, tensions=data.tensions is not None,
                                       displacements=data.displacements is not None))
        for k, (s, p) in enumerate(zip(data.friction_labels, data.positions)):
            cells = [] if data.tensions is None else [f"{x:.10g}" for x in data.tensions[k]]
            if data.displacements is not None:
                cells += [f"{1e3 * x:.10g}" for x in data.displacements[k]]
            cells.append(s)
            for seen, xyz in zip(present[k], p):
                cells += [f"{x:.9e}" for x in xyz] if seen else ["", "", ""]
            w.writerow(cells)
    return path
