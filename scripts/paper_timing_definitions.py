"""Which definition of the paper's drop/rise times reproduces its numbers?

Rone & Ben-Tzvi (2014) give two undefined durations per case: zero actuation (Figs. 6, 7):
drop 0.1342 s, then spring up 0.1036 s; 5 N step in cable 1 (Figs. 8, 9): down 0.02682 s,
then up 0.14292 s in the text, 0.0659 s and 0.0988 s in Fig. 9's caption. This script
simulates both cases once (Tsit5, rtol 1e-8, 1 s, output at the paper's 30 kHz resampling
rate; the step also with the paper's 3 friction iterations and, to show how much friction
matters, frictionless) and scores every candidate definition it can read into the text
against the motion of every disk:

- signals: disk i = 1..8 x (gravity is along -x0), z, |p|, the disk's angle in the x-z plane,
  and beta of subsegment i (Fig. 6/8 plot beta_2,4,6,8); the kinetic energy;
- rules: first minimum -> next maximum of the signal, counting only swings of at least
  0, 1, 5 or 20 % of its 1-s range (0 % = every local extremum = every velocity zero-crossing);
  crossings of the static equilibrium (zero tension; 5 N frictionless or loading bound);
  10-90 % times of the first swings; for the step the deepest dip below the start and the
  return through the start before the first large maximum; kinetic-energy minima; half periods
  of the first in-plane mode (`cr.modal_analysis`).

Command:  python scripts/paper_timing_definitions.py [--top 15] [--tol 2] [--rate 30000]

Prints, per case and per set of paper numbers, the `--top` candidates ranked by their larger
relative error (definition, the two durations, their errors in %), whether any single
definition reproduces both numbers within `--tol` %, the best one re-evaluated on the samples
thinned to 10 kHz, and the modal periods beside the paper's drop + spring-up sum.
"""

from __future__ import annotations

import argparse

import numpy as np

import cr_jax as cr

PAPER = {
    "zero": {"paper (text, Fig. 7)": (0.1342, 0.1036)},
    "step": {"paper text": (0.02682, 0.14292), "paper Fig. 9 caption": (0.0659, 0.0988)},
}
SWINGS = (0.0, 0.01, 0.05, 0.20)  # least swing kept, as a fraction of the signal's 1-s range
BAND = 0.05  # hysteresis of the equilibrium crossings, fraction of the range


def turning_points(x, min_swing):
    """Alternating extrema [(index, "min"|"max")] of x (T,) after the start, each swing at least
    `min_swing` (a zig-zag filter: a turn counts once the signal has come back that far)."""
    d = np.sign(np.diff(x))
    idx = np.nonzero(d)[0]
    turns = (idx[1:][d[idx[1:]] != d[idx[:-1]]]).tolist() + [len(x) - 1]
    out, lo, hi, direction, cand = [], 0, 0, 0, 0
    for k in turns:
        if direction == 0:  # the first move beyond min_swing sets the direction
            lo, hi = (k, hi) if x[k] < x[lo] else (lo, k if x[k] > x[hi] else hi)
            if x[hi] - x[lo] > min_swing:
                direction, cand = (1, hi) if hi > lo else (-1, lo)
                if min(lo, hi) > 0:
                    out.append((min(lo, hi), "min" if lo < hi else "max"))
        elif direction * (x[k] - x[cand]) >= 0:
            cand = k
        elif direction * (x[cand] - x[k]) > min_swing:
            out.append((cand, "max" if direction > 0 else "min"))
            direction, cand = -direction, k
    return out


def min_then_max(ts, x, min_swing):
    """(release -> first minimum, that minimum -> next maximum) s, or None; and the indices."""
    points = turning_points(x, min_swing)
    mins = [k for k, kind in points if kind == "min"]
    if not mins:
        return None
    maxs = [k for k, kind in points if kind == "max" and k > mins[0]]
    if not maxs:
        return None
    return (ts[mins[0]] - ts[0], ts[maxs[0]] - ts[mins[0]]), (mins[0], maxs[0])


def crossings(ts, x, center, band):
    """Times (s) at which x crosses `center`, each followed by an excursion beyond `band`."""
    state = np.where(x > center + band, 1, np.where(x < center - band, -1, 0))
    nz = np.nonzero(state)[0]
    flips = nz[1:][state[nz[1:]] != state[nz[:-1]]]
    out = []
    for k in flips:
        j = max(1, k - int(np.argmax((x[k::-1] - center) * (x[k] - center) <= 0)))
        out.append(ts[j - 1] + (ts[j] - ts[j - 1]) * (center - x[j - 1]) / (x[j] - x[j - 1]))
    return out


def ten_ninety(ts, x, i0, i1):
    """10 -> 90 % time (s) of the swing of x from sample i0 to i1."""
    seg = (x[i0:i1 + 1] - x[i0]) / (x[i1] - x[i0])
    return ts[i0 + np.argmax(seg >= 0.9)] - ts[i0 + np.argmax(seg >= 0.1)]


def signals(res, statics):
    """{name: (signal (T,), its value at the static equilibrium `statics`)}."""
    p, rot, q = (np.asarray(a) for a in (res.disk_positions, res.disk_rotations, res.q))
    ps, rs, qs = (np.asarray(a) for a in (statics.disk_positions, statics.disk_rotations,
                                          statics.q))
    out = {}
    for i in range(p.shape[1]):
        out[f"disk {i + 1} x"] = (p[:, i, 0], ps[i, 0])
        out[f"disk {i + 1} z"] = (p[:, i, 2], ps[i, 2])
        out[f"disk {i + 1} |p|"] = (np.linalg.norm(p[:, i], axis=-1), np.linalg.norm(ps[i]))
        out[f"disk {i + 1} angle"] = (np.arctan2(rot[:, i, 0, 2], rot[:, i, 2, 2]),
                                      np.arctan2(rs[i, 0, 2], rs[i, 2, 2]))
        out[f"beta {i + 1}"] = (q[:, i, 0], qs[i, 0])
    return out


def candidates(ts, sigs, centers, step):
    """[(definition, (first, second) s)] for every signal and rule."""
    rows = []
    for name, (x, _) in sigs.items():
        span = np.ptp(x)
        found = {}
        for swing in SWINGS:
            got = min_then_max(ts, x, swing * span)
            if got:
                found[swing] = got
                rows.append((f"{name}: min -> max, swings >= {swing:.0%}", got[0]))
        if SWINGS[-1] in found:  # 10-90 % times of the two large swings
            i_min, i_max = found[SWINGS[-1]][1]
            rows.append((f"{name}: 10-90 % of the large swings",
                         (ten_ninety(ts, x, 0, i_min), ten_ninety(ts, x, i_min, i_max))))
        for label, center in centers(name):
            c = crossings(ts, x, center, BAND * span)
            if len(c) >= 2:
                rows.append((f"{name}: release -> 1st -> 2nd crossing of {label}",
                             (c[0] - ts[0], c[1] - c[0])))
            if len(c) >= 3:
                rows.append((f"{name}: 1st -> 2nd -> 3rd crossing of {label}",
                             (c[1] - c[0], c[2] - c[1])))
        if step:
            rows += step_candidates(ts, name, x, span)
    return rows


def step_candidates(ts, name, x, span):
    """The step's "down, then up": the deepest dip below the start before the first large
    maximum (then up to it), and the return through the start after that dip."""
    points = turning_points(x, SWINGS[-1] * span)
    peaks = [k for k, kind in points if kind == "max"]
    if not peaks:
        return []
    i_peak = peaks[0]
    i_dip = int(np.argmin(x[:i_peak + 1]))
    if x[i_dip] >= x[0]:
        return []
    rows = [(f"{name}: dip below start, then up to the first large max",
             (ts[i_dip] - ts[0], ts[i_peak] - ts[i_dip]))]
    back = i_dip + np.argmax(x[i_dip:i_peak + 1] >= x[0])
    rows.append((f"{name}: back through the start, then up to the first large max",
                 (ts[back] - ts[0], ts[i_peak] - ts[back])))
    return rows


def energy_and_modes(ts, res, modes):
    """Kinetic-energy minima and the first in-plane mode's half period."""
    ke = np.asarray(res.energies.kinetic)
    rows = []
    for swing in SWINGS[1:]:
        mins = [k for k, kind in turning_points(ke, swing * np.ptp(ke)) if kind == "min"]
        if len(mins) >= 2:
            rows.append((f"kinetic energy: release -> 1st -> 2nd minimum (swings >= {swing:.0%})",
                         (ts[mins[0]] - ts[0], ts[mins[1]] - ts[mins[0]])))
    half = 0.5 / float(modes.of_kind("in-plane bending")[0])
    rows.append(("first in-plane mode: half period, twice", (half, half)))
    return rows


def ranked(rows, target):
    """rows with their errors (%) against target, best first (by the larger error)."""
    scored = []
    for name, (a, b) in rows:
        ea, eb = 100 * (a / target[0] - 1), 100 * (b / target[1] - 1)
        scored.append((max(abs(ea), abs(eb)), name, a, b, ea, eb))
    return sorted(scored)


def report(case, runs, top, tol):
    """Print the ranked table of one case for each of its sets of paper numbers."""
    for label, target in PAPER[case].items():
        rows = [(f"[{run}] {name}", v) for run, (_, rs) in runs.items() for name, v in rs]
        table = ranked(rows, target)
        print(
            f"\n== {case}: {label}: {target[0]:g} s, then {target[1]:g} s "
            f"(sum {sum(target):.4f} s); {len(table)} candidates"
        )
        print(f"{'rank':>4}  {'first s':>8} {'err %':>7}  {'second s':>8} {'err %':>7}  definition")
        for n, (_, name, a, b, ea, eb) in enumerate(table[:top], 1):
            print(f"{n:>4}  {a:8.5f} {ea:+7.2f}  {b:8.5f} {eb:+7.2f}  {name}")
        hits = [r for r in table if r[0] <= tol]
        print(f"-> {len(hits)} definition(s) reproduce both numbers within {tol:g} %"
              + (f"; best: {hits[0][1]} ({hits[0][0]:.2f} %)" if hits else ""))
        if not hits:  # how close each number alone comes (weak evidence: 1 of 2 numbers)
            for n in (0, 1):
                _, name, a, b, ea, eb = min(table, key=lambda r: abs(r[4 + n]))
                print(
                    f"   closest for number {n + 1} alone: {(a, b)[n]:.5f} s "
                    f"({(ea, eb)[n]:+.2f} %; the other {(eb, ea)[n]:+.2f} %) {name}"
                )
        best_run = table[0][1][1 : table[0][1].index("]")]
        thin = runs[best_run][0](3)  # the same candidates on every 3rd sample (10 kHz)
        again = dict(thin).get(table[0][1].split("] ", 1)[1])
        if again:
            print(f"   best at 10 kHz output: {again[0]:.5f} s, {again[1]:.5f} s")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--top", type=int, default=15, help="rows printed per table")
    parser.add_argument("--tol", type=float, default=2.0, help="match tolerance, %%")
    parser.add_argument("--rate", type=float, default=30_000.0, help="output rate, Hz")
    args = parser.parse_args(argv)
    robot = cr.paper_robot()
    zero_t = np.zeros(robot.n_cables)
    five = zero_t.copy()
    five[0] = 5.0
    opts = dict(sample_rate=args.rate, integrator=cr.Integrator(solver="tsit5", rtol=1e-8))
    zero_eq = cr.solve_statics(robot, zero_t, friction_bound="none")
    step_refs = {
        f"5 N {m} eq.": cr.solve_statics(robot, five, friction_bound=m) for m in ("none", "loading")
    }
    modes_zero = cr.modal_analysis(robot, zero_t, q=zero_eq)
    modes_step = cr.modal_analysis(robot, five, q=step_refs["5 N none eq."])

    def evaluate(res, refs, modes):
        """(candidates of `res` on every n-th sample as a function of n, those at n = 1)."""

        def rows(every=1):
            ts = np.asarray(res.ts)[::every]
            per_ref = {label: signals(res, sol) for label, sol in refs.items()}
            sigs = {k: (x[::every], c) for k, (x, c) in next(iter(per_ref.values())).items()}

            def centers(name):
                return [(label, s[name][1]) for label, s in per_ref.items()]

            out = candidates(ts, sigs, centers, step=len(refs) > 1)
            return out + energy_and_modes(ts, res, modes) if every == 1 else out

        return rows, rows()

    zero = cr.simulate(
        robot, zero_t, 1.0, initial="straight", **opts, model=cr.ModelOptions(damping=False),
        throw=False,
    )
    report(
        "zero",
        {"zero": evaluate(zero, {"zero-tension eq.": zero_eq}, modes_zero)},
        args.top,
        args.tol,
    )
    runs, peaks = {}, {}
    variants = {"exact friction": {}, "3 friction iterations": {"friction_iterations": 3},
                "frictionless (sensitivity)": {"friction": "none"}}
    for name, model in variants.items():
        res = cr.simulate(robot, cr.StepTension(five), 1.0, initial="equilibrium",
                          model=cr.ModelOptions(**model), **opts, throw=False)
        runs[name] = evaluate(res, step_refs, modes_step)
        x = np.asarray(res.disk_positions)[:, -1, 0]
        peak = [k for k, kind in turning_points(x, SWINGS[-1] * np.ptp(x)) if kind == "max"][0]
        peaks[name] = float(np.asarray(res.ts)[peak])
    report("step", runs, args.top, args.tol)

    print("\n== step: first large maximum of the tip's x (= down + up of the min -> max rules) "
          "against the paper's sums 0.1697 s (text), 0.1647 s (caption)")
    for name, t in peaks.items():
        print(f"   {name}: {t:.4f} s")
    print("\n== the paper's zero-actuation drop + spring up = "
          f"{sum(PAPER['zero']['paper (text, Fig. 7)']):.4f} s against our periods")
    for kind, modes in (("zero tension", modes_zero), ("5 N cable 1", modes_step)):
        f = np.asarray(modes.frequencies)[:4]
        print(f"   modes at {kind}: " + ", ".join(
            f"{fi:.3f} Hz ({k}; period {1 / fi:.4f} s)" for fi, k in zip(f, modes.kinds)))
    ts = np.asarray(zero.ts)
    for i in range(robot.n_disks):
        x = np.asarray(zero.disk_positions)[:, i, 0]
        mins = [k for k, kind in turning_points(x, SWINGS[-1] * np.ptp(x)) if kind == "min"]
        print(f"   disk {i + 1} x: mean period (large minima) {np.mean(np.diff(ts[mins])):.4f} s,"
              f" first {ts[mins[1]] - ts[mins[0]]:.4f} s")


if __name__ == "__main__":
    main()
