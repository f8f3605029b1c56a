"""Step counts of Tsit5 and ROS34PW2 for displacement-driven runs with tendons of growing
axial stiffness E_t A_t (what stiff tendons do to the step size; issue 11 §2).

    python scripts/tendon_steps.py [--stiffness 1e3 1e4 1e5] [--duration 0.2] [--disks 8]

The paper robot (or its first `--disks` disks), pre-tension 1 N (every cable taut), a 1 mm
step of cable 1 at t = 0, the paper's friction (or `--friction`), its damping and rtol 1e-6;
`--baseline` also runs the tension step to the final tensions from the same start (the
zero-input equilibrium), for comparison. Prints
one line per (stiffness, solver): steps, rejected steps, the final base tensions and the wall
time (the first run of each solver includes its compilation).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import cr_jax as cr


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--stiffness", type=float, nargs="+", default=[1e3, 1e4, 1e5])
    p.add_argument("--duration", type=float, default=0.2)
    p.add_argument("--disks", type=int, default=8)
    p.add_argument("--solvers", nargs="+", default=["tsit5", "ros34pw2"])
    p.add_argument("--max-steps", type=int, default=400_000)
    p.add_argument("--friction", default="sat", help="friction law (default: the paper's)")
    p.add_argument("--baseline", action="store_true",
                   help="also run the tension-driven step to the same final tensions")
    args = p.parse_args()
    model = cr.ModelOptions(friction=args.friction)
    for solver in args.solvers:
        integrator = cr.Integrator(solver=solver, rtol=1e-6, max_steps=args.max_steps)
        for k in args.stiffness:
            robot = cr.paper_robot(n_disks=args.disks, tendon_stiffness=k)
            start = time.perf_counter()
            res = cr.simulate(
                robot,
                cr.Displacements(cr.StepDisplacement([1e-3, 0.0, 0.0]), pretension=1.0),
                args.duration,
                sample_rate=1000.0,
                model=model,
                integrator=integrator, throw=False,
            )
            res.q.block_until_ready()
            wall = time.perf_counter() - start
            tensions = np.asarray(res.applied_tensions)[np.asarray(res.reached)][-1]
            print(f"E_t A_t = {k:8.0f} N  {solver:9s} steps {int(res.num_steps):7d} "
                  f"(rejected {int(res.num_rejected_steps):6d})  T_end = "
                  f"{np.array2string(tensions, precision=3)} N  {res.message}  "
                  f"wall {wall:.1f} s", flush=True)
            if args.baseline:  # the tension step to the same tensions, from the same start
                rest = cr.solve_statics(
                    robot, cr.Displacements(np.zeros(3), pretension=1.0), friction_bound="none"
                )
                base = cr.simulate(
                    robot,
                    cr.StepTension(tensions),
                    args.duration,
                    initial=rest,
                    model=model,
                    integrator=integrator, throw=False,
                )
                print(
                    f"    tension step to T_end: steps {int(base.num_steps):7d} "
                    f"(rejected {int(base.num_rejected_steps):6d})",
                    flush=True,
                )


if __name__ == "__main__":
    main()
