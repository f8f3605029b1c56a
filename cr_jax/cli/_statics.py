"""`cr-jax statics`: the static equilibrium for given cable tensions or base displacements.

    cr-jax statics --tensions T1 T2 T3 [--friction none|loading|unloading]
                   [--friction-iterations K] [--robot FILE] [--max-steps N] [--json] [--plot FILE]
    cr-jax statics --displacements D1 D2 D3 [--units m|mm] [--pretension T] [...the same]

With `--displacements` (how far each cable is pulled in at the base; the robot file's
`tendon_stiffness` says how much the cables stretch, default inextensible) the tensions are
solved for too and printed with the slack cables (JSON: `displacements` in m, `tensions`,
`slack`, `elongation` in m, `gap` in m).

Prints a summary (or with `--json` one JSON object with the full solution, SI units, base
frame); exit code 3 when the solver does not converge (the solution is still printed, with
`converged: false`).
"""

from __future__ import annotations

import argparse
import math
import pathlib

import numpy as np

from .._inputs import Displacements
from .._io import UNITS, solution_record
from .._plots import save_figure, shape_figure
from .._statics import StaticsSolution, StaticsSolver, solve_statics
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

HELP = "static equilibrium for given cable tensions or displacements"
#: `--units` of `--displacements`: metres per unit.
DISPLACEMENT_UNITS = {"m": 1.0, "mm": 1e-3}


def add_displacement_options(p: argparse.ArgumentParser) -> None:
    """`--units` and `--pretension`, the options of `--displacements` (statics, simulate)."""
    p.add_argument("--units", choices=tuple(DISPLACEMENT_UNITS), default="m",
                   help="unit of --displacements (default m)")
    p.add_argument("--pretension", metavar="T", type=float, default=None,
                   help="with --displacements: the tension of every cable at the straight "
                        "robot at zero displacement, N (default 0)")


def configure(p: argparse.ArgumentParser) -> None:
    """Add the `statics` arguments to a parser."""
    inputs = p.add_mutually_exclusive_group(required=True)
    inputs.add_argument("--tensions", metavar="T", type=float, nargs="+",
                        help="applied tension of each cable at the base, N (one per cable)")
    inputs.add_argument("--displacements", metavar="D", type=float, nargs="+",
                        help="how far each cable is pulled in at the base (one per cable; "
                             "negative = paid out), in --units; the tensions are solved for")
    add_displacement_options(p)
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
    verdict = "yes" if record["success"] else f"NO ({record['message']})"
    res = record["residual"]
    res_text = "nan" if res is None else f"{res:.3e}"
    reached = record["load_fraction"]
    stopped = "" if reached == 1 else f"; reached {reached:.4g} of the applied load"
    print(f"converged: {verdict}; {record['num_steps']} solver steps, residual {res_text} N m"
          f"{stopped}")
    if plot is not None:
        print(f"plot: {plot}")


def check_pretension(value: float | None) -> None:
    """`--pretension`: None or a finite number >= 0 N (a one-line `ValueError`)."""
    if value is not None and not (math.isfinite(value) and value >= 0):
        raise ValueError(f"--pretension must be a finite number >= 0 N, got {value}")


def _displacement_solve(args, robot, friction, k, options):
    """The displacement solve of `run`: (solution, tensions (C,), extra JSON fields)."""
    check_pretension(args.pretension)
    d = np.asarray(args.displacements, dtype=float) * DISPLACEMENT_UNITS[args.units]
    solver = StaticsSolver(**options)
    sol = solve_statics(robot, Displacements(d, pretension=args.pretension),
                        friction_bound=friction, friction_iterations=k, solver=solver,
                        throw=False)
    tensions = np.asarray(sol.tensions)
    extra = {"displacements": d, "pretension": args.pretension or 0.0, "tensions": tensions,
             "slack": np.asarray(sol.slack).tolist(), "elongation": sol.elongation,
             "gap": sol.gap, "units": {**UNITS, "displacements": "m", "pretension": "N",
                                       "elongation": "m", "gap": "m (spare unstretched length)"}}
    return sol, tensions, extra


def run(args) -> int:
    """Run `cr-jax statics`; returns the exit code (0 ok, 3 not converged)."""
    robot, info = robot_from_args(args)
    if args.displacements is None and args.pretension is not None:
        raise ValueError("--pretension needs --displacements")
    friction, k = args.friction, friction_iterations_from_args(args)
    options = {}
    if args.max_steps is not None:
        check_at_least("--max-steps", args.max_steps, 1)
        options["max_steps"] = args.max_steps
    plot = optional_output_path("--plot", args.plot, PLOT_SUFFIXES)

    if args.displacements is None:
        tensions = parse_tensions(robot, args.tensions)
        sol = solve_statics(robot, tensions, friction_bound=friction, friction_iterations=k,
                            solver=StaticsSolver(**options), throw=False)
        extra = {"tensions": tensions}
    else:
        sol, tensions, extra = _displacement_solve(args, robot, friction, k, options)
    record = solution_record(sol)
    friction_text = friction_label(friction, k)
    if plot is not None:
        title = f"tensions {', '.join(f'{t:g}' for t in tensions)} N; friction {friction_text}"
        write_or_fail("--plot", plot, lambda: _save_plot(plot, robot, sol, tensions, title))
    if args.json:
        units = extra.pop("units", UNITS)
        print_json({"command": "statics", "robot": info, **extra,
                    "friction": friction, "friction_iterations": k, **record, "units": units,
                    "plot": None if plot is None else str(plot)})
    else:
        if args.displacements is not None:
            slack = [j + 1 for j, s in enumerate(extra["slack"]) if s]
            print(f"displacements: {', '.join(f'{d:g}' for d in args.displacements)} "
                  f"{args.units}; slack cables: {', '.join(map(str, slack)) or 'none'}")
        _print_summary(info, robot, sol, record, tensions, friction_text, plot)
    return exit_code(None if record["success"]
                     else f"statics did not converge: {record['message']}")
