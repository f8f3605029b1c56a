"""The `cr-jax sweep` and `cr-jax fit` subcommands (registered in `cr_jax._cli.SUBCOMMANDS`).

    cr-jax sweep --cable J --from T0 --to T1 --steps K [--friction loading|unloading|none|cycle]
                 [--friction-iterations K] [--tensions T1 ... TC] [--robot FILE]
                 [--dynamics DURATION [--rtol R] [--sample-rate HZ] [--no-damping]
                  [--chunk-size B]]
                 --out sweep.csv [--plot FILE] [--json]

With `--dynamics DURATION` the sweep is dynamic: for each tension a step from the zero-tension
equilibrium, simulated for DURATION s (all profiles in one batched `simulate_batch`); the CSV
has one row per profile (tensions, final tip position, peak tip displacement, steps, status).
    cr-jax fit DATA.csv [--params E,mu] [--robot FILE] [--method lm|adam] [--max-steps N]
               [--friction-iterations K] [--default-friction MODE] [--noise-mm S]
               --out fit.json [--plot FILE] [--save-robot FILE]

Same conventions as `cr_jax._cli` (and its shared helpers): bad input raises `ValueError` (one-line error, exit 2); a solve
or fit that does not converge still writes its outputs and exits 3 with a warning.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import warnings

import numpy as np


def _cli():
    # Imported when used, not at import time: cr_jax._cli imports this module for its
    # SUBCOMMANDS table, and this module uses _cli's shared helpers.
    from .. import cli

    return cli

SWEEP_HELP = "static equilibria along a tension sweep of one cable (with hysteresis cycle)"
FIT_HELP = "fit stiffness/friction parameters to measured static shapes (CSV)"
_PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def _output_path(option: str, value, suffixes=None) -> pathlib.Path:
    path = pathlib.Path(value)
    if not path.parent.is_dir():
        raise ValueError(f"{option}: directory {path.parent} does not exist")
    if path.is_dir():
        raise ValueError(f"{option}: {path} is a directory, expected a file name")
    if suffixes and path.suffix.lower() not in suffixes:
        raise ValueError(f"{option}: {path} should end in one of {', '.join(suffixes)}")
    return path


def _friction_iterations(value):
    if value is not None and value < 1:
        raise ValueError(f"--friction-iterations must be >= 1, got {value}")
    return value


# -- sweep ---------------------------------------------------------------------------------------
def configure_sweep(p: argparse.ArgumentParser) -> None:
    """Arguments of `cr-jax sweep`."""
    p.add_argument("--cable", type=int, required=True, help="cable to sweep (1-based)")
    p.add_argument("--from", dest="start", metavar="T0", type=float, default=0.0,
                   help="first tension of the swept cable, N (default 0)")
    p.add_argument("--to", dest="stop", metavar="T1", type=float, required=True,
                   help="last (turning, for cycle) tension of the swept cable, N")
    p.add_argument("--steps", type=int, default=100,
                   help="equilibria from --from to --to (a cycle has twice as many)")
    p.add_argument("--friction", choices=("loading", "unloading", "none", "cycle"),
                   default="loading",
                   help="friction bound: loading (s = -1), unloading (s = +1), none, or cycle = "
                        "loading on the way up, then unloading on the way back down (the "
                        "hysteresis loop)")
    p.add_argument("--friction-iterations", metavar="K", type=int, default=None,
                   help="the paper's friction fixed point with K iterations (default: its exact "
                        "limit)")
    p.add_argument("--tensions", metavar="T", type=float, nargs="+", default=None,
                   help="tensions of all cables, N, held during the sweep (the swept cable's "
                        "entry is ignored); default 0")
    _cli().add_robot_argument(p)
    p.add_argument("--out", metavar="FILE", required=True,
                   help="CSV with one row per equilibrium (tensions, friction, tip and disk "
                        "positions in m, residual, converged)")
    p.add_argument("--plot", metavar="FILE", default=None,
                   help="plot of tip x0/z0 and tip bend angle against the tension (PNG/PDF/SVG)")
    p.add_argument("--json", action="store_true", help="print a JSON summary instead of text")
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


def add_sweep_parser(subparsers) -> argparse.ArgumentParser:
    """Add `sweep` to an argparse subparsers object (sets `run=run_sweep`)."""
    p = subparsers.add_parser("sweep", help=SWEEP_HELP, description=SWEEP_HELP)
    configure_sweep(p)
    p.set_defaults(run=run_sweep)
    return p


def _sweep_plot(path, result, cable, title):
    from .._plots import sweep_figure
    from .._plots import save_figure

    save_figure(sweep_figure(result, cable, title=title), path)


def run_sweep(args) -> int:
    """Run `cr-jax sweep`; returns the exit code."""
    from .._io import write_sweep_csv
    from .._workflows import continuation, cycle_path, loop_area, tension_path, tip_bend_angles

    cli = _cli()
    robot, info = cli.robot_from_args(args)
    c = robot.n_cables
    if not 1 <= args.cable <= c:
        raise ValueError(f"--cable must be in 1..{c} (the robot has {c} cables), got "
                         f"{args.cable}")
    if args.steps < 2:
        raise ValueError(f"--steps must be >= 2, got {args.steps}")
    if args.steps > 1_000_000:
        raise ValueError(f"--steps must be <= 1000000, got {args.steps}")
    for name, v in (("--from", args.start), ("--to", args.stop)):
        if not math.isfinite(v) or v < 0:
            raise ValueError(f"{name} must be a finite tension >= 0 N, got {v}")
    if args.friction == "cycle" and not args.stop > args.start:
        raise ValueError(f"--friction cycle needs --to > --from, got {args.start} and "
                         f"{args.stop}")
    k = _friction_iterations(args.friction_iterations)
    base = None if args.tensions is None else cli.parse_tensions(robot, args.tensions)
    out = _output_path("--out", args.out)
    plot = None if args.plot is None else _output_path("--plot", args.plot, _PLOT_SUFFIXES)
    if args.dynamics is not None:
        return _run_dynamic_sweep(args, robot, info, base, k, out, plot)

    if args.friction == "cycle":
        path, friction = cycle_path(robot, args.cable, args.start, args.stop, args.steps, base)
    else:
        path = tension_path(robot, args.cable, args.start, args.stop, args.steps, base)
        friction = args.friction
    result = continuation(robot, path, friction=friction, friction_iterations=k)
    comment = (f"cr-jax sweep: robot {info['source']}, cable {args.cable} from {args.start:g} "
               f"to {args.stop:g} N in {args.steps} steps, friction {args.friction}"
               + ("" if k is None else f" ({k} fixed-point iterations)")
               + "; base frame: z0 along the straight robot, gravity along -x0")
    try:
        write_sweep_csv(result, out, comment)
    except OSError as err:
        raise ValueError(f"--out: cannot write {out}: {err}") from err
    if plot is not None:
        try:
            _sweep_plot(plot, result, args.cable,
                        f"cable {args.cable}, friction {args.friction}")
        except OSError as err:
            raise ValueError(f"--plot: cannot write {plot}: {err}") from err

    conv = np.asarray(result.converged)
    tip = np.asarray(result.tip_position)
    summary = {
        "command": "sweep", "robot": info, "cable": args.cable, "from": args.start,
        "to": args.stop, "steps": args.steps, "friction": args.friction,
        "friction_iterations": k, "equilibria": len(result), "converged": int(conv.sum()),
        "max_residual": float(np.max(np.asarray(result.residual))),
        "out": str(out), "plot": None if plot is None else str(plot),
    }
    if args.friction == "cycle":
        t = np.asarray(result.tensions)[:, args.cable - 1]
        bend = tip_bend_angles(result)
        summary["loop_area_N_deg"] = loop_area(t, bend, args.steps)
        summary["max_hysteresis_deg"] = float(np.max(np.abs(
            bend[args.steps:][::-1] - bend[:args.steps])))
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        print(f"robot: {info['source']} ({robot.n_disks} disks, {c} cables)")
        print(f"swept cable {args.cable} from {args.start:g} to {args.stop:g} N, friction "
              f"{args.friction}: {len(result)} equilibria, {int(conv.sum())} converged")
        print(f"last tip position: x = {1e3 * tip[-1, 0]:.3f} mm, y = {1e3 * tip[-1, 1]:.3f} "
              f"mm, z = {1e3 * tip[-1, 2]:.3f} mm")
        if args.friction == "cycle":
            print(f"hysteresis: loop area {summary['loop_area_N_deg']:.4g} N deg (tip bend vs "
                  f"tension), largest loading/unloading gap {summary['max_hysteresis_deg']:.3g} "
                  "deg")
        print(f"csv: {out}" + ("" if plot is None else f"; plot: {plot}"))
    if not conv.all():
        cli._warn(f"{int((~conv).sum())} of {len(result)} equilibria did not converge (rows with "
              "converged=false)")
        return cli.EXIT_NOT_CONVERGED
    return cli.EXIT_OK


def _run_dynamic_sweep(args, robot, info, base, k, out, plot) -> int:
    """`cr-jax sweep --dynamics DURATION`: batched step responses, one per tension."""
    from .._dynamics import DEFAULT_CHUNK, simulate_batch
    from .._io import write_dynamics_csv
    from .._plots import dynamics_sweep_figure
    from .._workflows import tension_path

    cli = _cli()
    duration = args.dynamics
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"--dynamics must be a positive duration in s, got {duration}")
    if args.friction in ("unloading", "cycle"):
        raise ValueError(f"--friction {args.friction} is a static friction bound; with "
                         "--dynamics use loading (the dynamic friction law) or none")
    if not (math.isfinite(args.rtol) and 0 < args.rtol < 1):
        raise ValueError(f"--rtol must be in (0, 1), got {args.rtol}")
    if not (math.isfinite(args.sample_rate) and args.sample_rate > 0):
        raise ValueError(f"--sample-rate must be > 0 Hz, got {args.sample_rate}")
    if duration * args.sample_rate > 1_000_000:
        raise ValueError("--dynamics x --sample-rate: at most 1000000 output samples per "
                         "profile")
    chunk = min(args.steps, DEFAULT_CHUNK) if args.chunk_size is None else args.chunk_size
    if chunk < 1:
        raise ValueError(f"--chunk-size must be >= 1, got {chunk}")
    friction = "sat" if args.friction == "loading" else "none"
    path = tension_path(robot, args.cable, args.start, args.stop, args.steps, base)
    result = simulate_batch(robot, path, duration, sample_rate=args.sample_rate,
                            friction=friction, damping=not args.no_damping,
                            friction_iterations=k, rtol=args.rtol, chunk_size=chunk)
    comment = (f"cr-jax sweep --dynamics {duration:g}: robot {info['source']}, steps of cable "
               f"{args.cable} from {args.start:g} to {args.stop:g} N in {args.steps} profiles, "
               f"each from the zero-tension equilibrium for {duration:g} s; friction "
               f"{'dynamic (sat)' if friction == 'sat' else 'none'}"
               + ("" if k is None else f" ({k} fixed-point iterations)")
               + f", damping {'off' if args.no_damping else 'on'}, rtol {args.rtol:g}; base "
               "frame: z0 along the straight robot, gravity along -x0")
    try:
        write_dynamics_csv(result, path, out, comment)
    except OSError as err:
        raise ValueError(f"--out: cannot write {out}: {err}") from err
    if plot is not None:
        from .._plots import save_figure

        try:
            save_figure(dynamics_sweep_figure(
                result, path, args.cable,
                title=f"steps of cable {args.cable}, {duration:g} s, friction {args.friction}"),
                plot)
        except OSError as err:
            raise ValueError(f"--plot: cannot write {plot}: {err}") from err
    ok = result.success
    steps = np.asarray(result.num_steps)
    tip = np.asarray(result.tip_position)[:, -1]
    summary = {
        "command": "sweep", "mode": "dynamics", "robot": info, "cable": args.cable,
        "from": args.start, "to": args.stop, "steps": args.steps, "duration_s": duration,
        "friction": friction, "damping": not args.no_damping, "friction_iterations": k,
        "rtol": args.rtol, "profiles": len(result), "successful": int(ok.sum()),
        "max_solver_steps": int(steps.max()), "out": str(out),
        "plot": None if plot is None else str(plot),
    }
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        print(f"robot: {info['source']} ({robot.n_disks} disks, {robot.n_cables} cables)")
        print(f"steps of cable {args.cable} from {args.start:g} to {args.stop:g} N, "
              f"{duration:g} s each: {len(result)} profiles, {int(ok.sum())} successful "
              f"({int(steps.min())}-{int(steps.max())} solver steps)")
        if ok[-1]:
            print(f"last final tip position: x = {1e3 * tip[-1, 0]:.3f} mm, y = "
                  f"{1e3 * tip[-1, 1]:.3f} mm, z = {1e3 * tip[-1, 2]:.3f} mm")
        print(f"csv: {out}" + ("" if plot is None else f"; plot: {plot}"))
    if not ok.all():
        cli._warn(f"{int((~ok).sum())} of {len(result)} integrations failed (rows with a status "
                  "other than successful)")
        return cli.EXIT_NOT_CONVERGED
    return cli.EXIT_OK


# -- fit -----------------------------------------------------------------------------------------
def configure_fit(p: argparse.ArgumentParser) -> None:
    """Arguments of `cr-jax fit`."""
    from .._workflows import FIT_PARAMETERS

    p.add_argument("data", metavar="DATA.csv",
                   help="measurements: T1_N..TC_N, friction (optional), tip_x_m.. and/or "
                        "disk{i}_x_m.. (units m, mm or cm in the column names)")
    p.add_argument("--params", default="E,mu",
                   help="comma-separated parameters to fit, from: "
                        + ", ".join(sorted(FIT_PARAMETERS)) + " (default E,mu)")
    _cli().add_robot_argument(p)
    p.add_argument("--method", choices=("lm", "adam"), default="lm",
                   help="Levenberg-Marquardt (default) or Adam (optax)")
    p.add_argument("--max-steps", type=int, default=None,
                   help="iteration limit (default 50 for lm, 500 for adam)")
    p.add_argument("--friction-iterations", metavar="K", type=int, default=None,
                   help="model friction with the paper's fixed point (K iterations); default "
                        "its exact limit")
    p.add_argument("--default-friction", choices=("loading", "unloading", "none"),
                   default="loading", help="friction bound for files without a friction column")
    p.add_argument("--noise-mm", type=float, default=None,
                   help="known measurement noise per coordinate, mm: warn if the fit's noise "
                        "estimate is more than 3 times larger (model mismatch)")
    p.add_argument("--out", metavar="FILE", required=True,
                   help="JSON with the fitted values, errors, 95%% intervals, residuals")
    p.add_argument("--plot", metavar="FILE", default=None,
                   help="measured vs fitted shapes and per-sample errors (PNG/PDF/SVG)")
    p.add_argument("--save-robot", metavar="FILE", default=None,
                   help="write the fitted robot description (.json or .toml)")


def add_fit_parser(subparsers) -> argparse.ArgumentParser:
    """Add `fit` to an argparse subparsers object (sets `run=run_fit`)."""
    p = subparsers.add_parser("fit", help=FIT_HELP, description=FIT_HELP)
    configure_fit(p)
    p.set_defaults(run=run_fit)
    return p


def run_fit(args) -> int:
    """Run `cr-jax fit`; returns the exit code."""
    from .._io import fit_json, read_measurements, save_robot
    from .._plots import fit_figure
    from .._workflows import fit_parameters

    cli = _cli()
    robot, info = cli.robot_from_args(args)
    data_path = pathlib.Path(args.data)
    if data_path.suffix.lower() != ".csv":
        raise ValueError(f"{data_path}: expected a .csv measurement file")
    out = _output_path("--out", args.out, (".json",))
    plot = None if args.plot is None else _output_path("--plot", args.plot, _PLOT_SUFFIXES)
    save = None if args.save_robot is None else _output_path("--save-robot", args.save_robot,
                                                             (".json", ".toml"))
    if args.max_steps is not None and args.max_steps < 1:
        raise ValueError(f"--max-steps must be >= 1, got {args.max_steps}")
    noise = None
    if args.noise_mm is not None:
        if not (math.isfinite(args.noise_mm) and args.noise_mm > 0):
            raise ValueError(f"--noise-mm must be > 0, got {args.noise_mm}")
        noise = 1e-3 * args.noise_mm
    k = _friction_iterations(args.friction_iterations)
    data = read_measurements(data_path, robot, default_friction=args.default_friction)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = fit_parameters(robot, data, args.params, method=args.method,
                                max_steps=args.max_steps, friction_iterations=k,
                                noise_std=noise)
    notes = [str(w.message) for w in caught if issubclass(w.category, UserWarning)]
    try:
        out.write_text(fit_json(result, data_path, {"command": "fit", "robot_source": info,
                                                    "warnings": notes}) + "\n")
        if plot is not None:
            from .._plots import save_figure

            save_figure(fit_figure(result, data, robot,
                                   title=f"fit of {', '.join(result.names)} to {data_path.name}"),
                        plot)
        if save is not None:
            save_robot(result.robot, save)
    except OSError as err:
        raise ValueError(f"cannot write the fit results: {err}") from err
    print(f"robot: {info['source']}; data: {data_path} ({data.n_samples} samples, disks "
          f"{', '.join(map(str, data.disks))})")
    print(result.table())
    print(f"json: {out}" + ("" if plot is None else f"; plot: {plot}")
          + ("" if save is None else f"; robot: {save}"))
    for note in notes:
        cli._warn(note)
    if not result.converged:
        cli._warn(f"the fit did not converge: {result.message}")
        return cli.EXIT_NOT_CONVERGED
    return cli.EXIT_OK
