"""Measured static shapes: the measurement CSV format (see `read_measurements`) and its checks
against a robot.

Measurement files (CSV, one row per measured equilibrium):

- Lines starting with `#` are comments (put the provenance there, e.g. "SYNTHETIC data").
- Tension columns `T1_N, T2_N, ..., TC_N`: the applied base tension of every cable, N (all C
  cables required, >= 0).
- `friction` (optional): `loading`, `unloading` or `none` (any letter case) — the friction bound
  of the sample (loading = the tension was increasing when the shape was recorded). Default:
  `loading`.
- Positions in the robot's base frame (z0 along the straight robot, gravity along -x0):
  `disk{i}_x_<u>, disk{i}_y_<u>, disk{i}_z_<u>` for any disks i in 1..N and/or
  `tip_x_<u>, tip_y_<u>, tip_z_<u>` (= disk N), unit `<u>` in `m`, `mm` or `cm` (converted to m).
  A disk needs all three components. Every row needs every listed value (no blanks, no NaN).
- Any other column (e.g. `sample`, `residual_Nm`, `converged`) is ignored, so the CSV that
  `cr-jax sweep` writes is itself a valid measurement file.

The file is UTF-8 text, with or without a byte-order mark (Excel's "CSV UTF-8"). Bad files
raise a one-line `ValueError` naming the file, the line (its line number in the file, comments
and blank lines counted, as an editor shows it) and the column. Positions that cannot belong to the
robot (farther from the base than 1.5 robot lengths) raise a `ValueError` that suggests a unit
mistake (mm labelled as m).
"""

from __future__ import annotations

import csv
import math
import pathlib
import re
from typing import NamedTuple

import equinox as eqx
import numpy as np

from .._model import FRICTION_MODES, Robot

UNITS_TO_M = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
_TENSION = re.compile(r"^T(\d+)_(\w+)$")
_POSITION = re.compile(r"^(tip|disk(\d+))_([xyz])_(\w+)$")
#: A position farther than this many robot lengths from the base is rejected as a unit error.
PLAUSIBLE_REACH = 1.5


class Measurements(eqx.Module):
    """Measured static shapes.

    - `tensions` (S, C) N; `friction` (S,) friction factor s (-1 loading, +1 unloading, 0 none).
    - `disks`: static tuple of the measured disks (1-based; -1 = the tip column, resolved to N
      by `check_measurements`, which `fit_parameters` and `read_measurements(..., robot)` call);
      `positions` (S, D, 3) m, base frame.
    - `comments`: static tuple of the file's comment lines (provenance).
    """

    tensions: np.ndarray
    friction: np.ndarray
    positions: np.ndarray
    disks: tuple[int, ...] = eqx.field(static=True)
    comments: tuple[str, ...] = eqx.field(static=True, default=())

    @property
    def n_samples(self) -> int:
        return int(self.tensions.shape[0])

    @property
    def friction_labels(self) -> list[str]:
        names = {v: k for k, v in FRICTION_MODES.items()}
        return [names[float(s)] for s in self.friction]

    def subset(self, index) -> Measurements:
        """Rows `index` (slice, indices or mask)."""
        return Measurements(self.tensions[index], self.friction[index], self.positions[index],
                            self.disks, self.comments)


def _parse_float(path: pathlib.Path, text: str, line_no: int, col: str) -> float:
    try:
        v = float(text)
    except ValueError:
        what = "missing value" if not text.strip() else f"{text!r} is not a number"
        raise ValueError(f"{path}: line {line_no}, column {col}: {what}") from None
    if not math.isfinite(v):
        raise ValueError(f"{path}: line {line_no}, column {col}: missing or non-finite value "
                         f"({text!r})")
    return v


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


class _Columns(NamedTuple):
    """Where the values are in a measurement CSV: `tension` (cable j, 1-based) -> column,
    `position` (disk key, axis) -> (column, scale to m), `friction` column or None, and the
    measured disk keys in order (disk numbers, then "tip")."""

    tension: dict[int, int]
    position: dict[tuple, tuple[int, float]]
    friction: int | None
    keys: list


def _header_columns(path: pathlib.Path, header: list[str]) -> _Columns:
    """Read the header: which column holds which tension, position coordinate, friction."""
    if len(set(header)) != len(header):
        dup = sorted({h for h in header if header.count(h) > 1})
        raise ValueError(f"{path}: duplicate columns {dup}")
    tension_cols: dict[int, int] = {}
    pos_cols: dict[tuple, tuple[int, float]] = {}  # (disk key, axis) -> (col, scale)
    friction_col = None
    for k, name in enumerate(header):
        if name.lower() == "friction":
            friction_col = k
            continue
        m = _TENSION.match(name)
        if m:
            if m.group(2) != "N":
                raise ValueError(f"{path}: column {name}: tensions must be in newtons "
                                 f"(T{m.group(1)}_N), got unit {m.group(2)!r}")
            tension_cols[int(m.group(1))] = k
            continue
        m = _POSITION.match(name)
        if m:
            unit = m.group(4)
            if unit not in UNITS_TO_M:
                raise ValueError(f"{path}: column {name}: unknown length unit {unit!r} "
                                 f"(use one of {sorted(UNITS_TO_M)})")
            key = "tip" if m.group(1) == "tip" else int(m.group(2))
            axis = "xyz".index(m.group(3))
            if (key, axis) in pos_cols:
                raise ValueError(f"{path}: column {name} repeats a coordinate in another unit")
            pos_cols[(key, axis)] = (k, UNITS_TO_M[unit])
    keys = sorted({k for k, _ in pos_cols}, key=lambda k: (k == "tip", k if k != "tip" else 0))
    return _Columns(tension_cols, pos_cols, friction_col, keys)


def _check_columns(path: pathlib.Path, cols: _Columns) -> int:
    """Every cable has a tension column and every measured disk x, y and z; returns C."""
    if not cols.tension:
        raise ValueError(f"{path}: no tension columns (expected T1_N, T2_N, ...)")
    n_cables = max(cols.tension)
    missing = [f"T{j}_N" for j in range(1, n_cables + 1) if j not in cols.tension]
    if missing:
        raise ValueError(f"{path}: missing tension columns {missing}")
    if not cols.keys:
        raise ValueError(f"{path}: no position columns (expected tip_x_m, tip_y_m, tip_z_m "
                         "and/or disk{i}_x_m, ...)")
    for key in cols.keys:
        absent = [a for i, a in enumerate("xyz") if (key, i) not in cols.position]
        if absent:
            label = "tip" if key == "tip" else f"disk{key}"
            raise ValueError(f"{path}: {label} lacks the {', '.join(absent)} column(s); every "
                             "measured disk needs x, y and z")
    return n_cables


def _parse_row(path, row, line_no, header, cols: _Columns, n_cables, default_friction):
    """One data row: (tensions (C,) N, friction factor, positions (D, 3) m)."""
    if len(row) != len(header):
        raise ValueError(f"{path}: line {line_no} has {len(row)} fields, the header "
                         f"{len(header)}")
    t = [_parse_float(path, row[cols.tension[j]], line_no, f"T{j}_N")
         for j in range(1, n_cables + 1)]
    if min(t) < 0:
        raise ValueError(f"{path}: line {line_no}: negative tension {t} (cables cannot push)")
    if cols.friction is None:
        mode = default_friction
    else:
        mode = row[cols.friction].strip().lower()
        if mode not in FRICTION_MODES:
            raise ValueError(f"{path}: line {line_no}, column friction: "
                             f"{row[cols.friction].strip()!r} is not "
                             f"one of {sorted(FRICTION_MODES)}")
    pos = cols.position
    p = [[_parse_float(path, row[pos[(key, a)][0]], line_no, header[pos[(key, a)][0]])
          * pos[(key, a)][1] for a in range(3)] for key in cols.keys]
    return t, FRICTION_MODES[mode], p


def read_measurements(path, robot: Robot | None = None,
                      default_friction: str = "loading") -> Measurements:
    """Read a measurement CSV (format in the module docstring). With `robot`, also check it
    against the robot (`check_measurements`). Raises `ValueError` for any problem."""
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
    cols = _header_columns(path, header)
    n_cables = _check_columns(path, cols)
    if not rows[1:]:
        raise ValueError(f"{path}: no data rows")
    tensions, friction, positions = [], [], []
    for row, (line_no, _) in zip(rows[1:], lines[1:]):
        t, s, p = _parse_row(path, row, line_no, header, cols, n_cables, default_friction)
        tensions.append(t)
        friction.append(s)
        positions.append(p)
    positions = np.asarray(positions, dtype=np.float64)
    disks = tuple(-1 if k == "tip" else k for k in cols.keys)
    data = Measurements(np.asarray(tensions, dtype=np.float64), np.asarray(friction),
                        positions, disks, tuple(comments))
    return data if robot is None else check_measurements(data, robot)


def check_measurements(data: Measurements, robot: Robot) -> Measurements:
    """Check measurements against a robot and resolve `tip` to disk N.

    Raises `ValueError` for a cable-count mismatch, disks outside 1..N, a tip column that
    disagrees with disk N, non-finite values, or positions farther from the base than
    1.5 x the robot length (almost always mm or cm labelled as m).
    """
    c, n = robot.n_cables, robot.n_disks
    t = np.asarray(data.tensions, dtype=np.float64)
    p = np.asarray(data.positions, dtype=np.float64)
    if t.ndim != 2 or t.shape[1] != c:
        raise ValueError(f"measurements have {t.shape[-1]} tension columns, the robot has "
                         f"{c} cables")
    if p.ndim != 3 or p.shape[:2] != (t.shape[0], len(data.disks)) or p.shape[2] != 3:
        raise ValueError(f"measured positions: expected shape ({t.shape[0]}, "
                         f"{len(data.disks)}, 3), got {p.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
        raise ValueError("measurements contain NaN or infinite values")
    if np.any(t < 0):
        raise ValueError("measured tensions must be >= 0 N")
    fr = np.asarray(data.friction, dtype=np.float64)
    if fr.shape != (t.shape[0],) or not np.all(np.isin(fr, list(FRICTION_MODES.values()))):
        raise ValueError("friction must be -1 (loading), 0 (none) or +1 (unloading) per sample")
    disks = [n if d == -1 else int(d) for d in data.disks]
    bad = [d for d in disks if not 1 <= d <= n]
    if bad:
        raise ValueError(f"measured disks {bad} do not exist: the robot has disks 1..{n}")
    # A tip column and a disk-N column may both be present (the sweep CSV has both): must agree.
    keep, seen = [], {}
    for k, d in enumerate(disks):
        if d in seen:
            if np.max(np.abs(p[:, k] - p[:, seen[d]])) > 1e-9:
                raise ValueError(f"tip and disk{d} columns disagree (both are disk {d})")
            continue
        seen[d] = k
        keep.append(k)
    p = p[:, keep]
    disks = [disks[k] for k in keep]
    length = float(np.sum(np.asarray(robot.segment_length)))
    reach = float(np.max(np.linalg.norm(p, axis=-1)))
    if reach > PLAUSIBLE_REACH * length:
        raise ValueError(
            f"measured positions reach {reach:.4g} m from the base, but the robot is only "
            f"{length:.4g} m long: are the positions in mm or cm but labelled _m? (use column "
            f"names like tip_x_mm for millimetres)")
    return Measurements(t, fr, p, tuple(disks), data.comments)


def measurement_columns(n_cables: int, disks) -> list[str]:
    """Header of `write_measurements`: tensions, friction, disk positions in m."""
    cols = [f"T{j + 1}_N" for j in range(n_cables)] + ["friction"]
    return cols + [f"disk{d}_{a}_m" for d in disks for a in "xyz"]


def write_measurements(path, data: Measurements, comments=None) -> pathlib.Path:
    """Write measurements in the CSV format of this module (positions in m)."""
    path = pathlib.Path(path)
    lines = list(data.comments if comments is None else comments)
    with path.open("w", newline="") as fh:
        for line in lines:
            fh.write(f"# {line}\n")
        w = csv.writer(fh)
        w.writerow(measurement_columns(data.tensions.shape[1], data.disks))
        for t, s, p in zip(data.tensions, data.friction_labels, data.positions):
            w.writerow([f"{x:.10g}" for x in t] + [s] + [f"{x:.9e}" for x in p.reshape(-1)])
    return path
