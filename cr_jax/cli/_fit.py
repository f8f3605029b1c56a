"""`cr-jax fit`: identify stiffness/friction parameters from measured static shapes.

    cr-jax fit DATA.csv [--params E,mu] [--robot FILE] [--method lm|adam] [--max-steps N]
               [--friction-iterations K] [--default-friction MODE] [--noise-mm S]
               [--allow-missing] [--loss l2|huber|cauchy --loss-scale-mm C]
               [--pretension-n P] [--tension-noise-n S] [--history]
               [--force] --out fit.json [--plot FILE] [--save-robot FILE]

Writes the fitted values, errors, 95 % intervals and residuals as JSON; the library's warnings
(model mismatch, poorly determined parameters) are printed and saved. A fit that does not
converge, or whose RMS residual is implausible (above 5 % of the robot length: almost always
wrong units, frame or friction labels) unless `--force` is given, still writes its outputs and
gives exit code 3.
"""

from __future__ import annotations

import argparse
import math
import pathlib
import warnings

import numpy as np

from .._io import fit_json, read_measurements, save_robot
from .._plots import fit_figure, save_figure
from .._workflows import (
    FIT_FLAG_MULTIPLE,
    FIT_LOSSES,
    FIT_PARAMETERS,
    IMPLAUSIBLE_RMS,
    FitOptions,
    fit_parameters,
)
from ._common import (
    PLOT_SUFFIXES,
    add_friction_iterations_argument,
    add_robot_argument,
    check_at_least,
    distinct_outputs,
    exit_code,
    friction_iterations_from_args,
    optional_output_path,
    output_path,
    robot_from_args,
    warn,
)

HELP = "fit stiffness/friction parameters to measured static shapes (CSV)"


def configure(p: argparse.ArgumentParser) -> None:
    """Add the `fit` arguments to a parser."""
    p.add_argument("data", metavar="DATA.csv",
                   help="measurements: T1_N..TC_N, friction (optional), tip_x_m.. and/or "
                        "disk{i}_x_m.. (units m, mm or cm in the column names)")
    p.add_argument("--params", default="E,mu",
                   help="comma-separated parameters to fit, from: "
                        + ", ".join(sorted(FIT_PARAMETERS)) + " (default E,mu)")
    add_robot_argument(p)
    p.add_argument("--method", choices=("lm", "adam"), default="lm",
                   help="Levenberg-Marquardt (default) or Adam (optax)")
    p.add_argument("--max-steps", type=int, default=None,
                   help="iteration limit (default 50 for lm, 500 for adam)")
    add_friction_iterations_argument(p)
    p.add_argument("--default-friction", choices=("loading", "unloading", "none"),
                   default="loading", help="friction bound for files without a friction column")
    p.add_argument("--noise-mm", type=float, default=None,
                   help="known measurement noise per coordinate, mm: warn if the fit's noise "
                        "estimate is more than 3 times larger (model mismatch)")
    p.add_argument("--allow-missing", action="store_true",
                   help="blank position cells are dropped markers, left out of the fit")
    p.add_argument("--loss", choices=FIT_LOSSES, default="l2",
                   help="l2 (default) or a robust loss on each marker's error length")
    p.add_argument("--loss-scale-mm", type=float, default=None,
                   help="scale of the robust loss, mm (e.g. 3-5 x the marker noise); markers "
                        f"beyond {FIT_FLAG_MULTIPLE:g} x it are reported as flagged")
    p.add_argument("--pretension-n", type=float, default=None,
                   help="pre-tension of every cable of a displacement-driven fit, N (default 0; "
                        "the start when 'pretension' is fitted)")
    p.add_argument("--tension-noise-n", type=float, default=None,
                   help="noise of measured tensions used as data (displacement data), N "
                        "(default 0.05)")
    p.add_argument("--history", action="store_true",
                   help="the rows are one quasi-static sequence in time order (friction "
                        "carried along: solve_statics_history)")
    p.add_argument("--force", action="store_true",
                   help="accept (exit code 0) a converged fit whose RMS residual exceeds "
                        f"{100 * IMPLAUSIBLE_RMS:g} %% of the robot length; without it such a "
                        "fit gives exit code 3")
    p.add_argument("--out", metavar="FILE", required=True,
                   help="JSON with the fitted values, errors, 95%% intervals, residuals")
    p.add_argument("--plot", metavar="FILE", default=None,
                   help="measured vs fitted shapes and per-sample errors (PNG/PDF/SVG)")
    p.add_argument("--save-robot", metavar="FILE", default=None,
                   help="write the fitted robot description (.json or .toml)")


def _positive_option(flag: str, value: float | None, scale: float = 1.0) -> float | None:
    """A positive option (`flag`) times `scale` (None when not given)."""
    if value is None:
        return None
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{flag} must be > 0, got {value}")
    return scale * value


def _fit_options(args, noise: float | None, loss_scale: float | None) -> FitOptions:
    """The `FitOptions` of the command line (noise and loss scale already in m)."""
    tension_noise = _positive_option("--tension-noise-n", args.tension_noise_n)
    return FitOptions(method=args.method, max_steps=args.max_steps, loss=args.loss,
                      loss_scale=loss_scale, noise_std=noise,
                      allow_missing=args.allow_missing, history=args.history,
                      **({} if tension_noise is None else {"tension_noise": tension_noise}))


def run(args) -> int:
    """Run `cr-jax fit`; returns the exit code (0 ok, 3 the fit did not converge)."""
    robot, info = robot_from_args(args)
    data_path = pathlib.Path(args.data)
    if data_path.suffix.lower() != ".csv":
        raise ValueError(f"{data_path}: expected a .csv measurement file")
    out = output_path("--out", args.out, (".json",))
    plot = optional_output_path("--plot", args.plot, PLOT_SUFFIXES)
    save = optional_output_path("--save-robot", args.save_robot, (".json", ".toml"))
    distinct_outputs(out=out, plot=plot, save_robot=save)
    if args.max_steps is not None:
        check_at_least("--max-steps", args.max_steps, 1)
    noise = _positive_option("--noise-mm", args.noise_mm, 1e-3)
    loss_scale = _positive_option("--loss-scale-mm", args.loss_scale_mm, 1e-3)
    if (args.loss == "l2") != (loss_scale is None):
        raise ValueError("--loss-scale-mm goes with a robust --loss (huber, cauchy), and a "
                         "robust loss needs it")
    if args.pretension_n is not None and not (math.isfinite(args.pretension_n)
                                              and args.pretension_n >= 0):
        raise ValueError(f"--pretension-n must be >= 0, got {args.pretension_n}")
    k = friction_iterations_from_args(args)
    options = _fit_options(args, noise, loss_scale)
    data = read_measurements(data_path, robot, default_friction=args.default_friction,
                             allow_missing=args.allow_missing,
                             measurement_frame="registration" in [p.strip() for p in
                                                                  args.params.split(",")])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = fit_parameters(robot, data, args.params, options=options,
                                friction_iterations=k, pretension=args.pretension_n)
    notes = [str(w.message) for w in caught if issubclass(w.category, UserWarning)]
    try:
        out.write_text(fit_json(result, data_path, {"command": "fit", "robot_source": info,
                                                    "warnings": notes}) + "\n")
        if plot is not None:
            title = f"fit of {', '.join(result.names)} to {data_path.name}"
            save_figure(fit_figure(result, data, robot, title=title), plot)
        if save is not None:
            save_robot(result.robot, save)
    except OSError as err:
        raise ValueError(f"cannot write the fit results: {err}") from err
    print(f"robot: {info['source']}; data: {data_path} ({data.n_samples} samples, disks "
          f"{', '.join(map(str, data.disks))}"
          + (f"; {int((~data.present_mask).sum())} missing markers left out)"
             if data.has_missing else ")"))
    print(result.table())
    print(f"json: {out}" + ("" if plot is None else f"; plot: {plot}")
          + ("" if save is None else f"; robot: {save}"))
    for note in notes:
        warn(note)
    return exit_code(_problem(result, robot, args.force))


def _problem(result, robot, force: bool) -> str | None:
    """Why the fit fails (not converged; an implausible RMS unless `force`), or None."""
    if not result.success:
        return f"the fit did not converge: {result.message}"
    length = float(np.sum(np.asarray(robot.segment_length)))
    if result.rms > IMPLAUSIBLE_RMS * length and not force:
        return (f"the fit is not plausible: RMS residual {1e3 * result.rms:.3g} mm > "
                f"{100 * IMPLAUSIBLE_RMS:g} % of the {1e3 * length:.0f} mm robot (check the "
                "units of the position columns; --force accepts it)")
    return None
