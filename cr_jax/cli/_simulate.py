"""`cr-jax simulate`: the dynamic response to cable tensions or motor displacements applied as
a step at t = 0.

    cr-jax simulate --tensions T1 T2 T3 --duration S [--initial equilibrium|straight]
                    [--friction sat|smooth|stiction|none | --no-friction]
                    [--no-damping]
                    [--rtol R | --fixed-step H] [--solver NAME]
                    [--sample-rate HZ] [--max-steps N] [--robot FILE] [--json] [--plot FILE]
                    [--quiet]
    cr-jax simulate --displacements D1 D2 D3 [--units m|mm] [--pretension T] --duration S
                    [...the same]

With `--displacements` (how far each motor pulls its cable in; the robot file's
`tendon_stiffness` E_t A_t makes the tendons springs in series, and must be finite) the run is
`simulate` of `Displacements`; its JSON records the `displacements` (m) and the resulting base
`tensions` (T, C) N, `slack` and `elongation` (m) at every sample, and the tendon energy.

The flags become a `ModelOptions` and an `Integrator` (`_options`), so their values are checked
by the same code as `simulate`'s options. Bad input raises `ValueError` (the CLI prints one line
and exits 2); a failed integration prints what was reached and returns 3. Progress goes to
stderr (stdout may carry the JSON).
"""

from __future__ import annotations

import argparse
import math
import pathlib
import sys
import time

import diffrax
import numpy as np

from .._batching import Batching
from .._dynamics import (
    DEFAULT_SOLVER,
    SOLVERS,
    Integrator,
    StepDisplacement,
    simulate,
)
from .._inputs import Displacements
from .._model import ModelOptions, friction_aliases
from .._plots import draw_timelapse, new_figure, save_figure, setup_axes
from ._common import (
    EXIT_NOT_CONVERGED,
    EXIT_OK,
    PLOT_SUFFIXES,
    add_robot_argument,
    check_at_least,
    check_rtol,
    check_sample_rate,
    optional_output_path,
    parse_tensions,
    print_json,
    robot_from_args,
    warn,
    write_or_fail,
)
from ._statics import DISPLACEMENT_UNITS, add_displacement_options

HELP = ("simulate the motion after a step in the cable tensions or motor displacements "
        "(Kane's equations, diffrax)")
# At most this many output samples (keeps --json output and plots a sensible size).
MAX_SAMPLES = 200_001


def configure(p: argparse.ArgumentParser) -> None:
    """Add the `simulate` arguments to a parser."""
    inputs = p.add_mutually_exclusive_group(required=True)
    inputs.add_argument("--tensions", metavar="T", type=float, nargs="+",
                        help="tension of each cable at the base, N, applied as a step at t = 0")
    inputs.add_argument("--displacements", metavar="D", type=float, nargs="+",
                        help="how far each motor pulls its cable in at the base (negative = "
                             "paid out), in --units, as a step at t = 0; needs a robot file "
                             "with a finite tendon_stiffness")
    add_displacement_options(p)
    p.add_argument("--duration", metavar="S", type=float, required=True,
                   help="simulated time, s")
    p.add_argument("--initial", choices=("equilibrium", "straight"), default="equilibrium",
                   help="start at rest on the zero-tension equilibrium (default, as in the "
                        "paper's actuated cases) or from the paper's nearly straight pose "
                        "(beta = -0.001 1/m, its zero-actuation case)")
    laws = p.add_mutually_exclusive_group()
    laws.add_argument("--friction", choices=friction_aliases(), default="sat",
                      help="friction law of the cables (default sat, the paper's; stiction: "
                           "stick-slip, the contacts hold inside the capstan band at rest, "
                           "with a true stick region that a vibration does not walk)")
    laws.add_argument("--no-friction", action="store_true",
                      help="frictionless cables (= --friction none)")
    p.add_argument("--no-damping", action="store_true", help="no Kelvin-Voigt damping")
    p.add_argument("--rtol", metavar="R", type=float, default=1e-6,
                   help="relative tolerance of the adaptive step control (default 1e-6)")
    p.add_argument("--solver", choices=sorted(SOLVERS), default=DEFAULT_SOLVER,
                   help=f"diffrax solver (default {DEFAULT_SOLVER}; kvaerno3/4/5 are implicit, "
                        "ros34pw2 linearly implicit)")
    p.add_argument("--fixed-step", metavar="H", type=float, default=None,
                   help="integrate with this constant step, s, instead of --rtol (e.g. "
                        "--solver ros34pw2 --fixed-step 1e-3: ~0.1 mm tip error on the paper's "
                        "5 N step)")
    p.add_argument("--sample-rate", metavar="HZ", type=float, default=1000.0,
                   help="output samples per second (default 1000)")
    p.add_argument("--max-steps", metavar="N", type=int, default=Integrator().max_steps,
                   help="step budget of the solver (default %(default)s); a run that uses it "
                        "up fails with exit code 3")
    add_robot_argument(p)
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (t, q, tip_position, energies, stats, ...)")
    p.add_argument("--plot", metavar="FILE", default=None,
                   help="write a time-lapse of the shape and the tip trajectory to this file "
                        "(.png, .pdf or .svg)")
    p.add_argument("--quiet", action="store_true", help="no progress messages on stderr")


def _options(args):
    """The (`ModelOptions`, `Integrator`) of the flags; bad values raise their `ValueError`."""
    model = ModelOptions(friction=_law(args), damping=not args.no_damping)
    if args.fixed_step is not None:
        return model, Integrator(solver=args.solver, dt0=args.fixed_step,
                                 stepsize_controller=diffrax.ConstantStepSize(),
                                 max_steps=args.max_steps)
    return model, Integrator(solver=args.solver, rtol=args.rtol, max_steps=args.max_steps)


def _law(args) -> str:
    return "none" if args.no_friction else args.friction


def _check_args(args) -> pathlib.Path | None:
    """Check the numeric options; returns the checked `--plot` path (None if not given)."""
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise ValueError(f"--duration must be a positive number of seconds, got {args.duration}")
    check_rtol("--rtol", args.rtol)
    if args.fixed_step is not None and not (math.isfinite(args.fixed_step)
                                            and 0 < args.fixed_step <= args.duration):
        raise ValueError(f"--fixed-step must be a positive number of seconds no longer than "
                         f"--duration, got {args.fixed_step}")
    check_at_least("--max-steps", args.max_steps, 1)
    check_sample_rate("--sample-rate", args.sample_rate)
    samples = args.duration * args.sample_rate + 1
    if samples > MAX_SAMPLES:
        raise ValueError(f"--duration x --sample-rate gives {samples:.0f} output samples; at "
                         f"most {MAX_SAMPLES} (lower --sample-rate)")
    return optional_output_path("--plot", args.plot, PLOT_SUFFIXES)


def _plot(path: pathlib.Path, robot, res, title: str) -> None:
    ok = np.asarray(res.reached)
    ts = np.asarray(res.ts)[ok]
    pos = np.asarray(res.disk_positions)[ok]
    rot = np.asarray(res.disk_rotations)[ok]
    frames = np.unique(np.linspace(0, len(ts) - 1, min(len(ts), 25)).round().astype(int))
    fig, (ax_shape, ax_tip) = new_figure(2, title=title)
    draw_timelapse(ax_shape, pos[frames], rot[frames], view="xz", times=ts[frames])
    setup_axes(ax_shape, "xz", title="shape (x-z side view), coloured by time")
    tip = 1e3 * pos[:, -1, :]
    for k, name in enumerate("xyz"):
        ax_tip.plot(ts, tip[:, k], label=f"tip {name}")
    ax_tip.set_xlabel("time (s)")
    ax_tip.set_ylabel("position (mm)")
    ax_tip.legend(fontsize="small")
    ax_tip.grid(alpha=0.3)
    save_figure(fig, path)


def _integrate(args, robot, model, integrator):
    """The run of the input flags: (result, label, displaced, JSON input fields, their units,
    wall time s). The inputs are checked before anything is compiled."""
    displaced = args.displacements is not None
    if displaced:
        d = np.asarray(args.displacements, dtype=float) * DISPLACEMENT_UNITS[args.units]
        drive = StepDisplacement(d)  # checks the values (finite)
        if drive.n_cables != robot.n_cables:
            raise ValueError(f"expected {robot.n_cables} displacements (one per cable of the "
                             f"robot), got {drive.n_cables}")
        label = f"displacements {', '.join(f'{x:g}' for x in args.displacements)} {args.units}"
    else:
        if args.pretension is not None:
            raise ValueError("--pretension needs --displacements")
        tensions = parse_tensions(robot, args.tensions)
        label = f"tensions {', '.join(f'{t:g}' for t in tensions)} N"
    progress = not args.quiet
    if progress:
        print(f"simulate: compiling and integrating {args.duration:g} s ...", file=sys.stderr,
              flush=True)
    start = time.perf_counter()
    common = dict(sample_rate=args.sample_rate, initial=args.initial, model=model,
                  integrator=integrator, batching=Batching(progress=progress), throw=False)
    if displaced:
        res = simulate(robot, Displacements(drive, pretension=args.pretension), args.duration,
                       **common)
        inputs = {"displacements": d, "pretension": args.pretension or 0.0,
                  "tensions": res.applied_tensions, "slack": np.asarray(res.slack).tolist(),
                  "elongation": res.elongation}
        units = {"displacements": "m", "pretension": "N", "elongation": "m",
                 "tensions": "N (base tension of each cable at each sample)"}
    else:
        res = simulate(robot, tensions, args.duration, **common)
        inputs, units = {"tensions": tensions.tolist()}, {}
    res.q.block_until_ready()
    return res, label, displaced, inputs, units, time.perf_counter() - start


def run(args) -> int:
    """Run `cr-jax simulate`; returns the exit code (0 ok, 3 integration failed)."""
    plot = _check_args(args)
    model, integrator = _options(args)
    robot, info = robot_from_args(args)
    res, label, displaced, inputs, input_units, wall = _integrate(args, robot, model,
                                                                  integrator)
    stats = {**res.stats, "wall_time_s": wall}
    e = res.energies
    energies = {name: getattr(e, name) for name in
                ("kinetic", "elastic", "gravity", "cable_work", "friction_loss",
                 "damping_loss", "presliding") + (("tendon",) if displaced else ())}
    balance = np.asarray(e.balance_error)
    balance_max = float(np.nanmax(np.abs(balance))) if np.any(np.isfinite(balance)) else None
    title = (f"{label}, friction {'off' if _law(args) == 'none' else _law(args)}, "
             f"damping {'off' if args.no_damping else 'on'}")
    if plot is not None:
        write_or_fail("--plot", plot, lambda: _plot(plot, robot, res, title))

    if args.json:
        out = {
            "command": "simulate", "robot": info, **inputs,
            "duration": args.duration, "initial": args.initial,
            "friction": _law(args) != "none", "friction_law": _law(args),
            "damping": not args.no_damping,
            "solver": args.solver, "rtol": None if args.fixed_step else args.rtol,
            "fixed_step": args.fixed_step,
            "t": res.ts, "q": res.q, "qd": res.qd,
            "tip_position": res.tip_position,
            "disk_positions": res.disk_positions,
            "energies": energies, "energy_balance_error_max": balance_max,
            "stats": stats, "success": res.success, "message": res.message,
            "units": {"t": "s", "q": "(beta 1/m, gamma 1/m, epsilon rad) per subsegment",
                      "qd": "per s", "tip_position": "m (base frame)",
                      "disk_positions": "m (base frame)", "energies": "J", **input_units},
            "plot": None if plot is None else str(plot),
        }
        print_json(out)
    else:
        reached = np.asarray(res.reached)
        t_end = float(np.asarray(res.ts)[reached][-1])
        tip = 1e3 * np.asarray(res.tip_position)[reached][-1]
        print(f"robot: {info['source']} ({robot.n_disks} disks, {robot.n_cables} cables)")
        control = f"fixed step {args.fixed_step:g} s" if args.fixed_step else \
            f"rtol {args.rtol:g}"
        print(f"{title}; start: {args.initial}; solver {args.solver}, {control}")
        print(f"tip at t = {t_end:g} s: x = {tip[0]:.3f} mm, y = {tip[1]:.3f} mm, "
              f"z = {tip[2]:.3f} mm (base frame: z0 along the robot, gravity along -x0)")
        print(f"steps: {stats['num_steps']} ({stats['num_rejected_steps']} rejected); "
              f"wall time {wall:.2f} s (includes compilation)")
        if balance_max is not None:
            print(f"energy: friction loss {float(np.asarray(e.friction_loss)[reached][-1]):.4g}"
                  f" J, damping loss {float(np.asarray(e.damping_loss)[reached][-1]):.4g} J, "
                  f"balance error {balance_max:.2e} J")
        if plot is not None:
            print(f"plot: {plot}")
    if not res.success:
        warn(f"integration failed: {res.message} (results up to the last time reached)")
        return EXIT_NOT_CONVERGED
    return EXIT_OK
