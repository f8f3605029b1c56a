"""Save or check a set of results computed through the public API, to show that a change of the
code's layout changes no number.

    python scripts/regression_values.py --save scripts/data/regression_reference.npz
    python scripts/regression_values.py --check scripts/data/regression_reference.npz

`--check` prints, for every quantity, the largest difference relative to the quantity's own
scale (max |new - old| / max |old|) and exits 1 if any exceeds `--rtol` (default 1e-12) or an
integer (iteration or step count) differs. The reference was saved before the architecture
refactor (issue 8) and saved again on 2026-12-17, when cr_jax began to turn off XLA:CPU's YNNPACK
fusions (`cr.XLA_CPU_FLAGS`). That change rounds the model differently at ~1e-13 relative
(statics, Kane's terms and modes agreed to 1e-12), which moved the adaptive step counts of the
friction runs by a few steps and their trajectories within tolerance. It was saved a third
time later that day, when the vector field's traced graph was made smaller with the same
arithmetic (`cross` from slices, arc coefficients computed once): XLA fuses it differently,
every other number stayed bit for bit, and the batch of friction runs moved by 35 adaptive
steps (tip 1e-8 relative) and a frictionless run by 1.4e-12 relative.
It was saved a fourth time on 2026-12-17, when the vector field became one compiled call
inside the integrators' programs: Tsit5, ROS34PW2, the batch, the gradients and every static
quantity stayed bit for bit (gradients within 2e-14), and only the Kvaerno5 run moved, from 216
to 226 adaptive steps (its tip error against Tsit5 at rtol 1e-11 is 1.5e-4 mm now, 4.1e-4 mm
before).
It was saved a fifth time on 2026-12-25, before the API was unified (issue 26), from the
commit before that work (8852467) on that day's machine: there the reference of 12-17 no longer
matched in the dynamics alone (Tsit5 869 adaptive steps where the reference has 926, Kvaerno5
225 for 226, the batch 243/409/420 for 262/426/443, trajectories within ~1e-5; statics,
workflows, Kane's terms and derivatives bit for bit), the same for that commit as for the
unified API: a different machine rounds the friction runs differently. The unified API then
reproduced all 98 arrays bit for bit.
It was saved a sixth time on 2026-12-25 (stop 34), when cr_jax began to turn off XLA:CPU's
fusion emitters (`--xla_cpu_use_fusion_emitters=false` in `cr.XLA_CPU_FLAGS`): the same
rounding-level change as the YNNPACK flag's. Against the fifth reference, Kane's terms, the
statics and the workflows moved by at most 4e-12 relative (inverse statics took 9
Levenberg-Marquardt steps for 8), the frictionless dynamics by 5e-12, and the friction runs
by their adaptive steps (Tsit5 890 for 869, Kvaerno5 235 for 225, the batch 262/397/417 for
243/409/420; tips within 1e-7 relative, states within 6e-5).
It was saved a seventh time the same day, when `tip_trajectory_fn` was found to return the
disk before the one asked for (the tip's neighbour by default: an index into the kinematics'
positions, whose row 0 is the base): the three derivatives through the dynamics
(`dynamics/grad_E`, `dynamics/grad_values`, `dynamics/jacfwd_tip`) changed to those of the
tip; every other array stayed bit for bit.
It covers statics (three friction modes, iterated friction, an external load,
a two-segment robot), sweeps, continuation, the tip and parameter Jacobians, inverse statics,
identification, modal analysis, Kane's terms, the dynamics (explicit and implicit solvers,
smooth friction, batches) and derivatives through the dynamics.
"""

from __future__ import annotations

import argparse
import math
import pathlib
import sys

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

import cr_jax as cr

ROOT = pathlib.Path(__file__).resolve().parents[1]


def two_segment_robot() -> cr.Robot:
    return cr.Robot(
        n_disks=4, segment_length=[0.030, 0.025, 0.035, 0.028],
        disk_mass=[1.7e-3, 1.5e-3, 1.2e-3, 1.0e-3], disk_inertia_radial=9.8e-8,
        disk_inertia_axial=1.65e-7, youngs_modulus=2.1e11, shear_modulus=8.0e10,
        area_moment=5.743e-14, polar_moment=1.149e-13, hole_radius=[0.0125, 0.011, 0.0125, 0.009],
        hole_angle=[0.0, 0.5 * math.pi + 0.2, math.pi, 1.5 * math.pi], tie_disk=(2, 4, 2, 4),
        friction_coefficient=0.15, bending_damping=1e-6, torsion_damping=1e-5)


def statics_values(out: dict) -> None:
    robot = cr.paper_robot()
    cases = {
        "c1_loading": dict(inputs=[5.0, 0.0, 0.0], friction_bound="loading"),
        "c2_unloading": dict(inputs=[0.0, 5.0, 0.0], friction_bound="unloading"),
        "mix_none": dict(inputs=[2.0, 1.0, 0.5], friction_bound="none"),
        "c1_iter3": dict(inputs=[10.0, 0.0, 0.0], friction_bound="loading",
                         friction_iterations=3),
        "tip_load": dict(inputs=[3.0, 0.0, 1.0], friction_bound="loading",
                         load=cr.ExternalLoad.tip(robot, force=(0.0, 0.02, 0.0),
                                                  moment=(0.0, 0.0, 1e-3))),
    }
    # The keys keep the names the reference was saved with ("iterations": the solver steps).
    fields = {"q": "q", "disk_positions": "disk_positions", "disk_rotations": "disk_rotations",
              "segment_tensions": "segment_tensions", "residual": "residual",
              "iterations": "num_steps", "status": "status"}
    for name, kw in cases.items():
        sol = cr.solve_statics(robot, **kw)
        for key, field in fields.items():
            out[f"statics/{name}/{key}"] = np.asarray(getattr(sol, field))
    r2 = two_segment_robot()
    sol = cr.solve_statics(r2, [1.0, 2.0, 0.5, 0.0])
    out["statics/two_segment/q"] = np.asarray(sol.q)
    out["statics/two_segment/iterations"] = np.asarray(sol.num_steps)
    warm = cr.solve_statics(robot, [5.5, 0.0, 0.0], q0=cr.solve_statics(robot, [5.0, 0, 0]))
    out["statics/warm/q"] = np.asarray(warm.q)
    out["statics/warm/iterations"] = np.asarray(warm.num_steps)
    terms = cr.model.force_terms(robot, warm.q, jnp.array([5.5, 0.0, 0.0]), "loading")
    for field in ("elastic", "gravity", "cables", "external", "segment_tensions"):
        out[f"forces/{field}"] = np.asarray(getattr(terms, field))


def workflow_values(out: dict) -> None:
    robot = cr.paper_robot()
    tensions = np.array([[0.0, 0, 0], [1, 0, 0], [2, 1, 0], [0, 3, 1], [4, 4, 0.5]])
    sw = cr.sweep_statics(robot, tensions, friction_bound="unloading")
    out["sweep/q"] = np.asarray(sw.q)
    out["sweep/iterations"] = np.asarray(sw.num_steps)
    loop = cr.hysteresis_loop(robot, cable=1, stop=6.0, steps=6)
    out["loop/q"] = np.asarray(loop.q)
    out["loop/iterations"] = np.asarray(loop.num_steps)
    out["loop/area"] = np.asarray(
        cr.loop_area(np.asarray(loop.tensions)[:, 0], np.asarray(loop.tip_position)[:, 0], 6)
    )
    jac = cr.tip_jacobian(robot, [4.0, 1.5, 0.5])
    out["tip_jacobian/position"] = np.asarray(jac.position)
    out["tip_jacobian/orientation"] = np.asarray(jac.orientation)
    pj = cr.parameter_jacobian(robot, [4.0, 1.5, 0.5], friction_bound="unloading")
    for name in ("youngs_modulus", "friction_coefficient", "hole_radius", "tensions"):
        out[f"parameter_jacobian/{name}"] = np.asarray(pj.positions[name])
    tj = cr.tip_jacobians(robot, tensions[1:3])
    out["tip_jacobians/position"] = np.asarray(tj.position)
    target = np.asarray(cr.solve_statics(robot, [3.0, 1.0, 0.0]).tip_position)
    inv = cr.inverse_statics(robot, target + np.array([0.002, 0.0, 0.0]))
    out["inverse/tensions"] = np.asarray(inv.tensions)
    out["inverse/iterations"] = np.asarray(inv.num_steps)
    data = cr.read_measurements(ROOT / "examples" / "example_measurements.csv", robot)
    fit = cr.fit_parameters(robot, data, ("E", "G", "mu"))
    out["fit/values"] = np.asarray(fit.values)
    out["fit/std"] = np.asarray(fit.std)
    out["fit/iterations"] = np.asarray(fit.num_steps)
    modes = cr.modal_analysis(robot, [2.0, 0.0, 0.0])
    out["modal/frequencies"] = np.asarray(modes.frequencies)
    out["modal/damping_ratios"] = np.asarray(modes.damping_ratios)


def kane_values(out: dict) -> None:
    robot = cr.paper_robot()
    rng = np.random.default_rng(7)
    q = jnp.asarray(rng.normal(scale=3.0, size=(8, 3)))
    qd = jnp.asarray(rng.normal(scale=20.0, size=(8, 3)))
    t = jnp.array([3.0, 1.0, 0.0])
    out["kane/mass_matrix"] = np.asarray(cr.model.mass_matrix(robot, q))
    for law in ("sat", "smooth", "none"):
        st = cr.model.kane_state(robot, q, qd, t, cr.ModelOptions(friction=law))
        out[f"kane/{law}/forcing"] = np.asarray(st.forcing)
        out[f"kane/{law}/power_friction"] = np.asarray(st.power_friction)
        a_q, a_qd = cr.model.jacobian_blocks(robot, q, qd, t, cr.ModelOptions(friction=law))
        out[f"kane/{law}/a_q"] = np.asarray(a_q)
        out[f"kane/{law}/a_qd"] = np.asarray(a_qd)
    out["kane/accelerations_iter2"] = np.asarray(
        cr.model.accelerations(
            robot, q, qd, t, cr.ModelOptions(friction_iterations=2, damping=False)
        )
    )


def dynamics_values(out: dict) -> None:
    robot = cr.paper_robot()
    runs = {
        "tsit5_c1": dict(inputs=cr.StepTension([5.0, 0.0, 0.0]), times=0.05),
        "tsit5_smooth_nodamp": dict(
            inputs=cr.RampTension([0.0, 4.0, 0.0], 0.02),
            times=0.04,
            model=cr.ModelOptions(friction="smooth", damping=False),
        ),
        "kvaerno5_c1": dict(
            inputs=cr.StepTension([5.0, 0.0, 0.0]),
            times=0.02,
            integrator=cr.Integrator(solver="kvaerno5", rtol=1e-5),
        ),
        "straight_free": dict(
            inputs=[0.0, 0.0, 0.0],
            times=0.03,
            initial="straight",
            model=cr.ModelOptions(friction="none", damping=False),
        ),
    }
    for name, kw in runs.items():
        res = cr.simulate(robot, **kw)
        out[f"dynamics/{name}/q"] = np.asarray(res.q)
        out[f"dynamics/{name}/tip"] = np.asarray(res.tip_position)
        out[f"dynamics/{name}/balance"] = np.asarray(res.energies.balance)
        out[f"dynamics/{name}/num_steps"] = np.asarray(res.num_steps)
    batch = cr.simulate(
        robot,
        np.array([[1.0, 0, 0], [0, 2.0, 0], [0, 0, 3.0]]),
        0.02,
        sample_rate=500,
        batching=cr.Batching(chunk_size=2),
    )
    out["dynamics/batch/tip"] = np.asarray(batch.tip_position)
    out["dynamics/batch/num_steps"] = np.asarray(batch.num_steps)
    fn, p = cr.tip_trajectory_fn(
        robot,
        cr.StepTension([5.0, 0, 0]),
        [0.0, 0.01],
        model=cr.ModelOptions(friction="smooth"),
        integrator=cr.Integrator(
            adjoint=diffrax.ForwardMode(), dt0=cr.DERIVATIVE_DT0, dtmax=cr.DERIVATIVE_DTMAX
        ),
    )
    out["dynamics/jacfwd_tip"] = np.asarray(jax.jit(jax.jacfwd(lambda p: fn(p)[-1]))(p)["values"])
    fn, p = cr.tip_trajectory_fn(
        robot,
        cr.StepTension([5.0, 0, 0]),
        [0.0, 0.01],
        wrt=("values", "youngs_modulus"),
        model=cr.ModelOptions(friction="smooth"),
    )
    g = jax.jit(jax.grad(lambda p: fn(p)[-1, 0]))(p)
    out["dynamics/grad_values"] = np.asarray(g["values"])
    out["dynamics/grad_E"] = np.asarray(g["youngs_modulus"])


def compute() -> dict:
    out: dict = {}
    for part in (statics_values, workflow_values, kane_values, dynamics_values):
        part(out)
        print(f"{part.__name__}: done", flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--save", type=pathlib.Path)
    group.add_argument("--check", type=pathlib.Path)
    ap.add_argument("--rtol", type=float, default=1e-12)
    args = ap.parse_args(argv)
    values = compute()
    if args.save:
        args.save.parent.mkdir(parents=True, exist_ok=True)
        np.savez(args.save, **values)
        print(f"saved {len(values)} arrays to {args.save}")
        return 0
    ref = dict(np.load(args.check))
    bad = []
    for key in sorted(set(ref) | set(values)):
        if key not in values or key not in ref:
            bad.append(f"{key}: missing on one side")
            continue
        old, new = ref[key], values[key]
        if old.shape != new.shape:
            bad.append(f"{key}: shape {old.shape} -> {new.shape}")
            continue
        if np.issubdtype(old.dtype, np.integer) or old.dtype == bool:
            diff = int(np.max(np.abs(old.astype(np.int64) - new.astype(np.int64)), initial=0))
            print(f"{key:48s} integer difference {diff}")
            if diff:
                bad.append(f"{key}: integers differ")
            continue
        scale = max(float(np.max(np.abs(old), initial=0.0)), 1e-300)
        rel = float(np.max(np.abs(new - old), initial=0.0)) / scale
        print(f"{key:48s} relative difference {rel:.2e}")
        if not rel <= args.rtol:
            bad.append(f"{key}: relative difference {rel:.2e} > {args.rtol:g}")
    if bad:
        print("\nDIFFERENCES:\n" + "\n".join(bad))
        return 1
    print(f"\nall {len(ref)} arrays agree to {args.rtol:g} relative")
    return 0


if __name__ == "__main__":
    sys.exit(main())
