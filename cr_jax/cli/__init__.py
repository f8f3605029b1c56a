"""The `cr-jax` command line.

    cr-jax statics --tensions T1 T2 T3 [--friction none|loading|unloading]
                   [--friction-iterations K] [--robot FILE] [--max-steps N] [--json] [--plot FILE]
    cr-jax paper --out DIR [--quick] [--parts statics,dynamics] [--settle S] [--dpi N]

Exit codes: 0 success; 2 bad input (one line `cr-jax: error: ...` on stderr, no traceback);
3 a solve did not converge (the results are still printed/written, with `converged: false`).

Subcommands are listed in `SUBCOMMANDS`; each is a `(name, help, configure, run)` tuple where
`configure(parser)` adds the arguments and `run(args) -> int` returns the exit code. The shared
helpers (`add_robot_argument`, `robot_from_args`, `parse_tensions`, `add_friction_arguments`,
`friction_from_args`) are meant for further subcommands such as `simulate`.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys
from collections.abc import Callable, Sequence

import numpy as np

from .._config import enable_compilation_cache

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_NOT_CONVERGED = 3
PROG = "cr-jax"


class UsageError(Exception):
    """Bad command-line input; reported as one line on stderr with exit code 2."""


class _Parser(argparse.ArgumentParser):
    """argparse that raises `UsageError` instead of printing the usage and exiting."""

    def error(self, message):  # noqa: D401 - argparse API
        raise UsageError(f"{message} (see '{self.prog} --help')")


def _one_line(message: str) -> str:
    return " ".join(str(message).split())


def _error(message: str) -> int:
    print(f"{PROG}: error: {_one_line(message)}", file=sys.stderr)
    return EXIT_USAGE


def _warn(message: str) -> None:
    print(f"{PROG}: warning: {_one_line(message)}", file=sys.stderr)


# -- shared argument helpers -------------------------------------------------------------------
def add_robot_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--robot", metavar="FILE", default=None,
        help="robot description (.json or .toml, SI units, keys as in cr_jax.Robot); "
             "default: the paper's robot (Table I)",
    )


def robot_from_args(args):
    """(robot, description dict) from `--robot`; `ValueError` with a readable message if bad."""
    from .._io import load_robot
    from .._model import paper_robot

    if args.robot is None:
        robot, source = paper_robot(), "paper_robot()"
    else:
        path = pathlib.Path(args.robot)
        if path.suffix.lower() not in (".json", ".toml"):
            raise ValueError(f"robot file {path}: expected a .json or .toml file")
        if not path.is_file():
            raise ValueError(f"robot file not found: {path}")
        try:
            robot = load_robot(path)
        except (ValueError, TypeError, KeyError, OSError, UnicodeDecodeError) as err:
            text = str(err)
            raise ValueError(text if str(path) in text else f"robot file {path}: {text}") from err
        source = str(path)
    info = {"source": source, "n_disks": robot.n_disks, "n_cables": robot.n_cables,
            "tie_disk": list(robot.tie_disk)}
    return robot, info


def parse_tensions(robot, values: Sequence[float]) -> np.ndarray:
    """Check the applied tensions against the robot: one per cable, finite, >= 0 N."""
    t = np.asarray(values, dtype=float)
    if t.shape != (robot.n_cables,):
        raise ValueError(
            f"expected {robot.n_cables} tensions (one per cable of the robot), got {t.size}"
        )
    if not np.all(np.isfinite(t)):
        raise ValueError(f"tensions must be finite numbers, got {t.tolist()}")
    if np.any(t < 0):
        raise ValueError(f"tensions must be >= 0 N (cables cannot push), got {t.tolist()}")
    return t


def add_friction_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--friction", choices=("none", "loading", "unloading"), default="loading",
        help="cable-disk friction bound: loading (s = -1, tension falls toward the tip; default), "
             "unloading (s = +1) or none",
    )
    parser.add_argument(
        "--friction-iterations", metavar="K", type=int, default=None,
        help="use the paper's friction fixed point with K iterations (1 = constant tension, the "
             "paper uses 3); default: its exact limit",
    )


def friction_from_args(args) -> tuple[str, int | None]:
    k = args.friction_iterations
    if k is not None and k < 1:
        raise ValueError(f"--friction-iterations must be >= 1, got {k}")
    return args.friction, k


# -- statics -------------------------------------------------------------------------------------
def _configure_statics(p: argparse.ArgumentParser) -> None:
    p.add_argument("--tensions", metavar="T", type=float, nargs="+", required=True,
                   help="applied tension of each cable at the base, N (one per cable)")
    add_friction_arguments(p)
    add_robot_argument(p)
    p.add_argument("--max-steps", metavar="N", type=int, default=None,
                   help="solver step limit (default: solve_statics' default; another value "
                        "compiles the solver anew)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object with the full solution instead of a summary")
    p.add_argument("--plot", metavar="FILE", default=None,
                   help="write the shape (x-z side view and y-z top view) to this PNG file")


def _friction_label(friction: str, k: int | None) -> str:
    if friction == "none":
        return "none"
    return f"{friction} ({'exact limit' if k is None else f'{k} fixed-point iterations'})"


def _statics_plot(path: pathlib.Path, robot, sol, tensions, friction, k) -> None:
    from .._plots import save_figure, shape_figure

    pulled = [j for j, t in enumerate(tensions) if t > 0] or None
    fig = shape_figure(
        [{"positions": sol.disk_positions, "rotations": sol.disk_rotations,
          "label": "equilibrium", "color": "tab:blue"}],
        robot=robot, cables=pulled,
        title=f"tensions {', '.join(f'{t:g}' for t in tensions)} N; "
              f"friction {_friction_label(friction, k)}",
    )
    save_figure(fig, path)


def _run_statics(args) -> int:
    from .._io import UNITS, solution_record
    from .._statics import solve_statics

    robot, info = robot_from_args(args)
    tensions = parse_tensions(robot, args.tensions)
    friction, k = friction_from_args(args)
    options = {}
    if args.max_steps is not None:
        if args.max_steps < 1:
            raise ValueError(f"--max-steps must be >= 1, got {args.max_steps}")
        options["max_steps"] = args.max_steps
    plot = None if args.plot is None else pathlib.Path(args.plot)
    if plot is not None and not plot.parent.is_dir():
        raise ValueError(f"--plot: directory {plot.parent} does not exist")

    sol = solve_statics(robot, tensions, friction=friction, friction_iterations=k,
                        throw=False, **options)
    record = solution_record(sol)
    if plot is not None:
        try:
            _statics_plot(plot, robot, sol, tensions, friction, k)
        except OSError as err:
            raise ValueError(f"--plot: cannot write {plot}: {err}") from err

    out = {"command": "statics", "robot": info, "tensions": tensions.tolist(),
           "friction": friction, "friction_iterations": k, **record, "units": UNITS,
           "plot": None if plot is None else str(plot)}
    if args.json:
        print(json.dumps(out, allow_nan=False))
    else:
        tip = 1e3 * np.asarray(sol.tip_position)
        print(f"robot: {info['source']} ({robot.n_disks} disks, {robot.n_cables} cables)")
        print(f"tensions: {', '.join(f'{t:g}' for t in tensions)} N; "
              f"friction: {_friction_label(friction, k)}")
        print(f"tip position: x = {tip[0]:.3f} mm, y = {tip[1]:.3f} mm, z = {tip[2]:.3f} mm "
              "(base frame: z0 along the robot, gravity along -x0)")
        verdict = "yes" if record["converged"] else f"NO ({record['message']})"
        res = record["residual"]
        res_text = "nan" if res is None else f"{res:.3e}"
        print(f"converged: {verdict}; {record['iterations']} solver steps, "
              f"residual {res_text} N m")
        if plot is not None:
            print(f"plot: {plot}")
    if not record["converged"]:
        _warn(f"statics did not converge: {record['message']}")
        return EXIT_NOT_CONVERGED
    return EXIT_OK


# -- paper -------------------------------------------------------------------------------------
def _configure_paper(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", metavar="DIR", required=True,
                   help="folder for the tables, figures and summary.json (created if needed)")
    p.add_argument("--quick", action="store_true",
                   help="skip the solves with the paper's 3-iteration friction (one compilation) "
                        "and run the cable steps for 1 s only")
    p.add_argument("--parts", default="statics,dynamics", metavar="LIST",
                   help="comma-separated parts to reproduce: statics (Table II, Fig. 17), "
                        "dynamics (Figs. 6-11, 13, 14, 19); default: both")
    p.add_argument("--settle", type=float, default=4.0, metavar="S",
                   help="length (s) of the cable-step simulations, of which the first second is "
                        "plotted; default 4")
    p.add_argument("--dpi", type=int, default=150, help="resolution of the PNG figures")


PAPER_PARTS = ("statics", "dynamics")


def _run_paper(args) -> int:
    out = pathlib.Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out: {out} exists and is not a directory")
    if args.dpi < 10:
        raise ValueError(f"--dpi must be >= 10, got {args.dpi}")
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    unknown = sorted(set(parts) - set(PAPER_PARTS))
    if not parts or unknown:
        raise ValueError(f"--parts: expected a comma-separated subset of {PAPER_PARTS}, got "
                         f"{args.parts!r}")
    settle = 1.0 if args.quick else args.settle
    if not (math.isfinite(settle) and settle >= 1.0):
        raise ValueError(f"--settle must be >= 1 s (the plotted responses last 1 s), got "
                         f"{args.settle}")
    code = EXIT_OK
    try:
        if "statics" in parts:
            code = max(code, _paper_statics_part(out, args))
        if "dynamics" in parts:
            code = max(code, _paper_dynamics_part(out, args, settle))
    except OSError as err:
        raise ValueError(f"--out: cannot write to {out}: {err}") from err
    return code


def _paper_dynamics_part(out, args, settle) -> int:
    from .._paper import reproduce_dynamics

    summary = reproduce_dynamics(out, settle_duration=settle, dpi=args.dpi, log=print)
    z, c1 = summary["zero_actuation"], summary["cable1_step"]
    print(f"paper dynamics reproduction written to {out}/ (comparison.md: paper beside cr_jax)")
    print(f"zero actuation: drop {z['drop_s']:.4f} s (paper 0.1342), spring up "
          f"{z['spring_up_s']:.4f} s (paper 0.1036); first in-plane mode "
          f"{z['first_mode_hz']:.3f} Hz between the FFT bins 3.6621 / 4.5776 Hz")
    print(f"cable 1, 5 N: tip x mean over the last 0.5 s {c1['tip_late_mean_mm'][0]:.1f} mm; "
          f"static none/loading/unloading "
          + "/".join(f"{c1['static_tips_mm'][m][0]:.1f}" for m in ("none", "loading",
                                                                    "unloading")) + " mm")
    print(f"files: {', '.join(summary['files'])}; total {summary['timings_s']['total_s']:.1f} s")
    if summary["failures"]:
        _warn(f"{len(summary['failures'])} simulation(s) failed: "
              + "; ".join(summary["failures"]))
        return EXIT_NOT_CONVERGED
    return EXIT_OK


def _paper_statics_part(out, args) -> int:
    from .._paper import reproduce_statics

    summary = reproduce_statics(out, quick=args.quick, dpi=args.dpi)
    print(f"paper statics reproduction written to {out}/")
    print("Table II (friction iteration error, %):  iter  cr_jax  paper")
    for row in summary["table2"]["rows"]:
        print(f"  {row['iteration']:>2d}  {row['error_percent']:10.4g}  "
              f"{row['paper_error_percent']:10.4g}")
    tips = summary["fig17"]["tip_positions"]
    for mode in ("none", "loading", "unloading"):
        text = ", ".join(f"{1e3 * t[0]:.1f}/{1e3 * t[2]:.1f}" for t in tips[mode])
        print(f"cable 1 at 2.5/5/7.5/10 N, friction {mode}: tip x/z (mm) {text}")
    g = summary["gravity_only"]["tip_position"]
    print(f"gravity only: tip x = {1e3 * g[0]:.2f} mm")
    failed_checks = [k for k, v in summary["checks"].items() if not v]
    if failed_checks:
        _warn(f"checks failed: {', '.join(failed_checks)}")
    print(f"files: {', '.join(summary['files'])}; total {summary['timings_s']['total_s']:.1f} s")
    if summary["failures"]:
        _warn(f"{len(summary['failures'])} solve(s) did not converge: "
              + "; ".join(summary["failures"]))
        return EXIT_NOT_CONVERGED
    return EXIT_OK


# -- the command table -------------------------------------------------------------------------
Subcommand = tuple[str, str, Callable[[argparse.ArgumentParser], None], Callable[..., int]]

def _lazy(module: str, name: str):
    """A subcommand function from another module, imported when it is first called (when the
    parser is built), so that importing cr_jax._cli stays cheap."""

    def call(*args, **kwargs):
        import importlib

        return getattr(importlib.import_module(f"cr_jax.{module}"), name)(*args, **kwargs)

    return call


SUBCOMMANDS: list[Subcommand] = [
    ("statics", "static equilibrium for given cable tensions", _configure_statics, _run_statics),
    ("paper", "reproduce the paper's results (statics: Table II, Fig. 17; dynamics: Figs. 6-19)",
     _configure_paper, _run_paper),
    ("simulate", "integrate the dynamics for given cable tensions",
     _lazy("cli._simulate", "configure"), _lazy("cli._simulate", "run")),
    ("sweep", "static equilibria along a tension sweep (with hysteresis for --friction cycle)",
     _lazy("cli._workflows", "configure_sweep"), _lazy("cli._workflows", "run_sweep")),
    ("fit", "identify stiffness/friction parameters from measured static shapes",
     _lazy("cli._workflows", "configure_fit"), _lazy("cli._workflows", "run_fit")),
]


def build_parser() -> argparse.ArgumentParser:
    from .._config import __version__

    parser = _Parser(prog=PROG, description="cr_jax: cable-driven continuum robot simulator "
                     "(Rone & Ben-Tzvi 2014 virtual-power model, corrected)")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, help_text, configure, run in SUBCOMMANDS:
        p = sub.add_parser(name, help=help_text, description=help_text)
        configure(p)
        p.set_defaults(run=run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 2 bad input, 3 not converged)."""
    enable_compilation_cache()
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        return int(args.run(args))
    except (UsageError, ValueError) as err:
        return _error(str(err))
    except SystemExit as stop:  # --help and --version
        code = stop.code
        return code if isinstance(code, int) else (0 if code is None else EXIT_USAGE)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
