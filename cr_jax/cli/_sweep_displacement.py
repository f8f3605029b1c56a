"""`cr-jax sweep --displacement`: static equilibria along a sweep of one cable's base
displacement (position-controlled motors), the tensions solved for.

    cr-jax sweep --displacement --cable J --from D0 --to D1 --steps K [--units m|mm]
                 [--pretension T] [--displacements D1 ... DC] [--friction loading|unloading|none]
                 [--friction-iterations K] [--robot FILE] --out sweep.csv [--plot FILE] [--json]

The conventions of the tension sweep (`_sweep.py`), in displacements: --from/--to and
--displacements (the other cables, held) in --units, the friction bound of the sweep's
direction by default (pulling in is loading). Each equilibrium is solved independently from
the straight robot (`sweep_statics` of `Displacements`). The CSV has the columns of the tension
sweep with `D{j}_<units>` before the tensions `T{j}_N` (solved for) and `slack{j}` after
them, so it is still a measurement file. Exit code 3 when some equilibria did not converge.
"""

from __future__ import annotations

import numpy as np

from .._inputs import Displacements
from .._io import write_sweep_csv
from .._plots import save_figure, sweep_figure
from .._workflows import sweep_statics
from ._common import exit_code, print_json, write_or_fail
from ._statics import DISPLACEMENT_UNITS, check_pretension


def check_displacement_options(args, robot) -> None:
    """The options of a displacement sweep that the tension sweep's checks do not cover."""
    if args.dynamics is not None:
        raise ValueError("--displacement sweeps are static: --dynamics is not allowed with it")
    if args.tensions is not None:
        raise ValueError("--tensions is for a tension sweep; with --displacement hold the other "
                         "cables with --displacements")
    if args.friction == "cycle":
        raise ValueError("--friction cycle is for a tension sweep; with --displacement use "
                         "loading, unloading or none")
    check_pretension(args.pretension)
    if args.displacements is not None and len(args.displacements) != robot.n_cables:
        raise ValueError(f"--displacements: expected {robot.n_cables} values (one per cable of "
                         f"the robot), got {len(args.displacements)}")


def displacement_path(args, robot) -> np.ndarray:
    """Displacements (steps, C) m: --cable from --from to --to, the others at
    --displacements (default 0), all given in --units."""
    unit = DISPLACEMENT_UNITS[args.units]
    base = np.zeros(robot.n_cables) if args.displacements is None else np.asarray(
        args.displacements, dtype=float)
    path = np.tile(base, (args.steps, 1))
    path[:, args.cable - 1] = np.linspace(args.start, args.stop, args.steps)
    return path * unit


def run_displacement(args, robot, info, k, out, plot) -> int:
    """`cr-jax sweep --displacement`: the CSV, the plot and the summary of the sweep."""
    inputs = Displacements(displacement_path(args, robot), pretension=args.pretension)
    result = sweep_statics(robot, inputs, friction_bound=args.friction, friction_iterations=k,
                           throw=False)
    units = args.units
    comment = (f"cr-jax sweep --displacement: robot {info['source']}, cable {args.cable} "
               f"displaced from {args.start:g} to {args.stop:g} {units} in {args.steps} steps, "
               f"pre-tension {args.pretension or 0:g} N, friction {args.friction}"
               + ("" if k is None else f" ({k} fixed-point iterations)")
               + "; D = base displacement (pulled in > 0), T = the tension solved for; base "
                 "frame: z0 along the straight robot, gravity along -x0")
    write_or_fail("--out", out, lambda: write_sweep_csv(result, out, comment,
                                                        displacement_unit=units))
    if plot is not None:
        figure = sweep_figure(result, args.cable, title=f"cable {args.cable} displaced, "
                                                        f"friction {args.friction}")
        write_or_fail("--plot", plot, lambda: save_figure(figure, plot))
    conv = np.asarray(result.success)
    slack = np.asarray(result.slack)
    if args.json:
        print_json({
            "command": "sweep", "mode": "displacement", "robot": info, "cable": args.cable,
            "from": args.start, "to": args.stop, "units": units, "steps": args.steps,
            "pretension_N": args.pretension or 0.0, "friction": args.friction,
            "friction_iterations": k, "equilibria": len(result), "success": int(conv.sum()),
            "max_residual": float(np.max(np.asarray(result.residual))),
            "max_tension_N": float(np.max(np.asarray(result.tensions))),
            "slack_rows": slack.sum(axis=0).tolist(), "out": str(out),
            "plot": None if plot is None else str(plot),
        })
    else:
        tip = 1e3 * np.asarray(result.tip_position)[-1]
        print(f"robot: {info['source']} ({robot.n_disks} disks, {robot.n_cables} cables)")
        print(f"displaced cable {args.cable} from {args.start:g} to {args.stop:g} {units}, "
              f"friction {args.friction}: {len(result)} equilibria, {int(conv.sum())} converged")
        slack_last = ", ".join(str(int(j) + 1) for j in np.flatnonzero(slack[-1])) or "none"
        print(f"last: tensions {', '.join(f'{t:.4g}' for t in np.asarray(result.tensions)[-1])}"
              f" N, slack cables {slack_last}; tip x "
              f"= {tip[0]:.3f} mm, y = {tip[1]:.3f} mm, z = {tip[2]:.3f} mm")
        print(f"csv: {out}" + ("" if plot is None else f"; plot: {plot}"))
    failed = int((~conv).sum())
    return exit_code(f"{failed} of {len(result)} equilibria did not converge (rows with "
                     "success=false)" if failed else None)
