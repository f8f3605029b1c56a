"""`cr-jax paper`: reproduce the paper's results into a folder.

    cr-jax paper --out DIR [--quick] [--parts statics,dynamics] [--settle S] [--dpi N]

Statics: Table II, Fig. 17, cable 2 at 5 N, gravity only (`summary.json`, `report.md`);
dynamics: Figs. 6-11, 13, 14, 19 (`dynamics_summary.json`, `comparison.md`). Exit code 3 when
a solve or an integration failed (the files are still written).
"""

from __future__ import annotations

import argparse
import math
import pathlib

from .._paper import reproduce_dynamics, reproduce_statics
from ._common import EXIT_OK, check_at_least, exit_code, warn

HELP = "reproduce the paper's results (statics: Table II, Fig. 17; dynamics: Figs. 6-19)"
PARTS = ("statics", "dynamics")


def configure(p: argparse.ArgumentParser) -> None:
    """Add the `paper` arguments to a parser."""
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


def _parts(text: str) -> list[str]:
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if not parts or set(parts) - set(PARTS):
        raise ValueError(f"--parts: expected a comma-separated subset of {PARTS}, got {text!r}")
    return parts


def run(args) -> int:
    """Run `cr-jax paper`; returns the exit code (0 ok, 3 a solve or integration failed)."""
    out = pathlib.Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out: {out} exists and is not a directory")
    check_at_least("--dpi", args.dpi, 10)
    parts = _parts(args.parts)
    settle = 1.0 if args.quick else args.settle
    if not (math.isfinite(settle) and settle >= 1.0):
        raise ValueError(f"--settle must be >= 1 s (the plotted responses last 1 s), got "
                         f"{args.settle}")
    try:  # before computing: a folder that cannot be made fails now, not after the solves
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"--out: cannot create the folder {out}: {err.strerror or err}") from err
    code = EXIT_OK
    try:
        if "statics" in parts:
            code = max(code, _statics_part(out, args))
        if "dynamics" in parts:
            code = max(code, _dynamics_part(out, args, settle))
    except OSError as err:
        raise ValueError(f"--out: cannot write to {out}: {err}") from err
    return code


def _statics_part(out: pathlib.Path, args) -> int:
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
        warn(f"checks failed: {', '.join(failed_checks)}")
    return _files_and_failures(summary, "solve(s) did not converge")


def _dynamics_part(out: pathlib.Path, args, settle: float) -> int:
    summary = reproduce_dynamics(out, settle_duration=settle, dpi=args.dpi, log=print)
    z, c1 = summary["zero_actuation"], summary["cable1_step"]
    print(f"paper dynamics reproduction written to {out}/ (comparison.md: paper beside cr_jax)")
    print(f"zero actuation: drop {z['drop_s']:.4f} s (paper 0.1342), spring up "
          f"{z['spring_up_s']:.4f} s (paper 0.1036); first in-plane mode "
          f"{z['first_mode_hz']:.3f} Hz between the FFT bins 3.6621 / 4.5776 Hz")
    statics = "/".join(f"{c1['static_tips_mm'][m][0]:.1f}"
                       for m in ("none", "loading", "unloading"))
    print(f"cable 1, 5 N: tip x mean over the last 0.5 s {c1['tip_late_mean_mm'][0]:.1f} mm; "
          f"static none/loading/unloading {statics} mm")
    st = summary["cable1_step_stiction"]
    print(f"cable 1, 5 N, stiction law: tip x mean over the last 0.5 s "
          f"{st['tip_late_mean_mm'][0]:.1f} mm, {100 * st['band_fraction_late_mean']:.0f} % of "
          f"the way from the loading to the unloading bound")
    return _files_and_failures(summary, "simulation(s) failed")


def _files_and_failures(summary, what: str) -> int:
    """Print the files written and the total time; warn about failures (exit code 3)."""
    print(f"files: {', '.join(summary['files'])}; total {summary['timings_s']['total_s']:.1f} s")
    failures = summary["failures"]
    return exit_code(f"{len(failures)} {what}: " + "; ".join(failures) if failures else None)
