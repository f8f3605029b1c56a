"""CSV tables of sweep results: one row per equilibrium (`write_sweep_csv`) or per simulated
step response (`write_dynamics_csv`), units in the column names."""

from __future__ import annotations

import csv
import pathlib
from typing import TYPE_CHECKING

import numpy as np

from ._measurements import UNITS_TO_M

if TYPE_CHECKING:
    from .._dynamics import BatchSimulationResult
    from .._workflows import SweepResult


def sweep_columns(n_cables: int, n_disks: int, displacement_unit: str | None = None
                  ) -> list[str]:
    """CSV header of `write_sweep_csv` (units in the names; matches the measurement format).
    With a `displacement_unit` (a displacement sweep), `D{j}_<unit>` before the tensions and
    `slack{j}` (true/false) after them."""
    cables = range(1, n_cables + 1)
    inputs = [] if displacement_unit is None else [f"D{j}_{displacement_unit}" for j in cables]
    slack = [] if displacement_unit is None else [f"slack{j}" for j in cables]
    cols = ["step", *inputs, *(f"T{j}_N" for j in cables), *slack, "friction"]
    cols += ["tip_x_m", "tip_y_m", "tip_z_m"]
    cols += [f"disk{i + 1}_{a}_m" for i in range(n_disks) for a in "xyz"]
    return cols + ["residual_Nm", "num_steps", "success"]


def _write_comment(fh, comment: str | None) -> None:
    """The comment lines (provenance) at the top of a table, each starting with `# `."""
    for line in (comment or "").splitlines():
        fh.write(f"# {line}\n")


def _flag(value) -> str:
    return "true" if value else "false"


def write_sweep_csv(result: SweepResult, path, comment: str | None = None, *,
                    displacement_unit: str = "m") -> pathlib.Path:
    """One row per equilibrium: step, tensions, friction mode, tip and every disk position (m),
    residual (N m per rad), solver steps (`num_steps`) and `success` (true/false). Rows that did
    not converge keep the solver's last iterate and say `success=false`. A displacement sweep
    (`result.displacements` set) also has the displacements in `displacement_unit` ("m", "cm"
    or "mm") and the slack flags (`sweep_columns`); its T columns are the tensions solved for,
    so the file is still a measurement file (`read_measurements`)."""
    path = pathlib.Path(path)
    pos = np.asarray(result.disk_positions)
    b, n, _ = pos.shape
    c = np.asarray(result.tensions).shape[1]
    labels = result.friction_labels
    displaced = result.displacements is not None
    if displaced:
        if displacement_unit not in UNITS_TO_M:
            raise ValueError(f"displacement_unit must be one of {sorted(UNITS_TO_M)}, got "
                             f"{displacement_unit!r}")
        disp = np.asarray(result.displacements) / UNITS_TO_M[displacement_unit]
        slack = np.asarray(result.slack)
    with path.open("w", newline="") as fh:
        _write_comment(fh, comment)
        w = csv.writer(fh)
        w.writerow(sweep_columns(c, n, displacement_unit if displaced else None))
        tens = np.asarray(result.tensions)
        res = np.asarray(result.residual)
        its = np.asarray(result.num_steps)
        conv = np.asarray(result.success)
        for k in range(b):
            row = [k] + ([f"{x:.10g}" for x in disp[k]] if displaced else [])
            row += [f"{x:.10g}" for x in tens[k]]
            row += [_flag(x) for x in slack[k]] if displaced else []
            row += [labels[k]]
            row += [f"{x:.12e}" for x in pos[k, -1]]
            row += [f"{x:.12e}" for x in pos[k].reshape(-1)]
            row += [f"{res[k]:.3e}", int(its[k]), _flag(conv[k])]
            w.writerow(row)
    return path


def dynamics_columns(n_cables: int) -> list[str]:
    """CSV header of `write_dynamics_csv` (units in the names)."""
    return (["step"] + [f"T{j + 1}_N" for j in range(n_cables)]
            + ["duration_s", "tip_x_m", "tip_y_m", "tip_z_m", "peak_tip_displacement_m",
               "peak_time_s", "steps", "rejected_steps", "status"])


def _final_tips(result: BatchSimulationResult) -> np.ndarray:
    """(B, 3) tip at the last output time (NaN where not reached)."""
    return np.asarray(result.tip_position)[:, -1]


def write_dynamics_csv(result: BatchSimulationResult, tensions, path, comment=None):
    """One row per profile: its tensions (B, C) N, the duration, final tip position (m), peak tip
    displacement from the start (m) and when, solver steps and status ("successful" or the
    solver's message; a failed row keeps NaN where the solver did not get)."""
    path = pathlib.Path(path)
    tens = np.asarray(tensions, dtype=float)
    ts = np.asarray(result.ts)[0]
    tip = _final_tips(result)
    disp = result.tip_displacement()
    safe = np.where(np.isfinite(disp), disp, -np.inf)
    peak_i = np.argmax(safe, axis=1)
    steps = np.asarray(result.num_steps)
    rejected = np.asarray(result.num_rejected_steps)
    messages = result.messages
    with path.open("w", newline="") as fh:
        _write_comment(fh, comment)
        w = csv.writer(fh)
        w.writerow(dynamics_columns(tens.shape[1]))
        for k in range(tens.shape[0]):
            row = [k] + [f"{x:.10g}" for x in tens[k]] + [f"{ts[-1] - ts[0]:.10g}"]
            row += [f"{x:.12e}" for x in tip[k]]
            row += [f"{disp[k, peak_i[k]]:.12e}", f"{ts[peak_i[k]]:.6g}", int(steps[k]),
                    int(rejected[k]), messages[k]]
            w.writerow(row)
    return path
