"""Benchmark of `cr_jax.simulate` on the paper's three dynamic cases (8-disk robot, 1 s each).

    zero   zero actuation, released from beta = -0.001 1/m (no damping: the paper's undamped case)
    c1     5 N step in cable 1 from the zero-tension equilibrium, friction and damping
    c2     5 N step in cable 2 from the zero-tension equilibrium, friction and damping

For each case, solver and rtol: median wall time of a full `simulate` call (1 kHz output
samples, energy bookkeeping, initial equilibrium solve included) after compilation, i.e. the wall
time per simulated second; the steps taken (accepted + rejected) and the wall time per step
(median / steps, initial equilibrium and output included); and the compile time (first call
minus the median). The statics solve used for the initial equilibrium is compiled once up
front and reported separately. Also prints a few physics numbers of the c1 run (first motion,
tip at 1 s, statics bounds) for the report.

    python scripts/bench_dynamics.py [--solvers tsit5,dopri8,kvaerno5] [--rtols 1e-6,1e-8]
                                     [--cases zero,c1,c2] [--frictions sat,stiction]
                                     [--repeats 3] [--json FILE]

`--frictions` runs each row with each friction law (default: the paper's "sat"); "stiction"
adds a presliding state per contact to the integrated state.

Target: c1 at rtol 1e-6 in <= 0.08 s per simulated second, compile <= 10 s.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import cr_jax as cr

CASES = {
    "zero": dict(tensions=[0.0, 0.0, 0.0], initial="straight", damping=False),
    "c1": dict(tensions=[5.0, 0.0, 0.0], initial="equilibrium", damping=True),
    "c2": dict(tensions=[0.0, 5.0, 0.0], initial="equilibrium", damping=True),
}
TARGET_S, TARGET_COMPILE_S = 0.08, 10.0


def run_once(robot, case, solver, rtol, friction="sat"):
    c = CASES[case]
    t = time.perf_counter()
    res = cr.simulate(
        robot,
        c["tensions"],
        1.0,
        initial=c["initial"],
        model=cr.ModelOptions(friction=friction, damping=c["damping"]),
        integrator=cr.Integrator(rtol=rtol, solver=solver), throw=False,
    )
    jax.block_until_ready(res.q)
    return time.perf_counter() - t, res


def physics_summary(robot, res):
    """A few numbers of the 5 N cable-1 response to put beside the paper's."""
    ts = np.asarray(res.ts)
    tip = np.asarray(res.tip_position)
    x = tip[:, 0]
    i_max = int(np.argmax(x[ts < 0.3]))
    # The first motion: the middle disks dip (x0 decreases) before the robot curls up.
    dx = np.asarray(res.disk_positions)[ts < 0.05, :, 0] - np.asarray(res.disk_positions)[0, :, 0]
    i_min, disk = np.unravel_index(np.argmin(dx), dx.shape)
    tensions = jnp.array([5.0, 0.0, 0.0])
    bounds = {
        m: 1e3 * np.asarray(cr.solve_statics(robot, tensions, friction_bound=m).tip_position)
        for m in ("none", "loading", "unloading")
    }
    return {
        "initial_dip_to_s": float(ts[i_min]), "initial_dip_mm": float(1e3 * dx[i_min, disk]),
        "initial_dip_disk": int(disk) + 1,
        "first_peak_at_s": float(ts[i_max]), "first_peak_tip_x_mm": float(1e3 * x[i_max]),
        "tip_at_1s_mm": (1e3 * tip[-1]).tolist(),
        "static_tip_mm": {k: v.tolist() for k, v in bounds.items()},
        "friction_loss_J": float(res.energies.friction_loss[-1]),
        "damping_loss_J": float(res.energies.damping_loss[-1]),
        "energy_balance_error_J": float(np.max(np.abs(np.asarray(res.energies.balance_error)))),
    }


def _row(robot, case, solver, rtol, friction, repeats, compiled, key):
    """One benchmark row: median of `repeats` runs after a first (compiling) one."""
    first, res = run_once(robot, case, solver, rtol, friction)
    times = [run_once(robot, case, solver, rtol, friction)[0] for _ in range(repeats)]
    med = statistics.median(times)
    compile_s = first - med if key not in compiled else 0.0
    compiled.setdefault(key, compile_s)
    per_step = 1e6 * med / max(res.stats["num_steps"], 1)
    row = dict(case=case, friction=friction, solver=solver, rtol=rtol, wall_s=med,
               runs_s=times, compile_s=compiled[key], **res.stats, status=res.message,
               us_per_step=per_step)
    print(f"{case:5s} {friction:8s} {solver:9s} {rtol:7.0e} {med:11.3f} "
          f"{res.stats['num_steps']:7d} {res.stats['num_rejected_steps']:8d} {per_step:8.1f} "
          f"{compiled[key]:8.1f}  {res.message}", flush=True)
    return row, res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--solvers", default="tsit5,dopri8,kvaerno5")
    ap.add_argument("--rtols", default="1e-6,1e-8")
    ap.add_argument("--cases", default="zero,c1,c2")
    ap.add_argument("--frictions", default="sat")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", metavar="FILE", default=None)
    args = ap.parse_args(argv)
    solvers = args.solvers.split(",")
    rtols = [float(r) for r in args.rtols.split(",")]
    cases = args.cases.split(",")
    frictions = args.frictions.split(",")
    robot = cr.paper_robot()

    t = time.perf_counter()
    cr.initial_state(robot, "equilibrium")
    statics_compile = time.perf_counter() - t
    print(f"# jax {jax.__version__}, {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.1f}; statics (initial equilibrium) first call "
          f"{statics_compile:.1f} s", flush=True)
    print(f"{'case':5s} {'friction':8s} {'solver':9s} {'rtol':>7s} {'wall/sim-s':>11s} "
          f"{'steps':>7s} {'rejected':>8s} {'us/step':>8s} {'compile':>8s}  status", flush=True)
    rows, physics = [], None
    for solver in solvers:
        compiled = {}  # rtol is traced: one compile per (solver, case options, friction law)
        for case in cases:
            for friction in frictions:
                for rtol in rtols:
                    key = (CASES[case]["damping"], friction)
                    row, res = _row(robot, case, solver, rtol, friction, args.repeats, compiled,
                                    key)
                    rows.append(row)
                    if case == "c1" and friction == "sat" and physics is None and res.success:
                        physics = physics_summary(robot, res)
    target = [r for r in rows if r["case"] == "c1" and r["rtol"] == 1e-6
              and r["friction"] == "sat"]
    if target:
        best = min(target, key=lambda r: r["wall_s"])
        verdict = (
            "met"
            if best["wall_s"] <= TARGET_S and best["compile_s"] <= TARGET_COMPILE_S
            else "NOT met"
        )
        print(
            f"# target (c1, rtol 1e-6, <= {TARGET_S} s/sim-s, compile <= {TARGET_COMPILE_S} s): "
            f"{verdict}; best {best['solver']}: {best['wall_s']:.3f} s, compile "
            f"{best['compile_s']:.1f} s"
        )
    if physics is not None:
        print("# c1 physics:", json.dumps(physics))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rows": rows, "physics_c1": physics, "statics_compile_s": statics_compile,
                       "load_average": os.getloadavg()}, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
