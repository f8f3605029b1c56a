"""Process-wide settings of JAX's CPU backend against their alternative, in one run:
`--compare flags` (default), the XLA:CPU flags cr_jax adds at import (`cr.XLA_CPU_FLAGS`)
against none; `--compare emitters`, those flags against the same with XLA's fusion emitters
turned back on; `--compare dispatch`, JAX's asynchronous dispatch of CPU programs (its default)
against synchronous (`jax_cpu_enable_async_dispatch=False`).

Each setting runs in its own process (XLA reads `$XLA_FLAGS`, and JAX the dispatch setting,
once, when the backend starts), the two taking turns, `--rounds` times each, so that a change
of load hits both alike. Each process reports, for the paper robot (median after compile;
compile time = first call minus a warm call):

- a jitted `solve_statics` (5, 1, 0.5 N, loading friction) and its compile time; the same
  solve end to end (`solve_statics` from Python) and as a `compile_statics` call;
- a batch of 1,000 random solves under `vmap`, and by `sweep_statics` with two workers
  (equilibria/s);
- the statics residual `generalized_forces` under `vmap`, B = 1,024, in a `fori_loop` (µs per
  member);
- `accelerations` at B = 1 and 256 in a `fori_loop` (µs per member);
- one `simulate` of 1 s, 5 N on cable 1, ROS34PW2 at a fixed 1 ms step (s of wall time).

    python scripts/bench_xla_flags.py [--compare flags|dispatch] [--rounds 2] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time


def median_time(fn, *args, repeats):
    import jax

    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def loop_per_member(fn, x, evaluations=40):
    """µs per member of `fn` (vmapped over x's leading axis) inside a fori_loop."""
    import jax

    run = jax.jit(lambda c: jax.lax.fori_loop(0, evaluations, lambda i, y: y + 1e-12 * fn(y), c))
    jax.block_until_ready(run(x))
    return 1e6 * median_time(run, x, repeats=5) / evaluations / x.shape[0]


def child() -> dict:
    import jax

    if os.environ.get(SYNC_ENV) == "1":  # before the CPU backend starts
        jax.config.update("jax_cpu_enable_async_dispatch", False)
    import jax.numpy as jnp
    import numpy as np

    import cr_jax as cr

    robot = cr.paper_robot()
    n = robot.n_disks
    out = {"XLA_FLAGS": os.environ.get("XLA_FLAGS", "")}
    tensions = jnp.array([5.0, 1.0, 0.5])
    solve = jax.jit(lambda t: cr.solve_statics(robot, t, throw=False).q)
    first = median_time(solve, tensions, repeats=1)
    out["jitted_solve_ms"] = 1e3 * median_time(solve, tensions, repeats=200)
    out["jitted_compile_s"] = first - out["jitted_solve_ms"] / 1e3
    public = lambda: cr.solve_statics(robot, tensions).q  # noqa: E731
    jax.block_until_ready(public())
    out["solve_statics_end_to_end_ms"] = 1e3 * median_time(public, repeats=200)
    compiled = cr.compile_statics(robot)
    jax.block_until_ready(compiled(tensions).q)
    out["compile_statics_call_ms"] = 1e3 * median_time(lambda: compiled(tensions).q,
                                                       repeats=200)
    batch = jnp.asarray(np.random.default_rng(0).uniform(0.0, 10.0, (1000, 3)))
    solve_batch = jax.jit(jax.vmap(lambda t: cr.solve_statics(robot, t, throw=False).q))
    jax.block_until_ready(solve_batch(batch))
    out["batch_1000_eq_per_s"] = 1000 / median_time(solve_batch, batch, repeats=5)
    sweep = lambda: cr.sweep_statics(robot, np.asarray(batch), batching=cr.Batching(workers=2)).q  # noqa: E731
    jax.block_until_ready(sweep())
    out["sweep_1000_two_workers_eq_per_s"] = 1000 / median_time(sweep, repeats=5)
    q = 0.3 * jnp.ones((1024, n, 3)) * (1 + 0.01 * jnp.arange(1024)[:, None, None])
    residual = jax.vmap(
        lambda x: cr.model.generalized_forces(robot, x, tensions, friction="loading"))
    out["residual_us_per_member_B1024"] = loop_per_member(residual, q)
    qd = 0.1 * jnp.ones((n, 3))
    model = cr.ModelOptions(damping=True)
    acc = jax.vmap(
        lambda x: cr.model.accelerations(robot, x, qd, jnp.array([5.0, 0.0, 0.0]), model))
    for b in (1, 256):
        out[f"accelerations_us_per_member_B{b}"] = loop_per_member(acc, q[:b])
    import diffrax

    fixed = cr.Integrator(solver="ros34pw2", dt0=1e-3,
                          stepsize_controller=diffrax.ConstantStepSize())
    step = jnp.array([5.0, 0.0, 0.0])
    simulate = lambda: cr.simulate(robot, step, 1.0, integrator=fixed, throw=False).q  # noqa: E731
    first = median_time(simulate, repeats=1)
    out["simulate_ros_1ms_1s_wall_s"] = median_time(simulate, repeats=7)
    out["simulate_compile_s"] = first - out["simulate_ros_1ms_1s_wall_s"]
    return out


#: Set to "1" in a child process: JAX's CPU client dispatches synchronously (`--compare
#: dispatch`).
SYNC_ENV = "CR_JAX_BENCH_SYNC_DISPATCH"
#: The two settings each comparison takes turns with: (label, environment).
COMPARISONS = {
    "flags": (("with the flags", {"CR_JAX_XLA_FLAGS": "1"}),
              ("without", {"CR_JAX_XLA_FLAGS": "0"})),
    # cr_jax's flags, with XLA's newer fusion emitters turned back on (the user's setting wins).
    "emitters": (("legacy emitters", {"CR_JAX_XLA_FLAGS": "1"}),
                 ("fusion emitters", {"CR_JAX_XLA_FLAGS": "1",
                                      "XLA_FLAGS": "--xla_cpu_use_fusion_emitters=true"})),
    "dispatch": (("async dispatch", {"CR_JAX_XLA_FLAGS": "1", SYNC_ENV: "0"}),
                 ("sync dispatch", {"CR_JAX_XLA_FLAGS": "1", SYNC_ENV: "1"})),
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--compare", choices=sorted(COMPARISONS), default="flags",
                        help="flags: cr_jax's XLA flags against none; emitters: cr_jax's flags "
                             "against the same with XLA's fusion emitters on; dispatch: JAX's "
                             "asynchronous CPU dispatch (its default) against synchronous")
    parser.add_argument("--json")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child()))
        return 0
    settings = COMPARISONS[args.compare]
    runs = {label: [] for label, _ in settings}
    for _ in range(args.rounds):
        for label, extra in settings:
            env = dict(os.environ)
            env.pop("XLA_FLAGS", None)
            env.update(extra)
            done = subprocess.run([sys.executable, __file__, "--child"], env=env, text=True,
                                  capture_output=True, check=True)
            runs[label].append(json.loads(done.stdout.strip().splitlines()[-1]))
            print(f"{label}: {runs[label][-1]}", flush=True)
    (first, _), (second, _) = settings
    keys = [k for k in runs[first][0] if k != "XLA_FLAGS"]
    print(f"\n{'quantity':36s} {first:>16s} {second:>16s}  (median of "
          f"{args.rounds} processes each; {os.cpu_count()} CPUs)")
    for k in keys:
        a = statistics.median(r[k] for r in runs[first])
        b = statistics.median(r[k] for r in runs[second])
        print(f"{k:36s} {a:16.3f} {b:16.3f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(runs, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
