"""The columns and rows of a measurement CSV (the format is in `_measurements.py`): which column
holds which input (tension or displacement of a cable), position coordinate or friction label,
and the parsing of one data row, blank cells of dropped markers included."""

from __future__ import annotations

import math
import pathlib
import re
from typing import NamedTuple

from .._model import FRICTION_MODES

UNITS_TO_M = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
_TENSION = re.compile(r"^T(\d+)_(\w+)$")
_DISPLACEMENT = re.compile(r"^D(\d+)_(\w+)$")
_POSITION = re.compile(r"^(tip|disk(\d+))_([xyz])_(\w+)$")
#: Cell texts that mean "this marker was not seen" when missing markers are allowed.
MISSING_CELLS = ("", "nan")


def parse_float(path: pathlib.Path, text: str, line_no: int, col: str) -> float:
    """A finite number from a cell, else a one-line `ValueError` naming file, line and column."""
    try:
        v = float(text)
    except ValueError:
        what = "missing value" if not text.strip() else f"{text!r} is not a number"
        raise ValueError(f"{path}: line {line_no}, column {col}: {what}") from None
    if not math.isfinite(v):
        raise ValueError(f"{path}: line {line_no}, column {col}: missing or non-finite value "
                         f"({text!r})")
    return v


class Columns(NamedTuple):
    """Where the values are in a measurement CSV: `tension` (cable j, 1-based) -> column,
    `displacement` (cable j) -> (column, scale to m), `position` (disk key, axis) -> (column,
    scale to m), `friction` column or None, and the measured disk keys in order (disk numbers,
    then "tip")."""

    tension: dict[int, int]
    displacement: dict[int, tuple[int, float]]
    position: dict[tuple, tuple[int, float]]
    friction: int | None
    keys: list


def _length_unit(path, name: str, unit: str) -> float:
    if unit not in UNITS_TO_M:
        raise ValueError(f"{path}: column {name}: unknown length unit {unit!r} "
                         f"(use one of {sorted(UNITS_TO_M)})")
    return UNITS_TO_M[unit]


def header_columns(path: pathlib.Path, header: list[str]) -> Columns:
    """Read the header: which column holds which tension, displacement, position coordinate,
    friction label."""
    if len(set(header)) != len(header):
        dup = sorted({h for h in header if header.count(h) > 1})
        raise ValueError(f"{path}: duplicate columns {dup}")
    cols = Columns({}, {}, {}, None, [])
    friction_col = None
    for k, name in enumerate(header):
        if name.lower() == "friction":
            friction_col = k
        elif m := _TENSION.match(name):
            if m.group(2) != "N":
                raise ValueError(f"{path}: column {name}: tensions must be in newtons "
                                 f"(T{m.group(1)}_N), got unit {m.group(2)!r}")
            cols.tension[int(m.group(1))] = k
        elif m := _DISPLACEMENT.match(name):
            if int(m.group(1)) in cols.displacement:
                raise ValueError(f"{path}: column {name} repeats a displacement in another unit")
            cols.displacement[int(m.group(1))] = (k, _length_unit(path, name, m.group(2)))
        elif m := _POSITION.match(name):
            scale = _length_unit(path, name, m.group(4))
            key = "tip" if m.group(1) == "tip" else int(m.group(2))
            axis = "xyz".index(m.group(3))
            if (key, axis) in cols.position:
                raise ValueError(f"{path}: column {name} repeats a coordinate in another unit")
            cols.position[(key, axis)] = (k, scale)
    keys = sorted({k for k, _ in cols.position},
                  key=lambda k: (k == "tip", k if k != "tip" else 0))
    return cols._replace(friction=friction_col, keys=keys)


def _cables(path, found, label: str, example: str) -> int:
    n_cables = max(found)
    missing = [example.format(j) for j in range(1, n_cables + 1) if j not in found]
    if missing:
        raise ValueError(f"{path}: missing {label} columns {missing}")
    return n_cables


def check_columns(path: pathlib.Path, cols: Columns) -> int:
    """Every cable has an input column (tension `Tj_N` and/or displacement `Dj_<u>`, each set
    complete and both for the same cables) and every measured disk x, y and z; returns C."""
    if not cols.tension and not cols.displacement:
        raise ValueError(f"{path}: no tension or displacement columns (expected T1_N, T2_N, ... "
                         "or D1_mm, D2_mm, ...)")
    counts = set()
    if cols.tension:
        counts.add(_cables(path, cols.tension, "tension", "T{}_N"))
    if cols.displacement:
        counts.add(_cables(path, cols.displacement, "displacement", "D{}_<unit>"))
    if len(counts) > 1:
        raise ValueError(f"{path}: the tension and displacement columns are for different "
                         f"numbers of cables ({sorted(counts)})")
    if not cols.keys:
        raise ValueError(f"{path}: no position columns (expected tip_x_m, tip_y_m, tip_z_m "
                         "and/or disk{i}_x_m, ...)")
    for key in cols.keys:
        absent = [a for i, a in enumerate("xyz") if (key, i) not in cols.position]
        if absent:
            label = "tip" if key == "tip" else f"disk{key}"
            raise ValueError(f"{path}: {label} lacks the {', '.join(absent)} column(s); every "
                             "measured disk needs x, y and z")
    return counts.pop()


class Row(NamedTuple):
    """One parsed data row: tensions (C,) N or None, displacements (C,) m or None, the friction
    factor, positions (D, 3) m (NaN for a missing marker) and which markers are present (D,)."""

    tensions: list | None
    displacements: list | None
    friction: float
    positions: list
    present: list


def _marker(path, row, line_no, header, pos, key, allow_missing):
    """One disk's (x, y, z) in m, or None when a cell is blank and missing markers are allowed
    (any blank component drops the whole marker)."""
    cells = [row[pos[(key, a)][0]] for a in range(3)]
    if allow_missing and any(c.strip().lower() in MISSING_CELLS for c in cells):
        return None
    return [parse_float(path, c, line_no, header[pos[(key, a)][0]]) * pos[(key, a)][1]
            for a, c in enumerate(cells)]


def parse_row(path, row, line_no, header, cols: Columns, n_cables, default_friction,
              allow_missing: bool = False) -> Row:
    """One data row (`Row`); inputs are never missing, markers may be when `allow_missing`."""
    if len(row) != len(header):
        raise ValueError(f"{path}: line {line_no} has {len(row)} fields, the header "
                         f"{len(header)}")
    t = d = None
    if cols.tension:
        t = [parse_float(path, row[cols.tension[j]], line_no, f"T{j}_N")
             for j in range(1, n_cables + 1)]
        if min(t) < 0:
            raise ValueError(f"{path}: line {line_no}: negative tension {t} (cables cannot "
                             "push)")
    if cols.displacement:
        d = [parse_float(path, row[col], line_no, header[col]) * scale
             for col, scale in (cols.displacement[j] for j in range(1, n_cables + 1))]
    if cols.friction is None:
        mode = default_friction
    else:
        mode = row[cols.friction].strip().lower()
        if mode not in FRICTION_MODES:
            raise ValueError(f"{path}: line {line_no}, column friction: "
                             f"{row[cols.friction].strip()!r} is not "
                             f"one of {sorted(FRICTION_MODES)}")
    markers = [_marker(path, row, line_no, header, cols.position, key, allow_missing)
               for key in cols.keys]
    if all(m is None for m in markers):
        raise ValueError(f"{path}: line {line_no}: every marker is missing (a row needs at "
                         "least one measured disk)")
    present = [m is not None for m in markers]
    positions = [[math.nan] * 3 if m is None else m for m in markers]
    return Row(t, d, FRICTION_MODES[mode], positions, present)
