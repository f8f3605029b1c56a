"""Benchmark of batched dynamics and of derivatives through the dynamics (paper robot).

    python scripts/bench_dynamics_batch.py [--profiles 256] [--duration 1.0]
                                           [--chunks 16,64,256] [--workers 1,2]
                                           [--sequential 4]
                                           [--integrator tsit5|ros34pw2] [--ros-step 1e-3]
                                           [--mujoco-step 5e-4] [--threads 2]
                                           [--grad-duration 1.0] [--check-error 3]
                                           [--json FILE]

1. `simulate_batch` over `--profiles` random step profiles from the zero-tension equilibrium
   (each a step of U(0, 5) N in cable 1 or cable 2, the other cables slack), `--duration` s
   each, friction ("sat") and damping, outputs at 100 Hz, with `--integrator`: Tsit5 at rtol
   1e-6, or ROS34PW2 at the fixed step `--ros-step` (1 ms: ~0.1 mm tip error on the 5 N
   step, `bench_work_precision.py`): simulated seconds per wall second after compilation,
   for each chunk size and number of `workers` (chunks at once, one per core; compile time
   separately: first call on one chunk per worker minus a warm call)
   [target >= 100 sim-s/s]. Beside it, the MuJoCo peer: `mujoco.rollout` of the same
   profiles on `to_mjcf(robot)` (RK4 at `--mujoco-step`, `--threads` threads; 0 to skip).
   The tip error of `--check-error` members (the largest step in each cable first) against
   Tsit5 at rtol 1e-10 [target <= 0.5 mm].
2. the same profiles one `simulate` at a time: `--sequential` of them, extrapolated to the
   batch (ratio batched / sequential).
3. the gradient of the tip x0 at t = T (`--grad-duration`) with respect to the three step
   amplitudes (`tip_trajectory_fn` + `jax.grad`, or `jax.jacfwd` with diffrax.ForwardMode)
   relative to one forward evaluation of the same function, and to one `simulate`: Tsit5 in
   reverse mode, ROS34PW2 at half of `--ros-step` in reverse and forward mode.

Timings depend on the machine and its load: run it alone, and note the load average it prints.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import time

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

import cr_jax as cr

OPTIONS = dict(model=cr.ModelOptions(friction="sat", damping=True), sample_rate=100.0)


def integrator_for(name: str, ros_step: float) -> cr.Integrator:
    if name == "ros34pw2":
        return cr.Integrator(solver="ros34pw2", stepsize_controller=diffrax.ConstantStepSize(),
                             dt0=ros_step)
    return cr.Integrator(solver=name, rtol=1e-6)


def timed(fn, *args):
    t = time.perf_counter()
    out = fn(*args)
    jax.block_until_ready(jax.tree_util.tree_leaves(out))
    return time.perf_counter() - t, out


def random_steps(robot, n, seed=0):
    rng = np.random.default_rng(seed)
    t = np.zeros((n, robot.n_cables))
    cable = rng.integers(0, 2, n)
    t[np.arange(n), cable] = rng.uniform(0.0, 5.0, n)
    return t


def bench_batch(robot, tensions, duration, chunks, integrator, workers_list):
    n = tensions.shape[0]
    rows = {}
    for chunk in chunks:
        chunk = min(chunk, n)
        for workers in workers_list:

            def run(t, chunk=chunk, workers=workers):
                return cr.simulate(
                    robot,
                    t,
                    duration,
                    integrator=integrator,
                    **OPTIONS,
                    batching=cr.Batching(progress=False, chunk_size=chunk, workers=workers),
                    throw=False,
                )

            # One chunk per worker: the shape of every chunk of the full batch.
            first_batch = tensions[:min(n, chunk * workers)]
            first, _ = timed(run, first_batch)
            warm_one, _ = timed(run, first_batch)
            wall, res = timed(run, tensions)
            last = res
            steps = np.asarray(res.num_steps)
            rows[f"{chunk}x{workers}"] = {
                "chunk": chunk, "workers": workers,
                "compile_s": first - warm_one, "wall_s": wall,
                "sim_seconds_per_second": n * duration / wall,
                "all_success": bool(res.all_success), "steps_min": int(steps.min()),
                "steps_max": int(steps.max()), "steps_mean": float(steps.mean()),
            }
            print(f"simulate_batch {n} x {duration:g} s, chunk {chunk}, {workers} worker(s): "
                  f"{wall:.1f} s wall = {n * duration / wall:.2f} simulated s per s; compile "
                  f"{first - warm_one:.1f} s; steps {steps.min()}-{steps.max()} (mean "
                  f"{steps.mean():.0f}); all successful {res.all_success}   [target >= 100]",
                  flush=True)
    return rows, last


def batch_error(robot, tensions, duration, batch_result, count):
    """Largest tip error (m) over the output samples of `count` members of the batch (the
    largest step in each cable first, then the next largest) against Tsit5 at rtol 1e-10."""
    order = np.argsort(-tensions.max(axis=1))
    picks = list(dict.fromkeys([int(order[np.argmax(tensions[order, c] > 0)])
                                for c in range(tensions.shape[1]) if np.any(tensions[:, c] > 0)]
                               + [int(i) for i in order]))[:count]
    tight = cr.Integrator(rtol=1e-10, atol=1e-13, max_steps=200_000)
    errors = []
    for i in picks:
        ref = cr.simulate(robot, tensions[i], duration, integrator=tight, **OPTIONS, throw=False)
        tip = np.asarray(batch_result.tip_position[i])
        errors.append(float(np.max(np.linalg.norm(tip - np.asarray(ref.tip_position), axis=-1))))
    print(f"tip error of {len(picks)} members (the largest steps) against Tsit5 rtol 1e-10: "
          f"max {1e3 * max(errors):.3f} mm   [target <= 0.5 mm]", flush=True)
    return {"members": picks, "tip_error_m": errors, "max_tip_error_m": max(errors)}


def bench_mujoco(robot, tensions, duration, timestep, threads):
    """`mujoco.rollout` of the step profiles on `to_mjcf(robot)` from the zero-tension
    equilibrium, RK4 at `timestep` s, `threads` MjData (one per thread)."""
    import mujoco
    from mujoco import rollout

    model = mujoco.MjModel.from_xml_string(cr.to_mjcf(robot, timestep=timestep))
    data = [mujoco.MjData(model) for _ in range(threads)]
    length = np.asarray(robot.segment_length)[:, None]
    scale = np.hstack([length, length, np.ones_like(length)])
    q0 = np.asarray(cr.solve_statics(robot, np.zeros(robot.n_cables), friction_bound="none").q)
    data[0].qpos[:] = (q0 * scale).ravel()
    mujoco.mj_forward(model, data[0])
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data[0], state, spec)
    n = tensions.shape[0]
    nstep = int(round(duration / timestep))
    states = np.tile(state, (n, 1))
    control = np.repeat(tensions[:, None, :], nstep, axis=1)
    with rollout.Rollout(nthread=threads) as runner:
        runner.rollout(model, data, states[:1], control[:1], nstep=nstep)  # warm the pool
        t0 = time.perf_counter()
        out, _ = runner.rollout(model, data, states, control, nstep=nstep)
        wall = time.perf_counter() - t0
    # MuJoCo resets a diverging simulation (time back to 0) and goes on, with a warning but no
    # NaN: count the runs whose clock ends short of the duration (the state's first entry).
    unstable = int(np.sum(out[:, -1, 0] < nstep * timestep - 0.5 * timestep))
    print(f"MuJoCo rollout {n} x {duration:g} s, RK4 dt {timestep:g}, {threads} threads: "
          f"{wall:.2f} s wall = {n * duration / wall:.1f} simulated s per s; unstable runs "
          f"reset by MuJoCo: {unstable}", flush=True)
    return {"wall_s": wall, "sim_seconds_per_second": n * duration / wall,
            "timestep": timestep, "threads": threads, "unstable": unstable}


def bench_sequential(robot, tensions, duration, count, integrator):
    first, _ = timed(lambda: cr.simulate(robot, tensions[0], duration, integrator=integrator,
                                         **OPTIONS, throw=False).q)
    times, steps = [], []
    for t in tensions[:count]:
        wall, res = timed(lambda t=t: cr.simulate(robot, t, duration, integrator=integrator,
                                                  **OPTIONS, throw=False))
        times.append(wall)
        steps.append(int(res.num_steps))
    per = float(np.mean(times))
    n = tensions.shape[0]
    print(f"sequential simulate: {per:.2f} s per {duration:g} s profile (mean of {count}; "
          f"{per / duration:.2f} s per simulated s; steps {min(steps)}-{max(steps)}); "
          f"extrapolated to {n}: {n * per:.0f} s; compile {first - times[0]:.1f} s", flush=True)
    return {"per_profile_s": per, "profiles_timed": count, "extrapolated_s": n * per,
            "sim_seconds_per_second": duration / per, "steps": steps,
            "compile_s": first - times[0]}


def gradient_configurations(ros_step):
    """(label, Integrator, mode): Tsit5 in reverse mode (with and without the derivative
    step limit), ROS34PW2 at a fixed step in reverse and in forward mode."""
    fixed = dict(solver="ros34pw2", stepsize_controller=diffrax.ConstantStepSize(),
                 dt0=ros_step)
    return [
        ("tsit5, reverse, dtmax 1e-4 (default)",
         cr.Integrator(rtol=1e-6, dt0=cr.DERIVATIVE_DT0, dtmax=cr.DERIVATIVE_DTMAX), "reverse"),
        ("tsit5, reverse, dtmax None", cr.Integrator(rtol=1e-6, dt0=cr.DERIVATIVE_DT0),
         "reverse"),
        (f"ros34pw2 h {ros_step:g}, reverse", cr.Integrator(**fixed), "reverse"),
        (f"ros34pw2 h {ros_step:g}, forward",
         cr.Integrator(**fixed, adjoint=diffrax.ForwardMode()), "forward"),
    ]


def bench_gradient(robot, amplitudes, duration, ros_step):
    out = {}
    for label, integrator, mode in gradient_configurations(ros_step):
        fn, p = cr.tip_trajectory_fn(
            robot,
            cr.ConstantTension(amplitudes),
            [0.0, duration],
            wrt="values",
            integrator=integrator,
            model=OPTIONS["model"],
        )
        f = jax.jit(lambda p, fn=fn: fn(p)[-1, 0])
        derivative = jax.grad if mode == "reverse" else jax.jacfwd
        g = jax.jit(derivative(lambda p, fn=fn: fn(p)[-1, 0]))
        c_f, _ = timed(f, p)
        t_f, _ = timed(f, p)
        c_g, _ = timed(g, p)
        t_g, grad = timed(g, p)
        out[label] = {
            "forward_s": t_f,
            "grad_s": t_g,
            "ratio": t_g / t_f,
            "forward_compile_s": c_f - t_f,
            "grad_compile_s": c_g - t_g,
            "grad": np.asarray(grad["values"]).tolist(),
        }
        print(
            f"gradient of tip x0 at T = {duration:g} s w.r.t. 3 step amplitudes ({label}): "
            f"{t_g:.2f} s vs forward {t_f:.2f} s = {t_g / t_f:.2f} x; compile {c_g - t_g:.0f} s "
            f"vs {c_f - t_f:.0f} s; dx/dT = {np.asarray(grad['values'])} m/N",
            flush=True,
        )
    t_s, _ = timed(
        lambda: (
            cr.simulate(
                robot, amplitudes, duration, **OPTIONS, integrator=cr.Integrator(rtol=1e-6),
                throw=False,
            ).q
        )
    )
    out["simulate_s"] = t_s
    print(f"  (one simulate of the same profile, all observables: {t_s:.2f} s)")
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profiles", type=int, default=256)
    parser.add_argument("--duration", type=float, default=1.0, help="s per profile")
    parser.add_argument("--chunks", default="16,64,256", help="chunk sizes, comma-separated")
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    parser.add_argument("--workers", default=f"1,{cores}",
                        help="simulate_batch workers (chunks at once), comma-separated")
    parser.add_argument("--sequential", type=int, default=4,
                        help="single simulations timed for the sequential extrapolation")
    parser.add_argument("--grad-duration", type=float, default=1.0,
                        help="T of the gradient benchmark, s (0 to skip)")
    parser.add_argument("--integrator", default="tsit5", choices=("tsit5", "ros34pw2"))
    parser.add_argument("--ros-step", type=float, default=1e-3, help="s, for ros34pw2")
    # RK4 at 8e-4 s is unstable for this robot (its 604 Hz mode; README, Export to MuJoCo).
    parser.add_argument("--mujoco-step", type=float, default=5e-4, help="s (RK4)")
    parser.add_argument("--threads", type=int, default=2, help="MuJoCo threads (0: skip)")
    parser.add_argument("--check-error", type=int, default=3,
                        help="members checked against a tight solution (0 to skip)")
    parser.add_argument("--json", help="also write the results to this JSON file")
    args = parser.parse_args(argv)
    robot = cr.paper_robot()
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    results = {"machine": {"cpus": os.cpu_count(), "load_average": load, "jax": jax.__version__,
                           "device": str(jax.devices()[0])}, "args": vars(args)}
    print(f"cr_jax batched dynamics benchmark: paper robot; {os.cpu_count()} CPUs, device "
          f"{jax.devices()[0]}, jax {jax.__version__}; load average at start {load}", flush=True)
    tensions = random_steps(robot, args.profiles)
    chunks = [int(c) for c in args.chunks.split(",") if c]
    integrator = integrator_for(args.integrator, args.ros_step)
    workers = sorted({int(w) for w in args.workers.split(",") if w})
    results["batch"], last = bench_batch(robot, tensions, args.duration, chunks, integrator,
                                         workers)
    if args.check_error > 0:
        results["batch_error"] = batch_error(robot, tensions, args.duration, last,
                                             args.check_error)
    if args.threads > 0:
        results["mujoco"] = bench_mujoco(robot, tensions, args.duration, args.mujoco_step,
                                         args.threads)
        best = max(r["sim_seconds_per_second"] for r in results["batch"].values())
        peer = results["mujoco"]["sim_seconds_per_second"]
        print(f"best batch vs MuJoCo rollout: {best / peer:.3f} x", flush=True)
    if args.sequential > 0:
        results["sequential"] = bench_sequential(robot, tensions, args.duration,
                                                 args.sequential, integrator)
        best = max(r["sim_seconds_per_second"] for r in results["batch"].values())
        ratio = best / results["sequential"]["sim_seconds_per_second"]
        results["speedup_best_batch_vs_sequential"] = ratio
        print(f"best batch vs sequential: {ratio:.2f} x", flush=True)
    if args.grad_duration > 0:
        results["gradient"] = bench_gradient(
            robot, jnp.array([5.0, 0.0, 0.0]), args.grad_duration, args.ros_step / 2
        )
    results["machine"]["load_average_end"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
