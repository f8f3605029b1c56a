"""`cr-jax statics`: the static equilibrium for given cable tensions.

    cr-jax statics --tensions T1 T2 T3 [--friction none|loading|unloading]
                   [--friction-iterations K] [--robot FILE] [--max-steps N] [--json] [--plot FILE]

Prints a summary (or with `--json` one JSON object with the full solution, SI units, base
frame); exit code 3 when the solver does not converge (the solution is still printed, with
`converged: false`).
"""

from __future__ import annotations

import argparse
import pathlib

import numpy as np

from .._io import UNITS, solution_record
from .._plots import save_figure, shape_figure
from .._statics import StaticsSolution, solve_statics
from ._common import (
    PLOT_SUFFIXES,
    add_friction_iterations_argument,
    add_robot_argument,
    check_at_least,
    exit_code,
    friction_iterations_from_args,
    optional_output_path,
    parse_tensions,
    print_json,
    robot_from_args,
    write_or_fail,
)

HELP = "static equilibrium for given cable tensions"


def configure(p: argparse.ArgumentParser) -> None:
    """Add the `statics` arguments to a parser."""
    p.add_argument("--tensions", metavar="T", type=float, nargs="+", required=True,
                   help="applied tension of each cable at the base, N (one per cable)")
    p.add_argument(
        "--friction", choices=("none", "loading", "unloading"), default="loading",
        help="cable-disk friction bound: loading (s = -1, tension falls toward the tip; default), "
             "unloading (s = +1) or none",
    )
    add_friction_iterations_argument(p)
    add_robot_argument(p)
    p.add_argument("--max-steps", metavar="N", type=int, default=None,
                   help="solver step limit (default: solve_statics' default; the limit is a "
                        "traced value, so another one does not recompile the solver)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object with the full solution instead of a summary")
    p.add_argument("--plot", metavar="FILE", default=None,
                   help="write the shape (x-z side view and y-z top view) to this file (.png, .pdf "
                        "or .svg)")


def friction_label(friction: str, k: int | None) -> str:
    """How the friction model is printed: its bound and the exact limit or K iterations."""
    if friction == "none":
        return "none"
    return f"{friction} ({'exact limit' if k is None else f'{k} fixed-point iterations'})"


def _save_plot(path: pathlib.Path, robot, sol: StaticsSolution, tensions, title: str) -> None:
    pulled = [j for j, t in enumerate(tensions) if t > 0] or None
    fig = shape_figure(
        [{"positions": sol.disk_positions, "rotations": sol.disk_rotations,
          "label": "equilibrium", "color": "tab:blue"}],
        robot=robot, cables=pulled, title=title,
    )
    save_figure(fig, path)


def _print_summary(info, robot, sol, record, tensions, friction_text, plot) -> None:
    tip = 1e3 * np.asarray(sol.tip_position)
    print(f"robot: {info['source']} ({robot.n_disks} disks, {robot.n_cables} cables)")
    print(f"tensions: {', '.join(f'{t:g}' for t in tensions)} N; friction: {friction_text}")
    print(f"tip position: x = {tip[0]:.3f} mm, y = {tip[1]:.3f} mm, z = {tip[2]:.3f} mm "
          "(base frame: z0 along the robot, gravity along -x0)")
    verdict = "yes" if record["converged"] else f"NO ({record['message']})"
    res = record["residual"]
    res_text = "nan" if res is None else f"{res:.3e}"
    reached = record["load_fraction"]
    stopped = "" if reached == 1 else f"; reached {reached:.4g} of the applied load"
    print(f"converged: {verdict}; {record['iterations']} solver steps, residual {res_text} N m"
          f"{stopped}")
    if plot is not None:
        print(f"plot: {plot}")


def run(args) -> int:
    """Run `cr-jax statics`; returns the exit code (0 ok, 3 not converged)."""
    robot, info = robot_from_args(args)
    tensions = parse_tensions(robot, args.tensions)
    friction, k = args.friction, friction_iterations_from_args(args)
    options = {}
    if args.max_steps is not None:
        check_at_least("--max-steps", args.max_steps, 1)
        options["max_steps"] = args.max_steps
    plot = optional_output_path("--plot", args.plot, PLOT_SUFFIXES)

    sol = solve_statics(robot, tensions, friction=friction, friction_iterations=k,
                        throw=False, **options)
    record = solution_record(sol)
    friction_text = friction_label(friction, k)
    if plot is not None:
        title = f"tensions {', '.join(f'{t:g}' for t in tensions)} N; friction {friction_text}"
        write_or_fail("--plot", plot, lambda: _save_plot(plot, robot, sol, tensions, title))
    if args.json:
        print_json({"command": "statics", "robot": info, "tensions": tensions,
                    "friction": friction, "friction_iterations": k, **record, "units": UNITS,
                    "plot": None if plot is None else str(plot)})
    else:
        _print_summary(info, robot, sol, record, tensions, friction_text, plot)
    return exit_code(None if record["converged"]
                     else f"statics did not converge: {record['message']}")
