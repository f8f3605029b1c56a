"""Table II of the paper: the error of the friction fixed point per iteration, at a fixed
equilibrium geometry (the definition of docs/model.md: error_j = max_k |T_k^(j) - T_k*| / T_k*
in %, T^(j) = the paper's iteration j, iteration 1 = constant tension, T* = the exact limit)."""

from __future__ import annotations

import pathlib
from typing import Any

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._model import Robot, cable_state, forward_kinematics, friction_sign, friction_tensions
from .._statics import StaticsSolution
from ._reference import PAPER_TABLE2


@eqx.filter_jit
def _table2_tensions(robot, q, applied, s, iterations):
    """Contact angles, exact tensions and the iterates 1..`iterations`, in one compilation."""
    kin = forward_kinematics(q, robot.segment_length)
    _, eta, exact = cable_state(robot, kin, applied, s, None)
    estimates = jnp.stack([friction_tensions(robot, applied, eta, s, j)
                           for j in range(1, iterations + 1)])
    return eta, exact, estimates


def table2_errors(
    robot: Robot, sol: StaticsSolution, tensions, friction="loading", iterations: int = 9
) -> dict[str, Any]:
    """Friction fixed-point error per iteration at the fixed geometry of `sol`.

    **Returns:** dict with `error_percent` (iterations,), `max_subsegment` (1-based, per iteration),
    `cable` (1-based, per iteration), `exact_tensions` (N, C) and `max_exact_mismatch` (N) between
    the recomputed exact limit and `sol.segment_tensions` (0 when `sol` used the exact limit).
    Only cables with a positive applied tension enter the maximum.
    """
    applied = jnp.asarray(tensions, dtype=jnp.float64)
    s = friction_sign(robot, friction)
    eta, exact, estimates = _table2_tensions(robot, sol.q, applied, s, iterations)
    eta, exact, estimates = np.asarray(eta), np.asarray(exact), np.asarray(estimates)
    active = (np.asarray(applied) > 0)[None, :] & np.asarray(robot.segment_mask)
    if not active.any():
        raise ValueError("Table II needs at least one cable with a positive tension")
    denom = np.where(active, exact, 1.0)
    errors, subsegments, cables = [], [], []
    for j in range(1, iterations + 1):
        est = estimates[j - 1]
        rel = np.where(active, np.abs(est - exact) / denom, -1.0) * 100.0
        k, c = np.unravel_index(int(np.argmax(rel)), rel.shape)
        errors.append(float(rel[k, c]))
        subsegments.append(int(k) + 1)
        cables.append(int(c) + 1)
    return {
        "error_percent": errors,
        "max_subsegment": subsegments,
        "cable": cables,
        "exact_tensions": exact,
        "contact_angles_deg": np.degrees(eta),
        "max_exact_mismatch": float(np.max(np.abs(exact - np.asarray(sol.segment_tensions)))),
    }


def table2_rows(ours: dict, ours_3it: dict | None) -> list[dict[str, Any]]:
    """Table II's rows: our error per iteration beside the paper's (and, if given, ours at the
    equilibrium solved with the paper's 3-iteration friction)."""
    rows = []
    for j, paper in enumerate(PAPER_TABLE2, start=1):
        e = ours["error_percent"][j - 1]
        row = {
            "iteration": j,
            "error_percent": e,
            "paper_error_percent": paper,
            "ratio_to_paper": e / paper,
            "max_subsegment": ours["max_subsegment"][j - 1],
        }
        if ours_3it is not None:
            row["error_percent_at_3_iteration_equilibrium"] = ours_3it["error_percent"][j - 1]
        rows.append(row)
    return rows


def write_table2(out: pathlib.Path, rows: list[dict[str, Any]]) -> list[pathlib.Path]:
    """Write `table2.csv` and `table2.md` into `out`; returns their paths."""
    keys = list(rows[0])
    csv_lines = [",".join(keys)]
    for row in rows:
        csv_lines.append(",".join(f"{row[k]:.6g}" if isinstance(row[k], float) else str(row[k])
                                  for k in keys))
    csv_path = out / "table2.csv"
    csv_path.write_text("\n".join(csv_lines) + "\n")

    header = ["Iter.", "cr_jax error (%)", "paper (%)", "cr_jax / paper", "max at subsegment"]
    if "error_percent_at_3_iteration_equilibrium" in keys:
        header.append("cr_jax at 3-iteration equilibrium (%)")
    md = [
        "# Table II — maximum cable tension error for each friction iteration",
        "",
        "10 N in cable 1, loading friction (s = -1), at the static equilibrium solved with the",
        "exact friction limit. Error = max_k |T_k^(j) - T_k*| / T_k*, iteration 1 = constant",
        "tension, T* = exact limit of the fixed point at the same geometry.",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "|".join("---" for _ in header) + "|",
    ]
    for row in rows:
        cells = [
            str(row["iteration"]),
            f"{row['error_percent']:.4g}",
            f"{row['paper_error_percent']:.4g}",
            f"{row['ratio_to_paper']:.3f}",
            str(row["max_subsegment"]),
        ]
        if "error_percent_at_3_iteration_equilibrium" in row:
            cells.append(f"{row['error_percent_at_3_iteration_equilibrium']:.4g}")
        md.append("| " + " | ".join(cells) + " |")
    md_path = out / "table2.md"
    md_path.write_text("\n".join(md) + "\n")
    return [csv_path, md_path]
