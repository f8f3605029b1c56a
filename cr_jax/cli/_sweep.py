"""`cr-jax sweep`: static equilibria (or step responses) along a tension sweep of one cable.

    cr-jax sweep --cable J --from T0 --to T1 --steps K [--friction loading|unloading|none|cycle]
                 [--friction-iterations K] [--tensions T1 ... TC] [--robot FILE]
                 [--dynamics DURATION [--rtol R] [--sample-rate HZ] [--no-damping]
                  [--chunk-size B]]
                 --out sweep.csv [--plot FILE] [--json]
    cr-jax sweep --displacement --cable J --from D0 --to D1 --steps K [--units m|mm]
                 [--pretension T] [--displacements D1 ... DC] [...the same]

The CSV has one row per equilibrium (tensions, friction, tip and disk positions in m, residual,
converged). `--friction cycle` loads up to --to and unloads back (the hysteresis loop). Without
`--friction`, a static sweep takes the branch of its direction: loading when the tension
increases (--to > --from), unloading when it decreases; an explicit bound against the direction
(loading on a decreasing sweep, unloading on an increasing one) is computed as asked, with a
one-line warning. With
`--dynamics DURATION` the sweep is dynamic: for each tension a step from the zero-tension
equilibrium, simulated for DURATION s (all profiles in one batched `simulate`); the CSV
then has one row per profile (tensions, final tip position, peak tip displacement, steps,
status). Rows that did not converge (or integrations that failed) give exit code 3. With
`--displacement` the swept input is the cable's base displacement and the tensions are solved
for (`_sweep_displacement.py`).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from .._batching import Batching
from .._dynamics import DEFAULT_CHUNK, Integrator, simulate
from .._io import write_dynamics_csv, write_sweep_csv
from .._model import ModelOptions
from .._plots import dynamics_sweep_figure, save_figure, sweep_figure
from .._workflows import continuation, cycle_path, loop_area, tension_path, tip_bend_angles
from ._common import (
    PLOT_SUFFIXES,
    add_friction_iterations_argument,
    add_robot_argument,
    check_at_least,
    check_rtol,
    check_sample_rate,
    distinct_outputs,
    exit_code,
    friction_iterations_from_args,
    optional_output_path,
    output_path,
    parse_tensions,
    print_json,
    robot_from_args,
    warn,
    write_or_fail,
)
from ._statics import DISPLACEMENT_UNITS
from ._sweep_displacement import check_displacement_options, run_displacement

HELP = "static equilibria along a tension sweep of one cable (with hysteresis cycle)"
MAX_STEPS = 1_000_000
#: At most this many output samples per profile of a dynamic sweep.
MAX_SAMPLES = 1_000_000
FRAME = "base frame: z0 along the straight robot, gravity along -x0"


def configure(p: argparse.ArgumentParser) -> None:
    """Add the `sweep` arguments to a parser."""
    p.add_argument("--cable", type=int, required=True, help="cable to sweep (1-based)")
    p.add_argument("--from", dest="start", metavar="T0", type=float, default=0.0,
                   help="first tension of the swept cable, N (default 0; with --displacement "
                        "its displacement, in --units)")
    p.add_argument("--to", dest="stop", metavar="T1", type=float, required=True,
                   help="last (turning, for cycle) tension of the swept cable, N (with "
                        "--displacement its displacement, in --units)")
    p.add_argument("--steps", type=int, default=100,
                   help="equilibria from --from to --to (a cycle has twice as many)")
    p.add_argument("--friction", choices=("loading", "unloading", "none", "cycle"),
                   default=None,
                   help="friction bound: loading (s = -1), unloading (s = +1), none, or cycle = "
                        "loading on the way up, then unloading on the way back down (the "
                        "hysteresis loop); default: the branch of the sweep's direction, "
                        "loading if --to >= --from, else unloading (with --dynamics: loading)")
    add_friction_iterations_argument(p)
    p.add_argument("--tensions", metavar="T", type=float, nargs="+", default=None,
                   help="tensions of all cables, N, held during the sweep (the swept cable's "
                        "entry is ignored); default 0")
    add_robot_argument(p)
    p.add_argument("--out", metavar="FILE", required=True,
                   help="CSV with one row per equilibrium (tensions, friction, tip and disk "
                        "positions in m, residual, converged)")
    p.add_argument("--plot", metavar="FILE", default=None,
                   help="plot of tip x0/z0 and tip bend angle against the tension (PNG/PDF/SVG)")
    p.add_argument("--json", action="store_true", help="print a JSON summary instead of text")
    m = p.add_argument_group("displacement sweep")
    m.add_argument("--displacement", action="store_true",
                   help="sweep the base displacement of --cable instead of its tension "
                        "(position-controlled motors; --from/--to in --units, pulled in > 0); "
                        "the tensions are solved for (static equilibria only)")
    m.add_argument("--displacements", metavar="D", type=float, nargs="+", default=None,
                   help="with --displacement: displacements of all cables, in --units, held "
                        "during the sweep (the swept cable's entry is ignored); default 0")
    m.add_argument("--units", choices=tuple(DISPLACEMENT_UNITS), default=None,
                   help="with --displacement: unit of --from, --to and --displacements, and of "
                        "the CSV's D columns (default m)")
    m.add_argument("--pretension", metavar="T", type=float, default=None,
                   help="with --displacement: the tension of every cable at the straight robot "
                        "at zero displacement, N (default 0)")
    d = p.add_argument_group("dynamic sweep")
    d.add_argument("--dynamics", metavar="DURATION", type=float, default=None,
                   help="simulate, for each tension, a step from the zero-tension equilibrium for "
                        "DURATION s (one batched simulation) instead of static equilibria; "
                        "--friction loading (default) then means the dynamic belt friction, "
                        "none frictionless")
    d.add_argument("--rtol", type=float, default=1e-6,
                   help="relative tolerance of the time integration (default 1e-6)")
    d.add_argument("--sample-rate", metavar="HZ", type=float, default=1000.0,
                   help="output samples per second, for the peak displacement (default 1000)")
    d.add_argument("--no-damping", action="store_true", help="no structural damping")
    d.add_argument("--chunk-size", metavar="B", type=int, default=None,
                   help="profiles per vectorised call (default: all, at most 32)")


def _check_sweep(args, robot) -> None:
    c = robot.n_cables
    if not 1 <= args.cable <= c:
        raise ValueError(f"--cable must be in 1..{c} (the robot has {c} cables), got "
                         f"{args.cable}")
    check_at_least("--steps", args.steps, 2)
    if args.steps > MAX_STEPS:
        raise ValueError(f"--steps must be <= {MAX_STEPS}, got {args.steps}")
    if args.displacement:
        check_displacement_options(args, robot)
        for name, v in (("--from", args.start), ("--to", args.stop)):
            if not math.isfinite(v):
                raise ValueError(f"{name} must be a finite displacement, got {v}")
        return
    for name in ("--displacements", "--units", "--pretension"):
        if getattr(args, name[2:]) is not None:
            raise ValueError(f"{name} needs --displacement")
    for name, v in (("--from", args.start), ("--to", args.stop)):
        if not math.isfinite(v) or v < 0:
            raise ValueError(f"{name} must be a finite tension >= 0 N, got {v}")
    if args.friction == "cycle" and not args.stop > args.start:
        raise ValueError(f"--friction cycle needs --to > --from, got {args.start} and "
                         f"{args.stop}")


def _friction_of_direction(args) -> tuple[str, str | None]:
    """The `--friction` bound and a warning (or None): the bound given, with a warning when it
    runs against the direction of the tension, else that of the direction (loading for
    --to >= --from, else unloading)."""
    branch = "unloading" if args.stop < args.start else "loading"
    if args.dynamics is not None:  # each profile is a step from zero: no direction
        return args.friction or "loading", None
    if args.friction is None:
        return branch, None
    if args.friction in ("loading", "unloading") and args.friction != branch \
            and args.stop != args.start:
        direction = "decreasing" if branch == "unloading" else "increasing"
        return args.friction, (
            f"--friction {args.friction} on a {direction} sweep (--from {args.start:g} --to "
            f"{args.stop:g}): a {direction} tension is the {branch} branch; computing the "
            f"{args.friction} branch as asked (leave out --friction to follow the direction)")
    return args.friction, None


def run(args) -> int:
    """Run `cr-jax sweep`; returns the exit code (0 ok, 3 some equilibria did not converge)."""
    robot, info = robot_from_args(args)
    args.friction, against_direction = _friction_of_direction(args)
    _check_sweep(args, robot)
    k = friction_iterations_from_args(args)
    base = None if args.tensions is None else parse_tensions(robot, args.tensions)
    out = output_path("--out", args.out)
    plot = optional_output_path("--plot", args.plot, PLOT_SUFFIXES)
    distinct_outputs(out=out, plot=plot)
    if against_direction is not None:
        warn(against_direction)
    if args.displacement:
        args.units = args.units or "m"
        return run_displacement(args, robot, info, k, out, plot)
    if args.dynamics is not None:
        return _run_dynamic(args, robot, info, base, k, out, plot)

    if args.friction == "cycle":
        path, friction = cycle_path(robot, args.cable, args.start, args.stop, args.steps, base)
    else:
        path = tension_path(robot, args.cable, args.start, args.stop, args.steps, base)
        friction = args.friction
    result = continuation(robot, path, friction_bound=friction, friction_iterations=k)
    comment = (f"cr-jax sweep: robot {info['source']}, cable {args.cable} from {args.start:g} "
               f"to {args.stop:g} N in {args.steps} steps, friction {args.friction}"
               + ("" if k is None else f" ({k} fixed-point iterations)") + f"; {FRAME}")
    write_or_fail("--out", out, lambda: write_sweep_csv(result, out, comment))
    if plot is not None:
        figure = sweep_figure(result, args.cable,
                              title=f"cable {args.cable}, friction {args.friction}")
        write_or_fail("--plot", plot, lambda: save_figure(figure, plot))
    summary = _static_summary(args, info, k, result, out, plot)
    if args.json:
        print_json(summary)
    else:
        _print_static(args, robot, info, result, summary, out, plot)
    failed = int((~np.asarray(result.success)).sum())
    return exit_code(f"{failed} of {len(result)} equilibria did not converge (rows with "
                     "success=false)" if failed else None)


def _static_summary(args, info, k, result, out, plot) -> dict:
    conv = np.asarray(result.success)
    summary = {
        "command": "sweep", "robot": info, "cable": args.cable, "from": args.start,
        "to": args.stop, "steps": args.steps, "friction": args.friction,
        "friction_iterations": k, "equilibria": len(result), "success": int(conv.sum()),
        "max_residual": float(np.max(np.asarray(result.residual))),
        "out": str(out), "plot": None if plot is None else str(plot),
    }
    if args.friction == "cycle":
        t = np.asarray(result.tensions)[:, args.cable - 1]
        bend = tip_bend_angles(result)
        summary["loop_area_N_deg"] = loop_area(t, bend, args.steps)
        summary["max_hysteresis_deg"] = float(np.max(np.abs(
            bend[args.steps:][::-1] - bend[:args.steps])))
    return summary


def _print_static(args, robot, info, result, summary, out, plot) -> None:
    tip = np.asarray(result.tip_position)
    print(f"robot: {info['source']} ({robot.n_disks} disks, {robot.n_cables} cables)")
    print(f"swept cable {args.cable} from {args.start:g} to {args.stop:g} N, friction "
          f"{args.friction}: {len(result)} equilibria, {summary['success']} converged")
    print(f"last tip position: x = {1e3 * tip[-1, 0]:.3f} mm, y = {1e3 * tip[-1, 1]:.3f} "
          f"mm, z = {1e3 * tip[-1, 2]:.3f} mm")
    if args.friction == "cycle":
        print(f"hysteresis: loop area {summary['loop_area_N_deg']:.4g} N deg (tip bend vs "
              f"tension), largest loading/unloading gap {summary['max_hysteresis_deg']:.3g} "
              "deg")
    print(f"csv: {out}" + ("" if plot is None else f"; plot: {plot}"))


# -- sweep --dynamics ----------------------------------------------------------------------------
def _check_dynamic(args) -> int:
    """Check the options of a dynamic sweep; returns the chunk size."""
    duration = args.dynamics
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"--dynamics must be a positive duration in s, got {duration}")
    if args.friction in ("unloading", "cycle"):
        raise ValueError(f"--friction {args.friction} is a static friction bound; with "
                         "--dynamics use loading (the dynamic friction law) or none")
    check_rtol("--rtol", args.rtol)
    check_sample_rate("--sample-rate", args.sample_rate)
    if duration * args.sample_rate > MAX_SAMPLES:
        raise ValueError(f"--dynamics x --sample-rate: at most {MAX_SAMPLES} output samples per "
                         "profile")
    chunk = min(args.steps, DEFAULT_CHUNK) if args.chunk_size is None else args.chunk_size
    check_at_least("--chunk-size", chunk, 1)
    return chunk


def _run_dynamic(args, robot, info, base, k, out, plot) -> int:
    """`cr-jax sweep --dynamics DURATION`: batched step responses, one per tension."""
    chunk = _check_dynamic(args)
    duration = args.dynamics
    friction = "sat" if args.friction == "loading" else "none"
    path = tension_path(robot, args.cable, args.start, args.stop, args.steps, base)
    model = ModelOptions(friction=friction, damping=not args.no_damping, friction_iterations=k)
    result = simulate(robot, path, duration, sample_rate=args.sample_rate, model=model,
                      integrator=Integrator(rtol=args.rtol), batching=Batching(chunk_size=chunk),
                      throw=False)
    comment = (f"cr-jax sweep --dynamics {duration:g}: robot {info['source']}, steps of cable "
               f"{args.cable} from {args.start:g} to {args.stop:g} N in {args.steps} profiles, "
               f"each from the zero-tension equilibrium for {duration:g} s; friction "
               f"{'dynamic (sat)' if friction == 'sat' else 'none'}"
               + ("" if k is None else f" ({k} fixed-point iterations)")
               + f", damping {'off' if args.no_damping else 'on'}, rtol {args.rtol:g}; {FRAME}")
    write_or_fail("--out", out, lambda: write_dynamics_csv(result, path, out, comment))
    if plot is not None:
        figure = dynamics_sweep_figure(
            result, path, args.cable,
            title=f"steps of cable {args.cable}, {duration:g} s, friction {args.friction}")
        write_or_fail("--plot", plot, lambda: save_figure(figure, plot))
    ok = result.success
    steps = np.asarray(result.num_steps)
    if args.json:
        print_json({
            "command": "sweep", "mode": "dynamics", "robot": info, "cable": args.cable,
            "from": args.start, "to": args.stop, "steps": args.steps, "duration_s": duration,
            "friction": friction, "damping": not args.no_damping, "friction_iterations": k,
            "rtol": args.rtol, "profiles": len(result), "successful": int(ok.sum()),
            "max_solver_steps": int(steps.max()), "out": str(out),
            "plot": None if plot is None else str(plot),
        })
    else:
        _print_dynamic(args, robot, info, result, out, plot)
    failed = int((~ok).sum())
    return exit_code(f"{failed} of {len(result)} integrations failed (rows with a status "
                     "other than successful)" if failed else None)


def _print_dynamic(args, robot, info, result, out, plot) -> None:
    ok = result.success
    steps = np.asarray(result.num_steps)
    tip = np.asarray(result.tip_position)[:, -1]
    print(f"robot: {info['source']} ({robot.n_disks} disks, {robot.n_cables} cables)")
    print(f"steps of cable {args.cable} from {args.start:g} to {args.stop:g} N, "
          f"{args.dynamics:g} s each: {len(result)} profiles, {int(ok.sum())} successful "
          f"({int(steps.min())}-{int(steps.max())} solver steps)")
    if ok[-1]:
        print(f"last final tip position: x = {1e3 * tip[-1, 0]:.3f} mm, y = "
              f"{1e3 * tip[-1, 1]:.3f} mm, z = {1e3 * tip[-1, 2]:.3f} mm")
    print(f"csv: {out}" + ("" if plot is None else f"; plot: {plot}"))
