"""Reproduction of the paper's static results (Rone & Ben-Tzvi 2014, Sections V-A and VI-B).

`reproduce_statics(out_dir)` writes:

- `table2.csv`, `table2.md` — Table II: the friction fixed-point error per iteration at the 10 N
  cable-1 loading equilibrium, beside the paper's values (`_table2.py`);
- `fig17_cable1_shapes.png` — cable 1 at 2.5, 5, 7.5, 10 N, frictionless / loading / unloading,
  with the friction band shaded (Fig. 17 style; no experimental points, which are not published);
- `cable2_5N.png` — cable 2 at 5 N, side and top views (out of plane, Fig. 19's static shapes);
- `gravity_only.png` — the zero-actuation equilibrium;
- `summary.json` — every solve (tensions, friction, q, disk positions, tip, segment tensions,
  solver steps, residual, convergence), Table II beside the paper, consistency checks, failures and
  timings; `report.md` — the same in short, for people.

All solves use one compiled solver (`solve_statics` is `filter_jit`-compiled; the friction mode is
passed as an (N-1, C) array, so the 15 exact-friction solves share one compilation). The full job
additionally solves the cable-1 cases with the paper's 3-iteration friction (a second compilation)
and evaluates Table II at that equilibrium; `quick=True` skips that.
"""

from __future__ import annotations

import json
import pathlib
import time
from typing import Any

import jax
import numpy as np

from .._io import UNITS, solution_record, to_jsonable
from .._model import Robot, paper_robot
from .._statics import StaticsSolution, solve_statics
from ._reference import FIG17_TENSIONS, FRICTION_MODES, PAPER_TABLE2_SUBSEGMENT
from ._statics_figures import cable2_figure, fig17_figure, gravity_figure
from ._table2 import table2_errors, table2_rows, write_table2


def tip_bend_deg(sol: StaticsSolution) -> float:
    """Signed bend of the tip disk's axis projected on the x-z plane, degrees (positive toward
    +x0), unwrapped along the disks so that a robot curled past 180° reads more than 180°."""
    r = np.asarray(sol.disk_rotations)
    angles = np.concatenate([[0.0], np.arctan2(r[:, 0, 2], r[:, 2, 2])])
    return float(np.degrees(np.unwrap(angles)[-1]))


def _twist_deg(sol: StaticsSolution) -> float:
    """Sum of the subsegment twists ε, degrees."""
    return float(np.degrees(np.sum(np.asarray(sol.q)[:, 2])))


class CaseSolver:
    """Solves the static cases with `solve_statics` (never raising on non-convergence) and keeps
    a JSON record of each (`cases`) and the solves that did not converge (`failures`)."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.cases: list[dict[str, Any]] = []
        self.failures: list[str] = []

    def tensions(self, cable: int, value: float) -> np.ndarray:
        """`value` N in `cable` (0-based), the others slack, (C,) N."""
        t = np.zeros(self.robot.n_cables)
        t[cable] = value
        return t

    def __call__(self, name, tensions, friction, friction_iterations=None):
        """Solve and record one case; returns (solution, wall time s)."""
        t0 = time.perf_counter()
        sol = solve_statics(self.robot, tensions, friction_bound=friction,
                            friction_iterations=friction_iterations, throw=False)
        sol = jax.block_until_ready(sol)
        dt = time.perf_counter() - t0
        rec = {"name": name, "tensions": np.asarray(tensions), "friction": friction,
               "friction_iterations": friction_iterations, "solve_time_s": dt,
               "tip_bend_deg": tip_bend_deg(sol),
               "total_twist_deg": _twist_deg(sol),
               **solution_record(sol)}
        self.cases.append(to_jsonable(rec))
        if not rec["success"]:
            self.failures.append(f"{name}: {rec['message']} (residual {rec['residual']:.3e} N m, "
                                 f"{rec['num_steps']} solver steps)")
        return sol, dt


def _exact_friction_cases(solve: CaseSolver, timings: dict[str, Any]):
    """Gravity only, cable 1 at the Fig. 17 tensions and cable 2 at 5 N, each friction mode,
    with the exact friction limit. Returns (gravity, {tension: {mode: sol}}, {mode: sol})."""
    # the first call compiles the solver
    gravity, dt = solve("gravity_only", np.zeros(solve.robot.n_cables), "loading")
    timings["first_solve_with_compile_s"] = dt
    solve_times: list[float] = []
    fig17: dict[float, dict[str, StaticsSolution]] = {}
    for tension in FIG17_TENSIONS:
        fig17[tension] = {}
        for mode in FRICTION_MODES:
            sol, dt = solve(f"cable1_{tension:g}N_{mode}", solve.tensions(0, tension), mode)
            fig17[tension][mode] = sol
            solve_times.append(dt)
    cable2 = {}
    for mode in FRICTION_MODES:
        sol, dt = solve(f"cable2_5N_{mode}", solve.tensions(1, 5.0), mode)
        cable2[mode] = sol
        solve_times.append(dt)
    timings["compiled_solve_mean_s"] = float(np.mean(solve_times))
    timings["compiled_solve_max_s"] = float(np.max(solve_times))
    timings["n_solves_exact_friction"] = 1 + len(solve_times)
    return gravity, fig17, cable2


def _three_iteration_cases(solve: CaseSolver, fig17, table_tensions):
    """The cable-1 cases with the paper's own 3-iteration friction: their tips against the
    exact-limit ones, and Table II at the 10 N loading equilibrium. Returns (record, table)."""
    record: dict[str, Any] = {"tip_difference_to_exact_mm": {}}
    table = None
    for tension in FIG17_TENSIONS:
        for mode in ("loading", "unloading"):
            sol, _ = solve(f"cable1_{tension:g}N_{mode}_3iter", solve.tensions(0, tension),
                           mode, friction_iterations=3)
            diff = 1e3 * np.linalg.norm(np.asarray(sol.tip_position)
                                        - np.asarray(fig17[tension][mode].tip_position))
            record["tip_difference_to_exact_mm"][f"{tension:g}N_{mode}"] = float(diff)
            if tension == 10.0 and mode == "loading":
                table = table2_errors(solve.robot, sol, table_tensions)
    return record, table


def _checks(robot, gravity, fig17, cable2, table, bends) -> dict[str, bool]:
    """Consistency checks of the results (physics, not fits)."""
    errs = table["error_percent"]
    return {
        "gravity_tip_x_negative": float(gravity.tip_position[0]) < 0.0,
        "cable1_tips_positive_x": all(float(s.tip_position[0]) > 0 for by in fig17.values()
                                      for s in by.values()),
        "cable1_bend_increases_with_tension": all(
            bends[a][m] < bends[b][m] for a, b in zip(FIG17_TENSIONS, FIG17_TENSIONS[1:])
            for m in FRICTION_MODES),
        "friction_band_ordering_loading_lt_none_lt_unloading": all(
            b["loading"] < b["none"] < b["unloading"] for b in bends.values()),
        "cable2_tip_y_positive": all(float(s.tip_position[1]) > 0 for s in cable2.values()),
        "table2_monotone_decreasing": all(a > b for a, b in zip(errs, errs[1:])),
        "table2_iteration3_below_1_percent": errs[2] < 1.0,
        "table2_max_in_last_subsegment": all(k == robot.n_disks for k in table["max_subsegment"]),
        "exact_limit_matches_solver_tensions": table["max_exact_mismatch"] < 1e-9,
    }


def _table2_record(rows, table, table_3it) -> dict[str, Any]:
    """The summary's `table2`: definition, rows, contact angles and tensions of cable 1."""
    return {
        "definition": "error_j = max_k |T_k^(j) - T_k*| / T_k* (%), T^(j) = paper's friction "
                      "iteration j (1 = constant tension) at the fixed 10 N cable-1 loading "
                      "equilibrium, T* = exact limit",
        "rows": rows,
        "paper_max_subsegment": PAPER_TABLE2_SUBSEGMENT,
        "contact_angles_deg_cable1": table["contact_angles_deg"][:, 0],
        "exact_tensions_cable1": table["exact_tensions"][:, 0],
        "at_3_iteration_equilibrium": None if table_3it is None else {
            "error_percent": table_3it["error_percent"],
            "max_subsegment": table_3it["max_subsegment"],
        },
    }


def _shapes_record(gravity, fig17, cable2, bends) -> dict[str, Any]:
    """The summary's tips and bends of Fig. 17, cable 2 at 5 N and gravity only."""
    return {
        "fig17": {
            "tensions": list(FIG17_TENSIONS),
            "tip_positions": {m: [fig17[t][m].tip_position for t in FIG17_TENSIONS]
                              for m in FRICTION_MODES},
            "tip_bend_deg": {m: [bends[t][m] for t in FIG17_TENSIONS] for m in FRICTION_MODES},
        },
        "cable2_5N": {m: {"tip_position": cable2[m].tip_position,
                          "tip_bend_deg": tip_bend_deg(cable2[m]),
                          "total_twist_deg": _twist_deg(cable2[m])}
                      for m in FRICTION_MODES},
        "gravity_only": {"tip_position": gravity.tip_position,
                         "disk_positions": gravity.disk_positions},
    }


def reproduce_statics(
    out_dir, *, robot: Robot | None = None, quick: bool = False, dpi: int = 150
) -> dict[str, Any]:
    """Reproduce the paper's static results into `out_dir` (created if needed).

    **Arguments:** `robot` (default `paper_robot()`, which the paper's numbers refer to); `quick`
    skips the solves with the paper's 3-iteration friction (one compilation less); `dpi` of the
    PNGs.

    **Returns:** the summary dict that is also written to `summary.json`; its `failures` lists
    every solve that did not converge (the job never raises on non-convergence).
    """
    t_start = time.perf_counter()
    robot = paper_robot() if robot is None else robot
    if robot.n_cables < 2:
        raise ValueError("the paper job needs a robot with at least 2 cables")
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    disk_radius = 1.24 * float(np.max(np.asarray(robot.hole_radius)))
    timings: dict[str, float] = {}
    solve = CaseSolver(robot)
    gravity, fig17, cable2 = _exact_friction_cases(solve, timings)

    # Table II at the 10 N loading equilibrium
    t0 = time.perf_counter()
    t10 = solve.tensions(0, 10.0)
    table = table2_errors(robot, fig17[10.0]["loading"], t10)
    timings["table2_s"] = time.perf_counter() - t0
    three_iteration, table_3it = None, None
    if not quick:
        t0 = time.perf_counter()
        three_iteration, table_3it = _three_iteration_cases(solve, fig17, t10)
        timings["three_iteration_solves_with_compile_s"] = time.perf_counter() - t0
    rows = table2_rows(table, table_3it)
    files = write_table2(out, rows)

    t0 = time.perf_counter()
    files.append(fig17_figure(out, robot, fig17, gravity, disk_radius, dpi))
    files.append(cable2_figure(out, robot, cable2, gravity, disk_radius, dpi))
    files.append(gravity_figure(out, robot, gravity, disk_radius, dpi))
    timings["figures_s"] = time.perf_counter() - t0

    bends = {t: {m: tip_bend_deg(s) for m, s in by.items()} for t, by in fig17.items()}
    checks = _checks(robot, gravity, fig17, cable2, table, bends)
    timings["total_s"] = time.perf_counter() - t_start
    summary = {
        "description": "cr_jax reproduction of Rone & Ben-Tzvi (2014) statics: Table II, "
                       "Fig. 17-style cable-1 shapes, cable 2 at 5 N, gravity only",
        "quick": quick,
        "versions": {"jax": jax.__version__, "numpy": np.__version__},
        "robot": robot.to_dict(),
        "units": UNITS,
        "friction_model": "exact limit of the friction fixed point (capstan law for loading) "
                          "unless friction_iterations is given",
        "table2": _table2_record(rows, table, table_3it),
        **_shapes_record(gravity, fig17, cable2, bends),
        "three_iteration_friction": three_iteration,
        "cases": solve.cases,
        "checks": checks,
        "failures": solve.failures,
        "all_success": not solve.failures,
        "timings_s": timings,
        "files": sorted(p.name for p in files) + ["summary.json", "report.md"],
    }
    summary = to_jsonable(summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    (out / "report.md").write_text(_report(summary))
    return summary


def _report(summary: dict[str, Any]) -> str:
    """`report.md`: Table II, the tip of every case, the checks and the timings."""
    lines = ["# cr_jax — paper statics reproduction", ""]
    lines.append("## Table II")
    lines.append("")
    lines.append("| Iter. | cr_jax (%) | paper (%) | ratio | subsegment |")
    lines.append("|---|---|---|---|---|")
    for r in summary["table2"]["rows"]:
        lines.append(f"| {r['iteration']} | {r['error_percent']:.4g} | "
                     f"{r['paper_error_percent']:.4g} | {r['ratio_to_paper']:.3f} | "
                     f"{r['max_subsegment']} |")
    lines += ["", "## Tip positions (mm, base frame: z0 along the robot, gravity along -x0)", ""]
    lines.append("| case | converged | solver steps | x | y | z | tip bend (deg) |")
    lines.append("|---|---|---|---|---|---|---|")
    for c in summary["cases"]:
        tip = c["tip_position"]
        xyz = " | ".join("nan" if v is None else f"{1e3 * v:.2f}" for v in tip)
        bend = "nan" if c["tip_bend_deg"] is None else f"{c['tip_bend_deg']:.2f}"
        lines.append(f"| {c['name']} | {c['success']} | {c['num_steps']} | {xyz} | {bend} |")
    lines += ["", "## Checks", ""]
    lines += [f"- {k}: {v}" for k, v in summary["checks"].items()]
    lines += ["", f"Failures: {summary['failures'] or 'none'}", "",
              "## Timings (s)", ""]
    lines += [f"- {k}: {v:.3f}" if isinstance(v, float) else f"- {k}: {v}"
              for k, v in summary["timings_s"].items()]
    return "\n".join(lines) + "\n"
