"""The `cr-jax` command line (`main`, the console script's entry point).

    cr-jax statics  --tensions T1 T2 T3 [...]          static equilibrium      (cli/_statics.py)
    cr-jax paper    --out DIR [--quick] [...]          the paper's results     (cli/_paper.py)
    cr-jax simulate --tensions ... --duration S [...]  step response           (cli/_simulate.py)
    cr-jax sweep    --cable J --to T1 --out F [...]    tension sweep           (cli/_sweep.py)
    cr-jax fit      DATA.csv --out F [...]             parameter fit           (cli/_fit.py)
    cr-jax plan     --circle R | --target F [...]      path following          (cli/_plan.py)

Exit codes: 0 success; 1 an internal error (a bug: one line `cr-jax: error: internal error:
TYPE: MESSAGE` on stderr instead of a traceback; please report it); 2 bad input (one line
`cr-jax: error: ...` on stderr, no traceback); 3 a solve did not converge or a result is not
plausible (the results are still printed/written, with `converged: false`). No input gives a
traceback; Ctrl-C (KeyboardInterrupt) still stops the program as usual.

Each subcommand module has `HELP`, `configure(parser)` and `run(args) -> int`; what they share
(exit codes, the parser class, error printing, the `--robot` argument, checks) is in
`cli/_common.py`. `SUBCOMMANDS` lists them in the order of `cr-jax --help`.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Sequence

from .._config import __version__, enable_compilation_cache
from . import _fit, _paper, _plan, _simulate, _statics, _sweep
from ._common import EXIT_INTERNAL, EXIT_USAGE, PROG, ArgumentParser, UsageError, error

#: (name, module) of each subcommand, in the order of `cr-jax --help`.
SUBCOMMANDS = (("statics", _statics), ("paper", _paper), ("simulate", _simulate),
               ("sweep", _sweep), ("fit", _fit), ("plan", _plan))


def build_parser() -> ArgumentParser:
    """The `cr-jax` parser with every subcommand; `args.run(args)` runs the chosen one."""
    parser = ArgumentParser(prog=PROG, description="cr_jax: cable-driven continuum robot "
                            "simulator (Rone & Ben-Tzvi 2014 virtual-power model, corrected)")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module in SUBCOMMANDS:
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.configure(p)
        p.set_defaults(run=module.run)
    return parser


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A warning of the library as one line on stderr (no source line, no traceback)."""
    print(f"cr-jax: warning: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 1 internal error, 2 bad input,
    3 not converged)."""
    enable_compilation_cache()
    try:
        args = build_parser().parse_args(argv)
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            return int(args.run(args))
    except (UsageError, ValueError) as err:
        return error(str(err))
    except SystemExit as stop:  # --help and --version
        code = stop.code
        return code if isinstance(code, int) else (0 if code is None else EXIT_USAGE)
    except Exception as err:  # noqa: BLE001 - the last line of defence: no traceback for users
        error(f"internal error: {type(err).__name__}: {err}")
        return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
