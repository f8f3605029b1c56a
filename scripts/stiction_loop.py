"""The hysteresis loop of the dynamics with the "stiction" friction law beside the static
friction bounds (`hysteresis_loop`) and the statics with friction history
(`solve_statics_history`): a slow tension cycle 0 -> T_max -> 0 in cable 1 with holds at the
corners.

    python scripts/stiction_loop.py [--ramp 5] [--hold 2.5] [--max-tension 10] [--plot FILE]

Cable 1 rises to `--max-tension` over `--ramp` s (a raised cosine), is held `--hold` s, falls
back to 0 over `--ramp` s and is held again. Prints, for the loading and the unloading branch,
the largest distance of the dynamic tip bending angle from the static bound as a fraction of
the widest band, where the contacts slide (the unloading branch below `--sliding-below` of the
maximum); the tension at which the unloading dynamics reach the unloading bound after the
reversal; the largest distance of either branch from the history statics; and the rest at the
end of each hold (the mean over `WINDOW` s, the robot rings at its first mode for seconds)
against the history statics at that corner. The paper's memoryless law ("sat") is run too: it
follows the frictionless curve. Paper robot unless `--disks` is given.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import cr_jax as cr

#: s: the rest at a corner is the mean tip angle over this window before the hold ends (ten
#: periods of the paper robot's first mode, 4.87 Hz).
WINDOW = 2.05


def cycle(ramp: float, hold: float, peak: float):
    """Cable-1 tension 0 -> peak over `ramp` s (a raised cosine), held `hold` s, back to 0 over
    `ramp` s, held `hold` s."""

    def tensions(t):
        up = jnp.clip(t / ramp, 0.0, 1.0)
        down = jnp.clip((t - ramp - hold) / ramp, 0.0, 1.0)
        value = 0.5 * peak * ((1.0 - jnp.cos(jnp.pi * up)) - (1.0 - jnp.cos(jnp.pi * down)))
        return jnp.stack([value, 0.0 * value, 0.0 * value])

    return cr.FunctionTension(tensions, 3)


def tip_angle(rotations) -> np.ndarray:
    """Bending angle of the tip (deg) from its rotations (K, 3, 3): the angle of the tip's
    axis from z0 toward x0, which grows monotonically as the robot curls (tip x does not:
    past ~90° it falls again)."""
    r = np.asarray(rotations)  # (K, 3, 3) along a continuous path: unwrapped past 180°
    return np.degrees(np.unwrap(np.arctan2(r[..., 0, 2], r[..., 2, 2])))


def branches(res, ramp: float, hold: float, grid: np.ndarray, signal: np.ndarray):
    """`signal` (T,) of the loading and the unloading ramp of the cycle at the tensions
    `grid`."""
    ts = np.asarray(res.ts)
    applied = np.asarray(res.applied_tensions[:, 0])
    up, down = ts <= ramp, (ts > ramp + hold) & (ts <= 2 * ramp + hold)
    return (np.interp(grid, applied[up], signal[up]),
            np.interp(grid, applied[down][::-1], signal[down][::-1]))


def corner_rests(res, ramp: float, hold: float, signal: np.ndarray) -> np.ndarray:
    """The rest of `signal` (T,) at the end of both holds (2,): its mean over `WINDOW` s."""
    ts = np.asarray(res.ts)
    ends = (ramp + hold, 2 * (ramp + hold))
    return np.array([np.mean(signal[(ts > end - WINDOW - 1e-9) & (ts <= end + 1e-9)])
                     for end in ends])


def history_loop(robot: cr.Robot, grid: np.ndarray):
    """Tip bending angle (deg) and tip x (m) of `solve_statics_history` up the tensions `grid`
    and back down ((2, G) each: loading, unloading at the grid's tensions)."""
    t1 = np.concatenate([grid, grid[::-1][1:]])
    sol = cr.solve_statics_history(robot, np.stack([t1, 0 * t1, 0 * t1], axis=-1))
    if not sol.all_success:
        raise RuntimeError("solve_statics_history did not converge on the cycle")
    rotations = jax.vmap(lambda q: cr.model.forward_kinematics(
        q, robot.segment_length).rotations[-1])(sol.q)
    g = grid.size
    angle, x = tip_angle(rotations), np.asarray(sol.tip_position[:, 0])
    return (np.stack([angle[:g], angle[g - 1:][::-1]]), np.stack([x[:g], x[g - 1:][::-1]]))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ramp", type=float, default=5.0, help="each ramp, s (default 5)")
    p.add_argument("--hold", type=float, default=2.5, help="each hold, s (default 2.5)")
    p.add_argument("--max-tension", type=float, default=10.0, help="N (default 10)")
    p.add_argument("--disks", type=int, default=8, help="number of disks (default 8)")
    p.add_argument("--solver", default="tsit5", help="integrator (default tsit5)")
    p.add_argument("--rtol", type=float, default=1e-5, help="its rtol (default 1e-5)")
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
    history = history_loop(robot, grid)
    duration = 2 * (args.ramp + args.hold)
    print(f"paper robot, {args.disks} disks; cycle 0 -> {args.max_tension:g} -> 0 N, ramps of "
          f"{args.ramp:g} s, holds of {args.hold:g} s; widest static band {band:.3f} deg (tip "
          f"bending angle)")
    integrator = cr.Integrator(solver=args.solver, rtol=args.rtol)
    results = {}
    for law in ("stiction", "sat"):
        start = time.perf_counter()
        res = cr.simulate(robot, cycle(args.ramp, args.hold, args.max_tension), duration,
                          sample_rate=200, model=cr.ModelOptions(friction=law),
                          integrator=integrator, throw=True)
        wall = time.perf_counter() - start
        signal = tip_angle(np.asarray(res.disk_rotations)[:, -1])
        x_up, x_down = branches(res, args.ramp, args.hold, grid, signal)
        x_tip = branches(res, args.ramp, args.hold, grid, np.asarray(res.tip_position[:, 0]))
        rests = corner_rests(res, args.ramp, args.hold, signal)
        results[law] = (x_up, x_down, x_tip, rests)
        sliding = grid <= args.sliding_below * args.max_tension
        dev_up = np.max(np.abs(x_up - lo)) / band
        dev_down = np.max(np.abs(x_down - hi)[sliding]) / band
        print(f"{law:9s} {args.solver} steps {res.stats['num_steps']:6d}, wall {wall:5.1f} s "
              f"(with compilation); max distance from the bound / band: loading {dev_up:.3f}, "
              f"unloading (T <= {args.sliding_below * args.max_tension:g} N) {dev_down:.3f}")
        if law == "stiction":
            near = np.abs(x_down - hi) < 0.05 * band
            reached = grid[near].max() if np.any(near) else float("nan")
            print(f"          after the reversal the tip reaches the unloading bound (5 % of "
                  f"the band) at {reached:.2f} N")
        from_history = np.abs(np.stack([x_up, x_down]) - history[0]) / band
        corners = (rests - history[0][[0, 1], [-1, 0]]) / band
        print(f"          from the history statics / band: loading {from_history[0].max():.3f}"
              f", unloading {from_history[1].max():.3f}; rests at the end of the holds at "
              f"{args.max_tension:g} N and 0 N: {corners[0]:+.4f}, {corners[1]:+.4f}")
    if args.plot:
        _plot(args.plot, grid, (lo, hi), np.asarray(loop.tip_position)[:, 0], steps, history,
              results)


def _plot(path, grid, bounds, x_static, steps, history, results) -> None:
    """Tip bending angle and tip x against the tension: statics bounds, history statics and
    dynamics (with the rests at the corners)."""
    fig, (ax_angle, ax_x) = cr.plotting.new_figure(
        2, title="tension cycle in cable 1 with holds: dynamics beside the statics")
    x_bounds = (x_static[:steps], x_static[steps:][::-1])
    corners = np.array([grid[-1], grid[0]])
    for ax, (lo, hi), index, unit in ((ax_angle, bounds, 0, "tip bending angle (deg)"),
                                      (ax_x, x_bounds, 1, "tip x (m)")):
        ax.plot(grid, lo, "k--", lw=1.5, label="statics, loading bound")
        ax.plot(grid, hi, "k:", lw=1.5, label="statics, unloading bound")
        ax.plot(grid, history[index][0], "-", color="0.6", lw=3, alpha=0.6,
                label="statics with friction history")
        ax.plot(grid, history[index][1], "-", color="0.6", lw=3, alpha=0.6)
        for law, colors in (("stiction", ("C0", "C1")), ("sat", ("C3", "C2"))):
            up, down = results[law][:2] if index == 0 else results[law][2]
            name = "stiction law" if law == "stiction" else "paper's law"
            ax.plot(grid, up, "-", color=colors[0], lw=1, label=f"{name}, loading")
            ax.plot(grid, down, "-", color=colors[1], lw=1, label=f"{name}, unloading")
            if index == 0:
                ax.plot(corners, results[law][3], "o", color=colors[0], ms=4,
                        label=f"{name}, rest at the end of the holds")
        ax.set_xlabel("tension in cable 1 (N)")
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3)
    ax_angle.legend(fontsize="small")
    cr.plotting.save_figure(fig, path)
    print(f"plot: {path}")


if __name__ == "__main__":
    main()
