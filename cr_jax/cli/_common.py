"""What every `cr-jax` subcommand shares: the exit codes, the parser that turns bad usage into
`UsageError`, one-line error and warning printing, the `--robot` / `--friction-iterations`
arguments, tension and option checks, output-path checks and strict JSON printing.

Conventions: a subcommand module has `HELP`, `configure(parser)` (adds its arguments) and
`run(args) -> int` (the exit code). Bad input raises `ValueError` (or `UsageError` from the
parser); `cr_jax.cli.main` prints it as one line `cr-jax: error: ...` and returns `EXIT_USAGE`.
A solve that does not converge still prints/writes its results and returns `EXIT_NOT_CONVERGED`.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from .._io import load_robot, to_jsonable
from .._model import Robot, paper_robot

EXIT_OK = 0
#: An unexpected exception (a bug), printed as one line by `cr_jax.cli.main`.
EXIT_INTERNAL = 1
EXIT_USAGE = 2
EXIT_NOT_CONVERGED = 3
PROG = "cr-jax"
#: Suffixes matplotlib writes for the `--plot` options of sweep and fit.
PLOT_SUFFIXES = (".png", ".pdf", ".svg")


class UsageError(Exception):
    """Bad command-line input; reported as one line on stderr with exit code 2."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse that raises `UsageError` instead of printing the usage and exiting."""

    def error(self, message):  # noqa: D401 - argparse API
        raise UsageError(f"{message} (see '{self.prog} --help')")


def one_line(message: str) -> str:
    """`message` with every run of white space (newlines included) folded to one space."""
    return " ".join(str(message).split())


def error(message: str) -> int:
    """Print `cr-jax: error: message` (one line) on stderr; returns `EXIT_USAGE`."""
    print(f"{PROG}: error: {one_line(message)}", file=sys.stderr)
    return EXIT_USAGE


def warn(message: str) -> None:
    """Print `cr-jax: warning: message` (one line) on stderr."""
    print(f"{PROG}: warning: {one_line(message)}", file=sys.stderr)


def exit_code(problem: str | None) -> int:
    """`EXIT_OK`, or for a result that did not converge (`problem` says what) a warning and
    `EXIT_NOT_CONVERGED`."""
    if problem is None:
        return EXIT_OK
    warn(problem)
    return EXIT_NOT_CONVERGED


def print_json(record: dict[str, Any]) -> None:
    """Print `record` as one line of strict JSON on stdout (arrays as lists, NaN/inf as null)."""
    print(json.dumps(to_jsonable(record), allow_nan=False))


# -- shared arguments ----------------------------------------------------------------------------
def add_robot_argument(parser: argparse.ArgumentParser) -> None:
    """`--robot FILE` (default: the paper's robot); read it with `robot_from_args`."""
    parser.add_argument(
        "--robot", metavar="FILE", default=None,
        help="robot description (.json or .toml, SI units, keys as in cr_jax.Robot); "
             "default: the paper's robot (Table I)",
    )


def robot_from_args(args) -> tuple[Robot, dict[str, Any]]:
    """(robot, description dict) from `--robot`; `ValueError` with a readable message if bad."""
    if args.robot is None:
        robot, source = paper_robot(), "paper_robot()"
    else:
        path = pathlib.Path(args.robot)
        if path.suffix.lower() not in (".json", ".toml"):
            raise ValueError(f"robot file {path}: expected a .json or .toml file")
        if path.is_dir():
            raise ValueError(f"robot file {path} is a directory, expected a file")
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


def add_friction_iterations_argument(parser: argparse.ArgumentParser) -> None:
    """`--friction-iterations K`; read it with `friction_iterations_from_args`."""
    parser.add_argument(
        "--friction-iterations", metavar="K", type=int, default=None,
        help="use the paper's friction fixed point with K iterations (1 = constant tension, the "
             "paper uses 3); default: its exact limit",
    )


def friction_iterations_from_args(args) -> int | None:
    """`--friction-iterations`: None (the exact friction limit) or K >= 1."""
    k = args.friction_iterations
    if k is not None:
        check_at_least("--friction-iterations", k, 1)
    return k


# -- checks --------------------------------------------------------------------------------------
def parse_tensions(robot: Robot, values: Sequence[float]) -> np.ndarray:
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


def check_at_least(option: str, value, minimum) -> None:
    """`ValueError` "OPTION must be >= MINIMUM, got VALUE" unless value >= minimum."""
    if not value >= minimum:
        raise ValueError(f"{option} must be >= {minimum}, got {value}")


def check_rtol(option: str, value: float) -> None:
    """A relative tolerance: finite and in (0, 1)."""
    if not (math.isfinite(value) and 0 < value < 1):
        raise ValueError(f"{option} must be in (0, 1), got {value}")


def check_sample_rate(option: str, value: float) -> None:
    """An output sample rate: finite and > 0 Hz."""
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{option} must be > 0 Hz, got {value}")


def output_path(option: str, value, suffixes: Sequence[str] | None = None) -> pathlib.Path:
    """The file an option names for writing, checked before anything is computed: its folder
    exists, it is not a folder, (if `suffixes` is given) it ends in one of them, and it can be
    opened for writing (a probe that leaves an existing file as it is and removes a new one), so
    a bad path never leaves the other outputs written and the command failed."""
    path = pathlib.Path(value)
    if suffixes and path.suffix.lower() not in suffixes and not _is_dir(option, path):
        raise ValueError(f"{option}: {path} should end in one of {', '.join(suffixes)}")
    if not _is_dir(option, path.parent):
        raise ValueError(f"{option}: directory {path.parent} does not exist")
    if _is_dir(option, path):
        raise ValueError(f"{option}: {path} is a directory, expected a file name")
    try:
        existed = path.exists()
        with path.open("ab"):
            pass
        if not existed:
            path.unlink()
    except (OSError, ValueError) as err:  # ValueError: a NUL byte in the name
        raise _cannot_write(option, path, err) from err
    return path


def _is_dir(option: str, path: pathlib.Path) -> bool:
    """`path.is_dir()`, with the errors it lets through as one-line `ValueError`s."""
    try:
        return path.is_dir()
    except (OSError, ValueError) as err:  # a name too long; a NUL byte
        raise _cannot_write(option, path, err) from err


def _cannot_write(option: str, path: pathlib.Path, err: Exception) -> ValueError:
    """The one-line error for an output path the system refuses."""
    return ValueError(f"{option}: cannot write {path}: {getattr(err, 'strerror', None) or err}")


def optional_output_path(option: str, value, suffixes: Sequence[str] | None = None):
    """`output_path` for an optional option: None when not given."""
    return None if value is None else output_path(option, value, suffixes)


def distinct_outputs(**paths) -> None:
    """`ValueError` if two output options (keyword: option name with `_` for `-`, value: path
    or None) name the same file, which the second write would overwrite."""
    seen: dict[pathlib.Path, str] = {}
    for key, path in paths.items():
        if path is None:
            continue
        option, resolved = "--" + key.replace("_", "-"), pathlib.Path(path).resolve()
        if resolved in seen:
            raise ValueError(f"{seen[resolved]} and {option} name the same file {path}")
        seen[resolved] = option


def write_or_fail(option: str, path, write) -> None:
    """Call `write()`; an `OSError` becomes `ValueError("OPTION: cannot write PATH: ...")`."""
    try:
        write()
    except OSError as err:
        raise ValueError(f"{option}: cannot write {path}: {err}") from err
