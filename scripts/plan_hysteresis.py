"""Path following with hysteresis compensation on the paper robot (`cr.plan_path`): a circle of
30 mm radius in the tip's x-y, one turn forward and the same turn back, planned through the
statics with friction history (compensated) and point by point on the frictionless robot
(memoryless), both replayed through `cr.solve_statics_history`.

    XLA_FLAGS=--xla_cpu_multi_thread_eigen=false taskset -c 1 \
        python scripts/plan_hysteresis.py [--radius 0.03] [--turn-rows 48] \
        [--approach-rows 10] [--pretension 0] [--repeats 3] [--figure FILE]

The circle is centred on the tip at rest under `--pretension` N in every cable (default 0:
the tip sagging under gravity, along -x), the contacts unstressed. The path runs from that
centre out to the circle at angle 0 (`--approach-rows`), around it counter-clockwise
(`--turn-rows`), and back around it clockwise to angle 0. Prints the largest and the RMS tip
error (mm) of both replays, the hysteresis width (the largest distance between the memoryless
replay's tips at the same target point going forward and coming back: the same tensions, two
tips), the largest difference between the compensated plan's tensions at those two passes,
the time of the first call of each plan (compile and run) and the median of `--repeats` later
calls, and the median time of the replay alone (part of each plan's time).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import cr_jax as cr


def circle_path(centre, radius: float, approach: int, turn: int) -> np.ndarray:
    """Target (approach + 2 turn, 2) m: out from `centre` to the circle at angle 0, one turn
    counter-clockwise, one turn back."""
    out = centre + np.outer(np.linspace(radius / approach, radius, approach), [1.0, 0.0])
    theta = np.linspace(0.0, 2.0 * np.pi, turn + 1)[1:]
    forward = centre + radius * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    back_theta = theta[::-1][1:]  # from the end of the forward turn back to angle 0
    back = centre + radius * np.stack([np.cos(back_theta), np.sin(back_theta)], axis=-1)
    return np.concatenate([out, forward, back, centre[None] + [[radius, 0.0]]])


def timed(fn, repeats: int):
    """(result of the first call, its time s, median time s of `repeats` later calls)."""
    t = time.perf_counter()
    result = fn()
    first = time.perf_counter() - t
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return result, first, statistics.median(times) if times else float("nan")


def hysteresis_width(plan: cr.PathPlan, approach: int, turn: int) -> float:
    """The largest distance (m) between the replayed tips at the same target point of the
    forward and the backward turn."""
    tips = plan.tip_position[:, :2]
    forward = tips[approach:approach + turn]  # angles 2π/turn .. 2π
    back = tips[approach + turn:approach + 2 * turn][::-1]  # angles 0 .. 2π (2π/turn) back
    # forward[i] is the angle 2π (i + 1)/turn; back[::-1][i] is the angle 2π i/turn.
    return float(np.max(np.linalg.norm(forward[:-1] - back[1:], axis=1)))


def tension_gap(plan: cr.PathPlan, approach: int, turn: int) -> float:
    """The largest difference (N) between the tensions at the same target point going forward
    and coming back."""
    t = plan.tensions
    forward = t[approach:approach + turn]
    back = t[approach + turn:approach + 2 * turn][::-1]
    return float(np.max(np.abs(forward[:-1] - back[1:])))


def figure(path: str, target, plans) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ex, tx) = plt.subplots(1, 3, figsize=(15, 4.5))
    ax.plot(1e3 * target[:, 0], 1e3 * target[:, 1], "k-", lw=4, alpha=0.25, label="target")
    for name, plan, style in plans:
        ax.plot(1e3 * plan.tip_position[:, 0], 1e3 * plan.tip_position[:, 1], style,
                label=f"{name}, replayed")
        ex.semilogy(1e3 * np.maximum(plan.tip_error, 1e-9), style, label=name)
        for j in range(plan.tensions.shape[1]):
            tx.plot(plan.tensions[:, j], style, color=f"C{j}",
                    label=f"cable {j + 1}" if style == "-" else None)
    ax.set(xlabel="tip x (mm)", ylabel="tip y (mm)", aspect="equal",
           title="tip through the history statics")
    ex.set(xlabel="row", ylabel="tip error (mm)", title="distance from the target")
    tx.set(xlabel="row", ylabel="tension (N)",
           title="tensions: compensated (solid), memoryless (dashed)")
    ax.legend(fontsize=8)
    ex.legend(fontsize=8)
    tx.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"figure: {path}")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--radius", type=float, default=0.03)
    parser.add_argument("--turn-rows", type=int, default=48)
    parser.add_argument("--approach-rows", type=int, default=10)
    parser.add_argument("--pretension", type=float, default=0.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--figure", default=None)
    args = parser.parse_args(argv)

    robot = cr.paper_robot()
    start = np.full(robot.n_cables, args.pretension)
    rest = cr.solve_statics(robot, start, friction_bound="none")
    centre = np.asarray(rest.tip_position)[:2]
    target = circle_path(centre, args.radius, args.approach_rows, args.turn_rows)
    print(f"paper robot; circle of {1e3 * args.radius:g} mm about the tip at rest under "
          f"{args.pretension:g} N, ({1e3 * centre[0]:.2f}, {1e3 * centre[1]:.2f}) mm; "
          f"K = {len(target)} rows")

    rows = []
    plans = []
    for name, compensate in (("compensated", True), ("memoryless", False)):
        plan, first, median = timed(
            lambda c=compensate: cr.plan_path(robot, target, start=start, compensate=c),
            args.repeats)
        plans.append((name, plan, "-" if compensate else "--"))
        e = 1e3 * plan.tip_error
        rows.append((name, float(np.max(e)), float(np.sqrt(np.mean(e * e))),
                     1e3 * hysteresis_width(plan, args.approach_rows, args.turn_rows),
                     tension_gap(plan, args.approach_rows, args.turn_rows), first, median,
                     int(np.sum(plan.steps)), plan.message))

    print(f"{'plan':<12} {'max err mm':>10} {'RMS err mm':>10} {'fwd/back tip mm':>15} "
          f"{'fwd/back T N':>12} {'first s':>8} {'median s':>8} {'solves':>6}")
    for name, emax, erms, width, gap, first, median, solves, _ in rows:
        print(f"{name:<12} {emax:>10.4g} {erms:>10.4g} {width:>15.4g} {gap:>12.4g} "
              f"{first:>8.2f} {median:>8.2f} {solves:>6d}")
    for name, *_, message in rows:
        print(f"{name}: {message}")
    plan = plans[0][1]
    _, _, replay = timed(lambda: cr.solve_statics_history(
        robot, np.vstack([plan.start, plan.tensions])), args.repeats)
    print(f"of a plan's time, its replay through solve_statics_history: {replay:.2f} s (median)")
    print(f"hysteresis width (memoryless replay, same tensions forward and back): "
          f"{rows[1][3]:.3g} mm")
    if args.figure:
        figure(args.figure, target, plans)


if __name__ == "__main__":
    main()
