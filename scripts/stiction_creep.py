"""Creep of the stick-slip friction laws under the robot's own vibration (issue 30): the paper
robot with its own parameters, cable 1 ramped 0 -> 5 N over 8 s and held to 16 s.

    python -u scripts/stiction_creep.py [--laws dahl,stiction] [--damping 1,10]
        [--delta 1e-4,1e-5] [--rtol 1e-6] [--solver tsit5] [--save FILE.npz]
        [--precision 1e-4,1e-5,1e-6,1e-7]

The laws: "dahl", the Dahl-type law that "stiction" was before issue 30, defined here as a
user's presliding law (`Dahl`), which creeps; an alias of the library ("stiction", the
elasto-plastic law that holds, or "sat"); or "stiction:R_BA" for the stiction law with the
stick fraction `Robot.stick_fraction` = R_BA. For every combination of law, bending-damping
factor (x the paper robot's 1e-6 N m² s), presliding length δ (m) and rtol it prints the tip x
(mm) and its place in the static band (% of the band from the loading bound, from
`solve_statics` at the two bounds) at 8, 8.5, 9, 10, 12, 14 and 16 s, the rest position about
which the tip vibrates there (the mean over two periods), and the friction factors s of three
cable-1 contacts (proximal, middle, distal). Over the hold it cuts the tip's vibration into
cycles and prints, in bins of 1 s, the amplitude (peak to peak, mm), the change of s per cycle
and that change over amplitude·|s|: a Dahl-type state ratchets toward s = 0 by an amount
∝ amplitude·|s| on every cycle (a constant last column), a state in a true stick region does
not move. The walk under a dither about a held state inside the band, and the other checks of
issue 30 for either law: `python tests/test_stiction_hold.py LAW`. (A dither about the
loading bound itself is no test of creep: its rising half loads the contacts further along the
loading curve, 22 mm/N of tip x at 5 N, and leaves the rest state there, as a real contact
with static friction would.) `--precision` prints a work-precision table instead: steps, wall
time and the tip's error against Tsit5 at rtol 1e-10, per law and rtol.
"""

from __future__ import annotations

import argparse
import itertools
import time

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import cr_jax as cr

TABLE_TIMES = (8.0, 8.5, 9.0, 10.0, 12.0, 14.0, 16.0)
RAMP, END, RATE = 8.0, 16.0, 400.0  # s, s, Hz


def band(robot: cr.Robot) -> tuple[float, float]:
    """Tip x (m) at the loading and the unloading bound for 5 N in cable 1."""
    return tuple(float(cr.solve_statics(robot, cr.Tensions([5.0, 0, 0]),
                                        friction_bound=b).tip_position[0])
                 for b in ("loading", "unloading"))


def vibration_period(ts: np.ndarray, x: np.ndarray) -> float:
    """The period (s) of the strongest vibration of x (T,) over the hold, from its spectrum
    (less a quadratic trend)."""
    hold = ts >= RAMP
    th, xh = ts[hold], x[hold]
    trend = np.polyval(np.polyfit(th, xh, 2), th)
    spectrum = np.abs(np.fft.rfft(xh - trend))
    freq = np.fft.rfftfreq(xh.size, th[1] - th[0])
    return float(1.0 / freq[1 + np.argmax(spectrum[1:])])


class Dahl(cr.AbstractPresliding):
    """The Dahl-type presliding law, w = sign(ḋ) ζ/β ("stiction" before issue 30; the
    hardening of `AbstractPresliding`, docs/model.md "Defining a friction law"): every sliding
    displacement moves its state, also inside the band, so the robot's ringing ratchets a held
    state toward the middle of the band."""

    def hardening(self, robot, ratio, slide):
        return jnp.sign(slide) * ratio


def friction(spec: str, robot: cr.Robot):
    """(law, robot) of a `--laws` entry: "dahl" (`Dahl`), an alias, or "stiction:r_ba" for the
    stiction law on `robot` with `stick_fraction` r_ba."""
    name, _, stick = spec.partition(":")
    if stick:
        robot = eqx.tree_at(lambda r: r.stick_fraction, robot,
                            jnp.asarray(float(stick), jnp.float64))
    return (Dahl() if name == "dahl" else name), robot


def run(robot: cr.Robot, law: str, integrator: cr.Integrator):
    """The ramp and hold with the `--laws` entry `law`; (result, wall s)."""
    profile = cr.RampTension([5.0, 0.0, 0.0], RAMP)
    friction_law, robot = friction(law, robot)
    start = time.perf_counter()
    res = cr.simulate(robot, cr.Tensions(profile), END, sample_rate=RATE,
                      model=cr.ModelOptions(friction=friction_law), integrator=integrator)
    return res, time.perf_counter() - start


def rest_position(ts: np.ndarray, x: np.ndarray, t: float, period: float) -> float:
    """The rest position about which the tip vibrates at time t: the mean of x (T,) over the
    whole periods of the first mode that fit in [t - 1 period, t + 1 period] ∩ the run."""
    start = min(max(t - period, ts[0]), ts[-1] - 2 * period)
    w = (ts >= start) & (ts < start + 2 * period)
    return float(np.mean(x[w]))


def cycles(ts: np.ndarray, x: np.ndarray, s: np.ndarray):
    """The vibration cycles of the hold: the tip x (T,) m less its running mean over one period
    (`vibration_period`), cut at its upward crossings. Returns (start
    times (K,) s, peak-to-peak amplitudes (K,) mm, changes of the friction factors s (T, P)
    over each cycle (K, P), mean |s| over each cycle (K, P), period s)."""
    hold = ts >= RAMP
    th, xh, sh = ts[hold], x[hold], s[hold]
    dt = th[1] - th[0]
    period = vibration_period(ts, x)
    width = max(int(round(period / dt)), 1)
    mean = np.convolve(xh, np.ones(width) / width, mode="same")
    inner = slice(width, xh.size - width)  # where the running mean sees a whole period
    osc = (xh - mean)[inner]
    up = np.flatnonzero((osc[:-1] < 0) & (osc[1:] >= 0)) + width
    amp = np.array([np.ptp(xh[a:b]) for a, b in zip(up[:-1], up[1:])]) * 1e3
    ds = np.array([sh[b] - sh[a] for a, b in zip(up[:-1], up[1:])])
    level = np.array([np.mean(np.abs(sh[a:b]), axis=0) for a, b in zip(up[:-1], up[1:])])
    return th[up[:-1]], amp, ds, level, period


def report_cycles(t0, amp, ds, level, period, contacts) -> None:
    """Print the drift per cycle against the amplitude, in bins of 1 s of the hold, and the
    least-squares fit ds = k · amp · |s| over all cycles with its R² (ratchet hypothesis)."""
    print(f"  vibration period {1e3 * period:.0f} ms; per cycle (mean over bins of 1 s):")
    print("  from(s)  cycles  amp(mm)  ds/cycle contacts " + ",".join(str(c + 1) for c in contacts)
          + "    ds/(cycle amp |s|) (1/mm)")
    for b in np.arange(RAMP, END, 1.0):
        w = (t0 >= b) & (t0 < b + 1.0)
        if not np.any(w):
            continue
        ratio = np.mean(ds[w] / (amp[w, None] * np.maximum(level[w], 1e-3)), axis=0)
        print(f"  {b:6.1f}  {np.count_nonzero(w):6d}  {np.mean(amp[w]):7.3f}  " + " ".join(
            f"{d:+.1e}" for d in np.mean(ds[w], axis=0)) + "   " + " ".join(
            f"{r:+.1e}" for r in ratio))
    for k, c in enumerate(contacts):
        a = amp * level[:, k]
        slope = float(a @ ds[:, k] / max(a @ a, 1e-300))
        resid = ds[:, k] - slope * a
        r2 = 1.0 - float(resid @ resid) / max(float(np.sum((ds[:, k] - ds[:, k].mean()) ** 2)),
                                              1e-300)
        print(f"  contact {c + 1}: total drift {np.sum(ds[:, k]):+.3f} over {len(amp)} cycles; "
              f"fit ds = {slope:+.2e}/mm · amp · |s|, R² {r2:.2f}")


def work_precision(robot: cr.Robot, laws, solver: str, rtols, lo: float, hi: float) -> None:
    """For each law: steps, wall time (after a warm-up run that compiles) and the error of the
    tip x against Tsit5 at rtol 1e-10 (largest over the outputs, and of the rest at `END`)."""
    print(f"work-precision, {solver} against tsit5 rtol 1e-10:")
    print("  law            rtol    steps   wall(s)  max |dx| (mm)  rest at 16 s (% band)")
    for law in laws:
        ref, _ = run(robot, law, cr.Integrator(rtol=1e-10, max_steps=1_000_000))
        xr = np.asarray(ref.tip_position[:, 0])
        period = vibration_period(np.asarray(ref.ts), xr)
        rest_ref = rest_position(np.asarray(ref.ts), xr, END, period)
        run(robot, law, cr.Integrator(solver=solver, rtol=rtols[0]))  # compiles
        for rtol in rtols:
            res, wall = run(robot, law, cr.Integrator(solver=solver, rtol=rtol))
            x = np.asarray(res.tip_position[:, 0])
            rest = (rest_position(np.asarray(res.ts), x, END, period) - rest_ref) / (hi - lo)
            print(f"  {law:13s} {rtol:7.0e} {int(res.num_steps):8d} {wall:8.2f} "
                  f"{1e3 * np.max(np.abs(x - xr)):14.2e} {100 * rest:+14.2e}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--laws", default="dahl,stiction",
                   help="dahl, aliases or stiction:STICK_FRACTION, comma separated")
    p.add_argument("--damping", default="1", help="bending-damping factors, comma separated")
    p.add_argument("--delta", default="1e-4", help="presliding lengths (m), comma separated")
    p.add_argument("--rtol", default="1e-6", help="integrator rtols, comma separated")
    p.add_argument("--solver", default="tsit5")
    p.add_argument("--save", default=None, help="write the trajectories to this .npz")
    p.add_argument("--precision", default=None,
                   help="instead: a work-precision table at these rtols (comma separated)")
    args = p.parse_args()
    base = cr.paper_robot()
    lo, hi = band(base)
    if args.precision:
        work_precision(base, args.laws.split(","), args.solver,
                       [float(r) for r in args.precision.split(",")], lo, hi)
        return
    print(f"paper robot: {base.n_disks} disks, bending damping {float(base.bending_damping):g}"
          f" N m² s; 5 N band: loading {1e3 * lo:.2f} mm, unloading {1e3 * hi:.2f} mm")
    print(f"cable 1 ramp 0 -> 5 N over {RAMP:g} s, hold to {END:g} s; {args.solver}\n")
    saved = {}
    combos = itertools.product(args.laws.split(","), args.damping.split(","),
                               args.delta.split(","), args.rtol.split(","))
    for law, damp, delta, rtol in combos:
        robot = eqx.tree_at(lambda r: (r.bending_damping, r.presliding_length), base,
                            (base.bending_damping * float(damp),
                             jnp.asarray(float(delta), jnp.float64)))
        integrator = cr.Integrator(solver=args.solver, rtol=float(rtol))
        res, wall = run(robot, law, integrator)
        ts = np.asarray(res.ts)
        x = np.asarray(res.tip_position[:, 0])
        contacts = (0, robot.n_disks // 2 - 1, robot.n_disks - 2)
        s = np.asarray(res.friction_factor)[:, contacts, 0]
        name = f"{law} damping x{damp} delta {float(delta):g} m rtol {rtol}"
        print(f"== {name}: {int(res.num_steps)} steps, {wall:.1f} s wall")
        idx = [int(np.argmin(np.abs(ts - t))) for t in TABLE_TIMES]
        print("  time (s)      " + " ".join(f"{t:8.1f}" for t in TABLE_TIMES))
        print("  tip x (mm)    " + " ".join(f"{1e3 * x[i]:8.2f}" for i in idx))
        print("  % of band     " + " ".join(f"{100 * (x[i] - lo) / (hi - lo):8.1f}" for i in idx))
        rest = [rest_position(ts, x, t, vibration_period(ts, x)) for t in TABLE_TIMES]
        print("  rest, % band  " + " ".join(f"{100 * (r - lo) / (hi - lo):8.1f}" for r in rest))
        for k, c in enumerate(contacts):
            print(f"  s contact {c + 1}   " + " ".join(f"{s[i, k]:8.3f}" for i in idx))
        report_cycles(*cycles(ts, x, s), contacts)
        saved[name] = np.concatenate([ts[:, None], x[:, None], s], axis=1)
    if args.save:
        np.savez(args.save, **saved)


if __name__ == "__main__":
    main()
