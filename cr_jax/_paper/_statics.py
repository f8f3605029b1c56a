"""Reproduction of the paper's static results (Rone & Ben-Tzvi 2014, Sections V-A and VI-B).

`reproduce_statics(out_dir)` writes:

- `table2.csv`, `table2.md` — Table II: the friction fixed-point error per iteration at the 10 N
  cable-1 loading equilibrium, beside the paper's values (the definition of docs/model.md:
  error_j = max_k |T_k^(j) - T_k*| / T_k* in %, T^(j) = `segment_tensions_iterated(..., j)` at the
  fixed equilibrium geometry, iteration 1 = constant tension, T* = the exact limit);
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

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._io import UNITS, solution_record, to_jsonable
from .._model import (
    Robot,
    cable_state,
    forward_kinematics,
    friction_sign,
    friction_tensions,
    paper_robot,
)
from .._plots import (
    draw_cables,
    draw_shape,
    fill_between_shapes,
    new_figure,
    save_figure,
    setup_axes,
)
from .._statics import StaticsSolution, solve_statics

#: Table II of the paper: maximum subsegment tension error (%) after iteration 1..9.
PAPER_TABLE2 = (33.47, 5.059, 0.5028, 3.788e-2, 2.338e-3, 1.241e-4, 5.867e-6, 2.524e-7, 1.049e-8)
#: The paper's subsegment of the largest error (all iterations): the last one.
PAPER_TABLE2_SUBSEGMENT = 8
FIG17_TENSIONS = (2.5, 5.0, 7.5, 10.0)
FRICTION_MODES = ("none", "loading", "unloading")



def tip_bend_deg(sol: StaticsSolution) -> float:
    """Signed bend of the tip disk's axis projected on the x-z plane, degrees (positive toward
    +x0), unwrapped along the disks so that a robot curled past 180° reads more than 180°."""
    r = np.asarray(sol.disk_rotations)
    angles = np.concatenate([[0.0], np.arctan2(r[:, 0, 2], r[:, 2, 2])])
    return float(np.degrees(np.unwrap(angles)[-1]))


def _twist_deg(sol: StaticsSolution) -> float:
    """Sum of the subsegment twists ε, degrees."""
    return float(np.degrees(np.sum(np.asarray(sol.q)[:, 2])))


# -- Table II ----------------------------------------------------------------------------------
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


def _table2_rows(ours: dict, ours_3it: dict | None) -> list[dict[str, Any]]:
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


def _write_table2(out: pathlib.Path, rows: list[dict[str, Any]]) -> list[pathlib.Path]:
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


# -- figures ------------------------------------------------------------------------------------
def _fig17(out, robot, shapes, gravity, disk_radius, dpi):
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


def _fig_cable2(out, robot, by_mode, gravity, disk_radius, dpi):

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


def _fig_gravity(out, robot, gravity, disk_radius, dpi):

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


# -- the job ------------------------------------------------------------------------------------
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
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    robot = paper_robot() if robot is None else robot
    if robot.n_cables < 2:
        raise ValueError("the paper job needs a robot with at least 2 cables")
    n_cables = robot.n_cables
    disk_radius = 1.24 * float(np.max(np.asarray(robot.hole_radius)))
    timings: dict[str, float] = {}
    cases: list[dict[str, Any]] = []
    failures: list[str] = []
    solve_times: list[float] = []

    def tensions_for(cable: int, value: float) -> np.ndarray:
        t = np.zeros(n_cables)
        t[cable] = value
        return t

    def solve(name, tensions, friction, friction_iterations=None):
        t0 = time.perf_counter()
        sol = solve_statics(robot, tensions, friction=friction,
                            friction_iterations=friction_iterations, throw=False)
        sol = jax.block_until_ready(sol)
        dt = time.perf_counter() - t0
        rec = {"name": name, "tensions": np.asarray(tensions), "friction": friction,
               "friction_iterations": friction_iterations, "solve_time_s": dt,
               "tip_bend_deg": tip_bend_deg(sol),
               "total_twist_deg": _twist_deg(sol),
               **solution_record(sol)}
        cases.append(to_jsonable(rec))
        if not rec["converged"]:
            failures.append(f"{name}: {rec['message']} (residual {rec['residual']:.3e} N m, "
                            f"{rec['iterations']} solver steps)")
        return sol, dt

    # 1. gravity only; the first call compiles the solver
    gravity, dt = solve("gravity_only", np.zeros(n_cables), "loading")
    timings["first_solve_with_compile_s"] = dt

    # 2. cable 1 at 2.5..10 N, three friction modes (Fig. 17)
    fig17: dict[float, dict[str, StaticsSolution]] = {}
    for tension in FIG17_TENSIONS:
        fig17[tension] = {}
        for mode in FRICTION_MODES:
            sol, dt = solve(f"cable1_{tension:g}N_{mode}", tensions_for(0, tension), mode)
            fig17[tension][mode] = sol
            solve_times.append(dt)

    # 3. cable 2 at 5 N
    cable2 = {}
    for mode in FRICTION_MODES:
        sol, dt = solve(f"cable2_5N_{mode}", tensions_for(1, 5.0), mode)
        cable2[mode] = sol
        solve_times.append(dt)
    timings["compiled_solve_mean_s"] = float(np.mean(solve_times))
    timings["compiled_solve_max_s"] = float(np.max(solve_times))
    timings["n_solves_exact_friction"] = 1 + len(solve_times)

    # 4. Table II at the 10 N loading equilibrium
    t0 = time.perf_counter()
    t10 = tensions_for(0, 10.0)
    table = table2_errors(robot, fig17[10.0]["loading"], t10)
    timings["table2_s"] = time.perf_counter() - t0

    # 5. (full job) the paper's own 3-iteration friction: equilibria and Table II there
    table_3it = None
    three_iteration: dict[str, Any] | None = None
    if not quick:
        t0 = time.perf_counter()
        three_iteration = {"tip_difference_to_exact_mm": {}}
        for tension in FIG17_TENSIONS:
            for mode in ("loading", "unloading"):
                sol, _ = solve(f"cable1_{tension:g}N_{mode}_3iter", tensions_for(0, tension),
                               mode, friction_iterations=3)
                diff = 1e3 * np.linalg.norm(np.asarray(sol.tip_position)
                                            - np.asarray(fig17[tension][mode].tip_position))
                three_iteration["tip_difference_to_exact_mm"][f"{tension:g}N_{mode}"] = float(diff)
                if tension == 10.0 and mode == "loading":
                    table_3it = table2_errors(robot, sol, t10)
        timings["three_iteration_solves_with_compile_s"] = time.perf_counter() - t0

    rows = _table2_rows(table, table_3it)
    files = _write_table2(out, rows)

    # 6. figures
    t0 = time.perf_counter()
    files.append(_fig17(out, robot, fig17, gravity, disk_radius, dpi))
    files.append(_fig_cable2(out, robot, cable2, gravity, disk_radius, dpi))
    files.append(_fig_gravity(out, robot, gravity, disk_radius, dpi))
    timings["figures_s"] = time.perf_counter() - t0

    # 7. consistency checks (physics, not fits)
    bends = {t: {m: tip_bend_deg(s) for m, s in by.items()} for t, by in fig17.items()}
    errs = table["error_percent"]
    checks = {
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
        "table2": {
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
        },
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
        "three_iteration_friction": three_iteration,
        "cases": cases,
        "checks": checks,
        "failures": failures,
        "all_converged": not failures,
        "timings_s": timings,
        "files": sorted(p.name for p in files) + ["summary.json", "report.md"],
    }
    summary = to_jsonable(summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    (out / "report.md").write_text(_report(summary))
    return summary


def _report(summary: dict[str, Any]) -> str:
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
        lines.append(f"| {c['name']} | {c['converged']} | {c['iterations']} | {xyz} | {bend} |")
    lines += ["", "## Checks", ""]
    lines += [f"- {k}: {v}" for k, v in summary["checks"].items()]
    lines += ["", f"Failures: {summary['failures'] or 'none'}", "",
              "## Timings (s)", ""]
    lines += [f"- {k}: {v:.3f}" if isinstance(v, float) else f"- {k}: {v}"
              for k, v in summary["timings_s"].items()]
    return "\n".join(lines) + "\n"
