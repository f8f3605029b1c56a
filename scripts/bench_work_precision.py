"""Work-precision benchmark of the dynamics: cr_jax's integrators beside MuJoCo's rigid-link
model of the same robot (`cr_jax.to_mjcf`), measured in the same run.

Cases (paper robot, 1 s, 1 kHz output):

    c1     5 N step in cable 1 from the zero-tension equilibrium, friction and damping
    c2     5 N step in cable 2 from the zero-tension equilibrium, friction and damping
    zero   zero actuation, released from straight (beta = -0.001 1/m), no damping

For each solver and tolerance (or fixed step): the median wall time of a whole `simulate` call
(= wall time per simulated second; initial equilibrium included) after compilation, the compile
time (first call minus the median), the steps taken, and the error: the largest distance of
the tip from that of a tight-tolerance run (Tsit5, rtol 1e-11) over the 1,001 output samples.

The MuJoCo peer runs `mujoco.rollout` (native loop, no Python per step) on `to_mjcf(robot)`
with its RK4 and implicitfast integrators at several steps; its error is measured against its
own converged run (RK4 at 1e-5 s), i.e. the integration error of its model, which is what
"matched accuracy" compares (the rigid-link model itself differs from cr_jax's: the gap to
the cr_jax reference is printed too). MuJoCo has no belt friction; its cases are otherwise
the same (start, tensions, damping).

    python scripts/bench_work_precision.py [--cases c1,c2,zero] [--repeats 3]
                                           [--plot FILE.png] [--json FILE] [--quick]

Targets (issue 9): c1 at tip error <= 0.1 mm no slower than MuJoCo RK4 at its step of
matching accuracy; c1 at <= 1e-3 mm in <= 0.1 s.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from fractions import Fraction

import diffrax
import jax
import numpy as np

import cr_jax as cr

CASES = {
    "c1": dict(tensions=[5.0, 0.0, 0.0], initial="equilibrium", damping=True),
    "c2": dict(tensions=[0.0, 5.0, 0.0], initial="equilibrium", damping=True),
    "zero": dict(tensions=[0.0, 0.0, 0.0], initial="straight", damping=False),
}
DURATION = 1.0  # s
SAMPLE = 1e-3  # s between output samples
REFERENCE_RTOL = 1e-11


def cr_configurations(quick: bool):
    """(label, solver family, Integrator) to measure."""
    fixed = diffrax.ConstantStepSize()
    rows = [(f"tsit5 rtol {r:g}", "tsit5", cr.Integrator(solver="tsit5", rtol=r))
            for r in ((1e-3, 1e-6) if quick else (1e-3, 1e-5, 1e-7))]
    rows += [(f"kvaerno5 rtol {r:g}", "kvaerno5", cr.Integrator(solver="kvaerno5", rtol=r))
             for r in ((1e-3,) if quick else (1e-3, 1e-5))]
    rows += [(f"ros34pw2 rtol {r:g}", "ros34pw2", cr.Integrator(solver="ros34pw2", rtol=r))
             for r in ((1e-2, 1e-4) if quick else (1e-2, 1e-3, 1e-4, 1e-5))]
    rows += [(f"ros34pw2 h {h:g}", "ros34pw2 fixed",
              cr.Integrator(solver="ros34pw2", stepsize_controller=fixed, dt0=h))
             for h in ((1e-3,) if quick else (2e-3, 1e-3, 5e-4, 2.5e-4))]
    return rows


def run_cr(robot, case, integrator):
    c = CASES[case]
    t = time.perf_counter()
    res = cr.simulate(
        robot,
        c["tensions"],
        DURATION,
        sample_rate=1.0 / SAMPLE,
        initial=c["initial"],
        integrator=integrator,
        model=cr.ModelOptions(damping=c["damping"]), throw=False,
    )
    jax.block_until_ready(res.q)
    return time.perf_counter() - t, res


def tip_error_mm(tip, reference):
    """Largest tip distance, mm; inf for a failed or unstable run."""
    if not np.all(np.isfinite(tip)):
        return float("inf")
    return float(1e3 * np.max(np.linalg.norm(tip - reference, axis=-1)))


def measure_cr(robot, case, label, family, integrator, repeats):
    """The row of one configuration and its tip trajectory (1,001, 3) m (NaN if it failed)."""
    first, res = run_cr(robot, case, integrator)
    walls = [run_cr(robot, case, integrator)[0] for _ in range(repeats)]
    median = statistics.median(walls)
    tip = (
        np.asarray(res.tip_position)
        if int(res.status) == 0
        else np.full(np.shape(res.tip_position), np.nan)
    )
    row = dict(
        case=case,
        peer="cr_jax",
        family=family,
        label=label,
        wall_s=median,
        compile_s=max(first - median, 0.0),
        steps=int(res.num_steps),
        status=int(res.status),
    )
    return row, tip


# -- the MuJoCo peer -------------------------------------------------------------------------


def mujoco_setup(robot, case, timestep, integrator):
    """(model, data, initial state, control) for a MuJoCo run of `case`."""
    import mujoco

    c = CASES[case]
    if not c["damping"]:
        robot = cr.Robot.from_dict({**robot.to_dict(), "bending_damping": 0.0,
                                    "torsion_damping": 0.0})
    xml = cr.to_mjcf(robot, timestep=timestep, integrator=integrator)
    tip = f"disk_{robot.n_disks}"
    xml = xml.replace(
        "</mujoco>", f'<sensor><framepos objtype="body" objname="{tip}"/></sensor></mujoco>'
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    length = np.asarray(robot.segment_length)[:, None]
    scale = np.hstack([length, length, np.ones_like(length)])
    if c["initial"] == "equilibrium":
        q0 = np.asarray(cr.solve_statics(robot, np.zeros(robot.n_cables), friction_bound="none").q)
    else:
        q0 = np.asarray(cr.initial_state(robot, "straight")[0])
    data.qpos[:] = (q0 * scale).ravel()
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    nstep = int(round(DURATION / timestep)) + 1  # the sensors of step i are at t = i·timestep
    control = np.broadcast_to(np.asarray(c["tensions"], float), (1, nstep, model.nu)).copy()
    return model, data, state[None], control, nstep


def common_grid(timestep):
    """(MuJoCo steps, output samples) between the times the two grids share: MuJoCo's steps
    of `timestep` s and the 1 kHz output samples (every 4 ms for 8e-4 s)."""
    step = Fraction(timestep).limit_denominator(10**7)
    sample = Fraction(SAMPLE).limit_denominator(10**7)
    common = _lcm_fraction(step, sample)
    return int(common / step), int(common / sample)


def _lcm_fraction(a: Fraction, b: Fraction) -> Fraction:
    return Fraction(math.lcm(a.numerator, b.numerator), math.gcd(a.denominator, b.denominator))


def run_mujoco(setup):
    """The wall time of the rollout and the tip positions (m) at every MuJoCo step, t = 0 to
    `DURATION` (rollout's sensors at row i are those of the state at time i·timestep); NaN
    if the run went unstable."""
    from mujoco import rollout

    model, data, state, control, nstep = setup
    for warning in data.warning:
        warning.number = 0
    t = time.perf_counter()
    _, sensors = rollout.rollout(model, data, state, control, nstep=nstep)
    wall = time.perf_counter() - t
    tip = sensors[0, :, :3]
    jump = np.max(np.linalg.norm(np.diff(tip, axis=0), axis=-1))
    if any(w.number for w in data.warning) or jump > 0.01:
        # MuJoCo found a NaN or huge value and reset the state (a jump of the tip by > 10 mm
        # in one step): the step is unstable.
        return wall, np.full_like(tip, np.nan)
    return wall, tip


def on_samples(tip, timestep, every_sample):
    """Every `every_sample`-th output sample's tip (m) from MuJoCo's per-step tips."""
    stride = int(round(every_sample * SAMPLE / timestep))
    return tip[::stride][: int(round(DURATION / (every_sample * SAMPLE))) + 1]


def mujoco_configurations(quick: bool):
    steps = {"RK4": (8e-4, 5e-4) if quick else (1e-3, 8e-4, 5e-4, 2.5e-4, 1.25e-4),
             "implicitfast": (5e-4, 2.5e-4) if quick else (1e-3, 5e-4, 2.5e-4, 1.25e-4, 6.25e-5)}
    return [(f"mujoco {i} dt {h:g}", f"mujoco {i}", i, h) for i, hs in steps.items()
            for h in hs]


def measure_mujoco(robot, case, cr_reference, repeats, quick):
    own_step = 1e-5
    own = run_mujoco(mujoco_setup(robot, case, own_step, "RK4"))[1]
    rows = [dict(case=case, peer="mujoco", family="mujoco reference", label="mujoco RK4 dt 1e-05",
                 gap_to_cr_jax_mm=tip_error_mm(on_samples(own, own_step, 1), cr_reference))]
    for label, family, integrator, h in mujoco_configurations(quick):
        setup = mujoco_setup(robot, case, h, integrator)
        walls, tip = [], None
        for _ in range(repeats + 1):
            wall, tip = run_mujoco(setup)
            walls.append(wall)
        every = common_grid(h)[1]
        error = tip_error_mm(on_samples(tip, h, every), on_samples(own, own_step, every))
        rows.append(dict(case=case, peer="mujoco", family=family, label=label,
                         wall_s=statistics.median(walls[1:]), compile_s=0.0,
                         steps=int(round(DURATION / h)), error_mm=error,
                         status=0 if np.isfinite(error) else 1))
    return rows


# -- report ----------------------------------------------------------------------------------


def print_table(rows):
    print(f"{'case':5s} {'run':26s} {'wall/sim-s':>11s} {'compile':>8s} {'steps':>7s} "
          f"{'tip error mm':>13s}")
    for r in rows:
        if "wall_s" not in r:
            print(f"{r['case']:5s} {r['label']:26s} (MuJoCo's converged run: "
                  f"{r['gap_to_cr_jax_mm']:.2f} mm from the cr_jax reference)")
            continue
        error = (
            f"{r['error_mm']:13.2e}"
            if np.isfinite(r["error_mm"])
            else f"{'unstable' if r['peer'] == 'mujoco' else 'failed':>13s}"
        )
        print(
            f"{r['case']:5s} {r['label']:26s} {r['wall_s']:10.4f}s {r['compile_s']:7.1f}s "
            f"{r['steps']:7d} {error}"
        )


def fastest_at(rows, case, peer, tolerance_mm):
    ok = [r for r in rows if r["case"] == case and r["peer"] == peer and "wall_s" in r
          and r["error_mm"] <= tolerance_mm]
    return min(ok, key=lambda r: r["wall_s"]) if ok else None


def print_targets(rows):
    print("\nTargets (c1):")
    for tolerance in (0.1, 1e-3):
        mine = fastest_at(rows, "c1", "cr_jax", tolerance)
        peer = fastest_at(rows, "c1", "mujoco", tolerance)
        text = f"  tip error <= {tolerance:g} mm: cr_jax "
        text += f"{mine['wall_s']:.4f} s ({mine['label']})" if mine else "none"
        if peer:
            text += f", MuJoCo {peer['wall_s']:.4f} s ({peer['label']})"
            if mine:
                text += f", ratio cr_jax/MuJoCo {mine['wall_s'] / peer['wall_s']:.1f}"
        print(text)


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = list(dict.fromkeys(r["case"] for r in rows))
    fig, axes = plt.subplots(1, len(cases), figsize=(5 * len(cases), 4.2), squeeze=False)
    for ax, case in zip(axes[0], cases):
        families = dict.fromkeys(r["family"] for r in rows if r["case"] == case and "wall_s" in r)
        for family in families:
            pts = sorted((r["wall_s"], r["error_mm"]) for r in rows if r["case"] == case
                         and r["family"] == family and "wall_s" in r
                         and np.isfinite(r["error_mm"]))
            if pts:
                style = "--s" if family.startswith("mujoco") else "-o"
                ax.loglog(*zip(*pts), style, label=family)
        ax.axhline(0.1, color="grey", lw=0.8, ls=":")
        ax.set_title(f"case {case}")
        ax.set_xlabel("wall time per simulated second (s)")
        ax.set_ylabel("max tip error (mm)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"plot: {path}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", default="c1,c2,zero")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--plot", default=None, help="write the work-precision plot (PNG)")
    ap.add_argument("--json", default=None, help="write the rows as JSON")
    ap.add_argument("--quick", action="store_true", help="fewer configurations (a smoke run)")
    ap.add_argument("--no-mujoco", action="store_true", help="skip the MuJoCo peer")
    args = ap.parse_args(argv)
    cases = [c for c in args.cases.split(",") if c]
    unknown = sorted(set(cases) - set(CASES))
    if unknown:
        print(f"error: unknown case(s) {unknown}; choose from {sorted(CASES)}", file=sys.stderr)
        return 2
    robot = cr.paper_robot()
    print(f"jax {jax.__version__} on {jax.devices()[0].platform}; paper robot, "
          f"{DURATION:g} s, {args.repeats} repeats")
    rows = []
    for case in cases:
        # The configurations first, so that each compile time is its own (the reference
        # shares Tsit5's program).
        measured = [measure_cr(robot, case, label, family, integrator, args.repeats)
                    for label, family, integrator in cr_configurations(args.quick)]
        _, ref = run_cr(robot, case, cr.Integrator(solver="tsit5", rtol=REFERENCE_RTOL))
        reference = np.asarray(ref.tip_position)
        for row, tip in measured:
            rows.append({**row, "error_mm": tip_error_mm(tip, reference)})
            print_table(rows[-1:])
        if not args.no_mujoco:
            rows += measure_mujoco(robot, case, reference, args.repeats, args.quick)
    print()
    print_table(rows)
    print_targets(rows)
    if args.plot:
        plot(rows, args.plot)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
