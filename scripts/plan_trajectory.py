"""Trajectory optimisation through the dynamics (`cr.optimise_trajectory`) on the paper robot
with its own light damping and friction (μ = 0.15).

Cases:

    p2p     point-to-point: the tip from its zero-tension equilibrium to the frictionless
            equilibrium under --goal-tensions (default [3, 0, 0] N) in --move s (0.2), then
            --settle s (1.0) of settling. The optimised profile (knots over the move, the goal
            weighted after it) against the plain step and a linear ramp over the move to the
            goal tensions: peak-to-peak residual tip vibration after the move (largest over x,
            y, z of max - min), all replayed by an independent tight `cr.simulate` (Kvaerno5,
            rtol 1e-8). Both optimisers (projected Levenberg-Marquardt, forward mode; projected
            Adam, reverse mode) with their compile + solve wall time and steps.
    circle  a 1 Hz tip circle of --radius m (0.02) about the zero-tension tip, one period from
            rest at its first point: tracking RMSE of the optimised profile against the
            quasi-static feedforward (memoryless `cr.plan_path` at every sample, as a sampled
            profile), both replayed by the tight `cr.simulate` ("smooth" friction).

    python scripts/plan_trajectory.py [--case p2p|circle] [--methods levenberg-marquardt,adam]
        [--knots 11] [--steps 15] [--adam-steps 60] [--figure PATH] [--json PATH]

The optimisation and the replays use the "smooth" friction law (C¹, for the derivatives); the
replays with the paper's "sat" law are printed too.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

import cr_jax as cr

REPLAY = cr.Integrator(solver="kvaerno5", rtol=1e-8)
SAMPLE = 5e-3  # s between target samples


def replay(robot, profile, times, friction="smooth", initial="equilibrium"):
    """The tip (T, 3) of `profile` at `times` by the tight independent integration."""
    res = cr.simulate(robot, profile, times, model=cr.ModelOptions(friction=friction),
                      integrator=REPLAY, initial=initial, throw=False)
    if not res.success:
        raise SystemExit(f"replay failed: {res.message}")
    return np.asarray(res.tip_position)


def residual_pp(tip, times, after) -> float:
    """Peak-to-peak (m) of the tip after `after` s: the largest max - min over x, y, z."""
    seg = tip[times >= after]
    return float(np.max(seg.max(axis=0) - seg.min(axis=0)))


def compare_optimisers(plans):
    """Steps and wall time each optimiser took to reach the highest final cost among them."""
    if len(plans) < 2:
        return
    level = max(p.cost for p in plans.values())
    print(f"\nto reach cost {level:.3g} m² (RMS {1e3 * np.sqrt(level):.3g} mm):")
    for method, p in plans.items():
        k = int(np.argmax(p.cost_history <= level * (1 + 1e-12)))
        first = p.cost_time[0]
        print(f"  {method:20s} {k:4d} steps, {p.cost_time[k] - first:7.1f} s after the first "
              f"evaluation ({first:.1f} s: setup + compile + first evaluation), "
              f"{(p.cost_time[-1] - first) / max(p.num_steps, 1):.2f} s/step")


def p2p(args, robot):
    goal_t = np.asarray(args.goal_tensions, dtype=float)
    goal = np.asarray(cr.solve_statics(robot, goal_t, friction_bound="none").tip_position)
    horizon = args.move + args.settle
    ts = np.round(np.arange(1, int(round(horizon / SAMPLE)) + 1) * SAMPLE, 12)
    weights = np.where(ts >= args.move - 1e-12, 1.0, args.move_weight)
    target = np.repeat(goal[None], ts.size, axis=0)
    out = {"goal_tip_mm": (1e3 * goal).tolist(), "goal_tensions": goal_t.tolist()}
    dense = np.linspace(0.0, horizon, int(round(horizon / 1e-3)) + 1)
    rows = {"step": cr.StepTension(goal_t, 0.0),
            "ramp": cr.RampTension(goal_t, args.move)}
    plans = {}
    for method in args.methods:
        opt = cr.TrajectoryOptions(knots=args.knots, method=method, rate_penalty=args.rate,
                                   max_steps=args.steps if method != "adam" else args.adam_steps)
        plan = cr.optimise_trajectory(robot, ts, target, horizon=args.move, weights=weights,
                                      guess=np.repeat(goal_t[None], args.knots - 1, 0),
                                      options=opt)
        plans[method] = plan
        rows[f"optimised ({method})"] = plan.profile
        print(f"{method}: {plan.message}; wall {plan.solve_time:.1f} s (compile included)")
        out[method] = {"steps": plan.num_steps, "wall_s": plan.solve_time,
                       "cost_history": plan.cost_history.tolist(),
                       "cost_time": plan.cost_time.tolist(), "status": plan.status,
                       "knots": np.asarray(plan.profile.values).tolist()}
    compare_optimisers(plans)
    print(f"\n{'profile':28s} {'p-p smooth mm':>14s} {'p-p sat mm':>11s} {'final err mm':>13s}")
    tips = {}
    for name, prof in rows.items():
        began = time.perf_counter()
        tip = replay(robot, prof, dense)
        sat = replay(robot, prof, dense, "sat")
        tips[name] = tip
        pp, pps = residual_pp(tip, dense, args.move), residual_pp(sat, dense, args.move)
        err = float(np.linalg.norm(tip[-1] - goal))
        print(f"{name:28s} {1e3 * pp:14.4f} {1e3 * pps:11.4f} {1e3 * err:13.4f}"
              f"   (replays {time.perf_counter() - began:.1f} s)")
        out[name] = {**out.get(name, {}), "pp_mm": 1e3 * pp, "pp_sat_mm": 1e3 * pps,
                     "final_error_mm": 1e3 * err}
    return out, dense, tips


def circle(args, robot):
    centre = np.asarray(cr.solve_statics(robot, np.zeros(3), friction_bound="none")
                        .tip_position)[:2]
    ts = np.round(np.arange(0, int(round(args.periods / SAMPLE)) + 1) * SAMPLE, 12)
    phase = 2 * np.pi * ts
    path = centre + args.radius * np.stack([np.cos(phase), np.sin(phase)], axis=-1)
    ff = cr.plan_path(robot, path, compensate=False)
    start = np.asarray(ff.tensions[0])
    rest = cr.solve_statics(robot, start, friction_bound="none")  # at rest on the circle
    qs = cr.SampledTension(ts, ff.tensions)
    opt = cr.TrajectoryOptions(knots=args.knots, rate_penalty=args.rate, max_steps=args.steps)
    began = time.perf_counter()
    plan = cr.optimise_trajectory(robot, ts[1:], path[1:], horizon=float(ts[-1]), start=start,
                                  options=opt)
    print(f"{plan.message}; wall {time.perf_counter() - began:.1f} s")
    out, tips = {}, {}
    for name, prof in (("quasi-static feedforward", qs), ("optimised", plan.profile)):
        tip = replay(robot, prof, ts, initial=rest)
        tips[name] = tip
        err = np.linalg.norm(tip[:, :2] - path, axis=1)
        rmse = float(np.sqrt(np.mean(err**2)))
        print(f"{name:26s} tracking RMSE {1e3 * rmse:.3f} mm, max {1e3 * err.max():.3f} mm")
        out[name] = {"rmse_mm": 1e3 * rmse, "max_mm": 1e3 * float(err.max())}
    out["ratio"] = out["quasi-static feedforward"]["rmse_mm"] / out["optimised"]["rmse_mm"]
    out["optimised"].update(steps=plan.num_steps, wall_s=plan.solve_time)
    print(f"RMSE ratio feedforward / optimised: {out['ratio']:.2f}")
    return out, ts, tips


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=("p2p", "circle"), default="p2p")
    ap.add_argument("--methods", default="levenberg-marquardt,adam")
    ap.add_argument("--goal-tensions", type=float, nargs=3, default=(3.0, 0.0, 0.0))
    ap.add_argument("--move", type=float, default=0.2)
    ap.add_argument("--settle", type=float, default=1.0)
    ap.add_argument("--move-weight", type=float, default=0.0)
    ap.add_argument("--knots", type=int, default=11)
    ap.add_argument("--rate", type=float, default=1e-12)
    ap.add_argument("--steps", type=int, default=15)
    ap.add_argument("--adam-steps", type=int, default=60)
    ap.add_argument("--radius", type=float, default=0.02)
    ap.add_argument("--periods", type=float, default=1.0)
    ap.add_argument("--n-disks", type=int, default=None)
    ap.add_argument("--figure", default=None)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    args.methods = [m for m in args.methods.split(",") if m]
    robot = cr.paper_robot() if args.n_disks is None else cr.paper_robot(n_disks=args.n_disks)
    out, ts, tips = (p2p if args.case == "p2p" else circle)(args, robot)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    if args.figure:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7, 4))
        for name, tip in tips.items():
            if args.case == "p2p":
                ax.plot(ts, 1e3 * tip[:, 0], label=name)
            else:
                ax.plot(1e3 * tip[:, 0], 1e3 * tip[:, 1], label=name)
        ax.set_xlabel("t (s)" if args.case == "p2p" else "tip x (mm)")
        ax.set_ylabel("tip x (mm)" if args.case == "p2p" else "tip y (mm)")
        if args.case == "circle":
            ax.set_aspect("equal")
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.figure, dpi=120)
    return 0


if __name__ == "__main__":
    sys.exit(main())
