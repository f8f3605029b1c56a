"""Read OpenCR motion-capture recordings (ContinuumRoboticsLab/opencr-mujoco `data/sysid/...`).

A session directory holds `<name>_tendon_pull.csv`, `<name>_train.csv`, `<name>_val.csv` and
`<name>_keypoints.csv` (all rows in time order). Each CSV has the columns `timestamp` (s),
`pattern_label`, one `servo_<id>_mm` per motor (hardware id; the motor's displacement in mm,
positive = cable pulled in) and the mocap marker `tip_x`, `tip_y`, `tip_z` (mm; older files
name them `marker_x/y/z`). Rows are quasi-static equilibria in time order (a history).

The servo of each cable comes from the tendon-pull labels `rep<r>_tendon<X>_id<Y>_pull`: cable X
(OpenCR's flat tendon index, segment by segment) is driven by servo Y.
"""

from __future__ import annotations

import csv
import pathlib
import re
from typing import NamedTuple

import numpy as np

_PULL_LABEL = re.compile(r"tendon(\d+)_id(\d+)_pull")
_SERVO = re.compile(r"servo_(\d+)_mm$")
_TIP = (("tip_x", "tip_y", "tip_z"), ("marker_x", "marker_y", "marker_z"))
#: Largest displacement (mm) and marker coordinate (mm) a recording of a continuum robot can have:
#: larger values are unit errors.
_PLAUSIBLE_MM = 1e4


class OpenCRRecording(NamedTuple):
    """One OpenCR recording, in cable order and SI units.

    - `time` (K,) s (the file's timestamps); `labels` (K,) the rows' `pattern_label`s.
    - `displacements` (K, C) m: each cable's motor displacement (positive = pulled in), cable j
      driven by servo `servo_ids[j]`.
    - `tip` (K, 3) m: the mocap marker in the camera frame.
    - `servo_ids` (C,) int; `source`: the file.
    """

    time: np.ndarray
    labels: tuple[str, ...]
    displacements: np.ndarray
    tip: np.ndarray
    servo_ids: tuple[int, ...]
    source: str

    def rows(self, mask) -> OpenCRRecording:
        """The recording restricted to the rows `mask` (bool (K,) or indices), in order."""
        idx = np.arange(len(self.time))[mask]
        return self._replace(time=self.time[idx], labels=tuple(self.labels[i] for i in idx),
                             displacements=self.displacements[idx], tip=self.tip[idx])


def servo_map(labels) -> tuple[int, ...]:
    """The servo id of each cable (cable order) from tendon-pull labels
    (`rep1_tendon0_id4_pull`: cable 0 is servo 4); every cable 0..C-1 must appear, each with one
    servo."""
    found: dict[int, int] = {}
    for label in labels:
        m = _PULL_LABEL.search(label)
        if m is None:
            continue
        cable, servo = int(m.group(1)), int(m.group(2))
        if found.setdefault(cable, servo) != servo:
            raise ValueError(f"tendon-pull labels map cable {cable} to servos {found[cable]} "
                             f"and {servo}")
    if not found or sorted(found) != list(range(len(found))):
        raise ValueError(f"tendon-pull labels name cables {sorted(found)}; expected 0..C-1 "
                         f"(labels like 'rep1_tendon0_id4_pull')")
    servos = [found[c] for c in range(len(found))]
    if len(set(servos)) != len(servos):
        raise ValueError(f"tendon-pull labels give two cables one servo: {servos}")
    return tuple(servos)


def _number(path, line: int, column: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{path}:{line}: column {column}: {text!r} is not a number") from None
    if not np.isfinite(value) or abs(value) > _PLAUSIBLE_MM:
        raise ValueError(f"{path}:{line}: column {column}: {text!r} is not a finite value in mm "
                         f"(|value| <= {_PLAUSIBLE_MM:g})")
    return value


def _header(path, header: list[str]) -> tuple[dict[int, int], tuple[str, ...]]:
    servos = {int(m.group(1)): k for k, h in enumerate(header) if (m := _SERVO.match(h))}
    if not servos:
        raise ValueError(f"{path}:1: no servo_<id>_mm columns")
    for need in ("timestamp", "pattern_label"):
        if need not in header:
            raise ValueError(f"{path}:1: no {need} column")
    for names in _TIP:
        if all(n in header for n in names):
            return servos, names
    raise ValueError(f"{path}:1: no tip_x/tip_y/tip_z (or marker_x/y/z) columns")


def read_opencr_recording(path, servo_ids=None) -> OpenCRRecording:
    """Read one OpenCR CSV (see the module docstring). `servo_ids` (C,): the servo of each cable
    (`servo_map`); default: the file's own tendon-pull labels, if it has them. Bad files raise a
    one-line `ValueError` naming the file and line."""
    path = pathlib.Path(path)
    try:
        with path.open(newline="", encoding="utf-8-sig") as f:
            table = list(csv.reader(f))
    except OSError as err:
        raise ValueError(f"OpenCR recording {path}: cannot read it: {err}") from err
    except UnicodeDecodeError as err:
        raise ValueError(f"OpenCR recording {path} is not a UTF-8 text file") from err
    if len(table) < 2:
        raise ValueError(f"{path}: no data rows")
    header = [h.strip() for h in table[0]]
    servos, tip_names = _header(path, header)
    col = {h: k for k, h in enumerate(header)}
    labels = [row[col["pattern_label"]] if len(row) > col["pattern_label"] else ""
              for row in table[1:]]
    if servo_ids is None:
        servo_ids = servo_map(labels)
    servo_ids = tuple(int(s) for s in servo_ids)
    missing = [s for s in servo_ids if s not in servos]
    if missing:
        raise ValueError(f"{path}:1: no column for servos {missing} (has {sorted(servos)})")
    time, d, tip = [], [], []
    for line, row in enumerate(table[1:], start=2):
        if len(row) != len(header):
            raise ValueError(f"{path}:{line}: {len(row)} fields, the header has {len(header)}")
        time.append(_timestamp(path, line, row[col["timestamp"]]))
        d.append([_number(path, line, f"servo_{s}_mm", row[servos[s]]) for s in servo_ids])
        tip.append([_number(path, line, n, row[col[n]]) for n in tip_names])
    time = np.asarray(time)
    if np.any(np.diff(time) < 0):
        line = int(np.flatnonzero(np.diff(time) < 0)[0]) + 3
        raise ValueError(f"{path}:{line}: timestamps go backwards (rows must be in time order)")
    return OpenCRRecording(time, tuple(labels), 1e-3 * np.asarray(d), 1e-3 * np.asarray(tip),
                           servo_ids, str(path))


def _timestamp(path, line: int, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not np.isfinite(value):
        raise ValueError(f"{path}:{line}: column timestamp: {text!r} is not a time in s")
    return value


class OpenCRSession(NamedTuple):
    """An OpenCR session directory: the `keypoints` recording (all rows in time order, the
    history) and the masks of its `train` and `val` rows (bool (K,)), with the servo map from
    the tendon-pull file."""

    keypoints: OpenCRRecording
    train: np.ndarray
    val: np.ndarray

    @property
    def train_rows(self) -> OpenCRRecording:
        return self.keypoints.rows(self.train)

    @property
    def val_rows(self) -> OpenCRRecording:
        return self.keypoints.rows(self.val)


def _one(directory: pathlib.Path, suffix: str) -> pathlib.Path:
    found = sorted(directory.glob(f"*_{suffix}.csv"))
    if len(found) != 1:
        raise ValueError(f"OpenCR session {directory}: expected one *_{suffix}.csv, found "
                         f"{len(found)}")
    return found[0]


def read_opencr_session(directory) -> OpenCRSession:
    """Read an OpenCR session directory (module docstring): the servo map from its tendon-pull
    file, the keypoints as the history, and which keypoints are the train and val rows (matched
    by timestamp)."""
    directory = pathlib.Path(directory)
    if not directory.is_dir():
        raise ValueError(f"OpenCR session {directory}: not a directory")
    pull = read_opencr_recording(_one(directory, "tendon_pull"))
    keypoints = read_opencr_recording(_one(directory, "keypoints"), pull.servo_ids)
    masks = []
    for suffix in ("train", "val"):
        part = read_opencr_recording(_one(directory, suffix), pull.servo_ids)
        mask = np.isin(keypoints.time, part.time)
        if mask.sum() != len(part.time):
            raise ValueError(f"OpenCR session {directory}: {len(part.time) - mask.sum()} rows of "
                             f"{part.source} are not in the keypoints file")
        masks.append(mask)
    return OpenCRSession(keypoints, *masks)
