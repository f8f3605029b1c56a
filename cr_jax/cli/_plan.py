"""`cr-jax plan`: tensions that keep the tip on a path despite friction (`plan_path`).

    cr-jax plan (--circle R | --target FILE.csv) [--rows K] [--out-and-back] [--units mm|m]
                [--memoryless] [--compare] [--max-tension N] [--tolerance MM] [--robot FILE]
                [--out FILE.csv] [--json]

The target is the tip's x and y in the base frame: a circle of radius R about the tip at rest
under zero tensions (K rows, one turn counter-clockwise from angle 0; `--out-and-back` adds
the same turn back), or the rows of a CSV file with two columns x, y (a header line is
allowed). The plan is compensated for friction's memory (through the statics with friction
history) unless `--memoryless`; `--compare` plans both and prints the hysteresis error the
compensation removes. `--out` writes one row per path point: the target, the planned
tensions, the replayed tip and its error. Exit code 3 when a row is off target.
"""

from __future__ import annotations

import argparse
import math
import pathlib

import numpy as np

from .._control import PathOptions, plan_path
from .._statics import solve_statics
from ._common import (
    add_robot_argument,
    check_at_least,
    exit_code,
    optional_output_path,
    print_json,
    robot_from_args,
    write_or_fail,
)

HELP = "plan the tensions that keep the tip on a path, compensating friction's hysteresis"
UNITS = {"mm": 1e-3, "m": 1.0}


def configure(p: argparse.ArgumentParser) -> None:
    """Add the `plan` arguments to a parser."""
    target = p.add_mutually_exclusive_group(required=True)
    target.add_argument("--circle", type=float, metavar="R",
                        help="a circle of radius R (in --units) about the tip at rest")
    target.add_argument("--target", metavar="FILE.csv",
                        help="the path: a CSV file with two columns, tip x and y (in --units)")
    p.add_argument("--rows", type=int, default=48, metavar="K",
                   help="points of the circle's turn (default 48)")
    p.add_argument("--out-and-back", action="store_true",
                   help="follow the circle's turn and then the same turn back")
    p.add_argument("--units", choices=sorted(UNITS), default="mm",
                   help="units of --circle, --target and the printed errors (default mm)")
    p.add_argument("--memoryless", action="store_true",
                   help="plan point by point on the frictionless robot (no compensation)")
    p.add_argument("--compare", action="store_true",
                   help="also make the memoryless plan and print its error")
    p.add_argument("--max-tension", type=float, default=20.0, metavar="N",
                   help="upper bound of every tension, N (default 20)")
    p.add_argument("--tolerance", type=float, default=0.01, metavar="MM",
                   help="a row is on target within this distance, mm (default 0.01)")
    add_robot_argument(p)
    p.add_argument("--out", metavar="FILE.csv", help="write the plan, one row per path point")
    p.add_argument("--json", action="store_true", help="print a JSON record instead of text")


def _circle(robot, radius: float, rows: int, back: bool) -> np.ndarray:
    check_at_least("--rows", rows, 3)
    if not (math.isfinite(radius) and radius > 0):
        raise ValueError(f"--circle must be a radius > 0, got {radius}")
    rest = solve_statics(robot, np.zeros(robot.n_cables), friction_bound="none")
    centre = np.asarray(rest.tip_position)[:2]
    theta = np.linspace(0.0, 2.0 * np.pi, rows + 1)[1:]
    turn = centre + radius * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    return np.concatenate([turn, turn[::-1][1:]]) if back else turn


def _read_target(path: str, scale: float) -> np.ndarray:
    file = pathlib.Path(path)
    try:
        lines = file.read_text().splitlines()
    except OSError as err:
        raise ValueError(f"--target: cannot read {file}: {err.strerror or err}") from err
    rows = []
    for k, line in enumerate(lines, 1):
        cells = [c.strip() for c in line.split(",")]
        if not line.strip() or (k == 1 and not _numbers(cells)):
            continue  # a blank line or the header
        if len(cells) != 2 or not _numbers(cells):
            raise ValueError(f"--target: {file} line {k}: expected two numbers x, y, got "
                             f"{line.strip()!r}")
        rows.append([float(c) for c in cells])
    if not rows:
        raise ValueError(f"--target: {file} has no rows")
    return scale * np.asarray(rows)


def _numbers(cells) -> bool:
    try:
        return all(math.isfinite(float(c)) for c in cells)
    except ValueError:
        return False


def _write_plan(path: pathlib.Path, plan, scale: float, unit: str) -> None:
    c = plan.tensions.shape[1]
    header = ([f"target_x_{unit}", f"target_y_{unit}"] + [f"T{j + 1}_N" for j in range(c)]
              + [f"tip_{a}_{unit}" for a in "xyz"] + [f"tip_error_{unit}", "status"])
    table = np.column_stack([plan.target / scale, plan.tensions, plan.tip_position / scale,
                             plan.tip_error / scale, plan.row_status])
    np.savetxt(path, table, delimiter=",", header=",".join(header), comments="", fmt="%.10g")


def run(args) -> int:
    """Run `cr-jax plan`; returns the exit code (0 ok, 3 a row off target)."""
    robot, info = robot_from_args(args)
    scale = UNITS[args.units]
    out = optional_output_path("--out", args.out, (".csv",))
    if not (math.isfinite(args.tolerance) and args.tolerance > 0):
        raise ValueError(f"--tolerance must be > 0 mm, got {args.tolerance}")
    options = PathOptions(tolerance=1e-3 * args.tolerance, max_tension=args.max_tension)
    target = (_circle(robot, scale * args.circle, args.rows, args.out_and_back)
              if args.target is None else _read_target(args.target, scale))
    plan = plan_path(robot, target, compensate=not args.memoryless, options=options)
    other = (plan_path(robot, target, compensate=args.memoryless, options=options)
             if args.compare else None)
    if out is not None:
        write_or_fail("--out", out, lambda: _write_plan(out, plan, scale, args.units))
    record = {"command": "plan", "robot": info, "rows": int(target.shape[0]),
              "compensated": plan.compensated, "success": plan.success,
              "message": plan.message, f"max_error_{args.units}": plan.max_error / scale,
              "out": None if out is None else str(out)}
    if other is not None:
        record[f"other_plan_max_error_{args.units}"] = other.max_error / scale
    if args.json:
        print_json(record)
    else:
        kind = "compensated for friction's memory" if plan.compensated else "memoryless"
        print(f"robot: {info['source']}; {target.shape[0]} path points; plan {kind}")
        print(f"replayed through the statics with friction history: {plan.message}")
        if other is not None:
            print(f"the {'memoryless' if plan.compensated else 'compensated'} plan's largest "
                  f"tip error: {other.max_error / scale:.4g} {args.units}")
        if out is not None:
            print(f"plan: {out}")
    return exit_code(None if plan.success else plan.message)
