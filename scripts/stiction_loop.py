"""The hysteresis loop of the dynamics with the "stiction" friction law beside the static
friction bounds (`hysteresis_loop`): a slow tension cycle 0 -> T_max -> 0 in cable 1.

    python scripts/stiction_loop.py [--period 10] [--max-tension 10] [--plot FILE]

Prints, for the loading and the unloading branch, the largest distance of the dynamic tip
bending angle from the static bound as a fraction of the widest band, where the contacts slide (the
unloading branch below `--sliding-below` of the maximum), and the tension at which the
unloading dynamics reach the unloading bound after the reversal. The paper's memoryless law
("sat") is run too: it follows the frictionless curve. Paper robot unless `--disks` is given.
"""

from __future__ import annotations

import argparse
import time

import jax.numpy as jnp
import numpy as np

import cr_jax as cr


def cycle(period: float, peak: float):
    """Cable-1 tension 0 -> peak -> 0 over `period` s as a raised cosine, zero after."""

    def tensions(t):
        phase = jnp.clip(t / period, 0.0, 1.0)
        value = 0.5 * peak * (1.0 - jnp.cos(2.0 * jnp.pi * phase))
        return jnp.stack([value, 0.0 * value, 0.0 * value])

    return cr.FunctionTension(tensions, 3)


def tip_angle(rotations) -> np.ndarray:
    """Bending angle of the tip (deg) from its rotations (K, 3, 3): the angle of the tip's
    axis from z0 toward x0, which grows monotonically as the robot curls (tip x does not:
    past ~90° it falls again)."""
    r = np.asarray(rotations)  # (K, 3, 3) along a continuous path: unwrapped past 180°
    return np.degrees(np.unwrap(np.arctan2(r[..., 0, 2], r[..., 2, 2])))


def branches(res, period: float, grid: np.ndarray, signal: np.ndarray):
    """`signal` (T,) of the loading and the unloading half of the cycle at the tensions
    `grid`."""
    ts, x = np.asarray(res.ts), signal
    applied = np.asarray(res.applied_tensions[:, 0])
    up, down = ts <= 0.5 * period, (ts > 0.5 * period) & (ts <= period)
    return (np.interp(grid, applied[up], x[up]),
            np.interp(grid, applied[down][::-1], x[down][::-1]))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--period", type=float, default=10.0, help="cycle time, s (default 10)")
    p.add_argument("--max-tension", type=float, default=10.0, help="N (default 10)")
    p.add_argument("--disks", type=int, default=8, help="number of disks (default 8)")
    p.add_argument("--rtol", type=float, default=1e-5, help="ROS34PW2 rtol (default 1e-5)")
    p.add_argument("--sliding-below", type=float, default=0.6,
                   help="fraction of the peak below which the unloading branch is compared")
    p.add_argument("--plot", default=None, help="write the loop figure to this file")
    args = p.parse_args()

    robot = cr.paper_robot(n_disks=args.disks)
    steps = 41
    loop = cr.hysteresis_loop(robot, 1, args.max_tension, steps)
    grid = np.asarray(loop.tensions)[:steps, 0]
    angle = tip_angle(loop.tip_rotation)
    lo, hi = angle[:steps], angle[steps:][::-1]
    band = float(np.max(hi - lo))
    print(f"paper robot, {args.disks} disks; cycle 0 -> {args.max_tension:g} -> 0 N in "
          f"{args.period:g} s; widest static band {band:.3f} deg (tip bending angle)")
    integrator = cr.Integrator(solver="ros34pw2", rtol=args.rtol)
    results = {}
    for law in ("stiction", "sat"):
        start = time.perf_counter()
        res = cr.simulate(robot, cycle(args.period, args.max_tension), args.period,
                          sample_rate=200, model=cr.ModelOptions(friction=law),
                          integrator=integrator, throw=True)
        wall = time.perf_counter() - start
        x_up, x_down = branches(res, args.period, grid,
                                tip_angle(np.asarray(res.disk_rotations)[:, -1]))
        x_tip = branches(res, args.period, grid, np.asarray(res.tip_position[:, 0]))
        results[law] = (x_up, x_down, x_tip)
        sliding = grid <= args.sliding_below * args.max_tension
        dev_up = np.max(np.abs(x_up - lo)) / band
        dev_down = np.max(np.abs(x_down - hi)[sliding]) / band
        print(f"{law:9s} steps {res.stats['num_steps']:6d}, wall {wall:5.1f} s (with "
              f"compilation); max distance from the bound / band: loading {dev_up:.3f}, "
              f"unloading (T <= {args.sliding_below * args.max_tension:g} N) {dev_down:.3f}")
        if law == "stiction":
            near = np.abs(x_down - hi) < 0.05 * band
            reached = grid[near].max() if np.any(near) else float("nan")
            print(f"          after the reversal the tip reaches the unloading bound (5 % of "
                  f"the band) at {reached:.2f} N")
    if args.plot:
        _plot(args.plot, grid, (lo, hi), np.asarray(loop.tip_position)[:, 0], steps, results)


def _plot(path, grid, bounds, x_static, steps, results) -> None:
    """Tip bending angle and tip x against the tension: statics bounds and dynamics."""
    fig, (ax_angle, ax_x) = cr.plotting.new_figure(
        2, title="slow tension cycle in cable 1: dynamics beside the static friction bounds")
    x_bounds = (x_static[:steps], x_static[steps:][::-1])
    for ax, (lo, hi), index, unit in ((ax_angle, bounds, 0, "tip bending angle (deg)"),
                                      (ax_x, x_bounds, 2, "tip x (m)")):
        ax.plot(grid, lo, "k--", lw=1.5, label="statics, loading bound")
        ax.plot(grid, hi, "k:", lw=1.5, label="statics, unloading bound")
        for law, colors in (("stiction", ("C0", "C1")), ("sat", ("C3", "C2"))):
            up, down = results[law][:2] if index == 0 else results[law][2]
            name = "stiction law" if law == "stiction" else "paper's law"
            ax.plot(grid, up, "-", color=colors[0], lw=1, label=f"{name}, loading")
            ax.plot(grid, down, "-", color=colors[1], lw=1, label=f"{name}, unloading")
        ax.set_xlabel("tension in cable 1 (N)")
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3)
    ax_angle.legend(fontsize="small")
    cr.plotting.save_figure(fig, path)
    print(f"plot: {path}")


if __name__ == "__main__":
    main()
