"""Benchmark of the statics workflows on the paper robot (8 disks, 3 cables).

    python scripts/bench_workflows.py [--quick] [--json FILE] [--skip-optimistix]

Reports (medians after compilation; compile times separately, as first call minus a warm call):

1. sweep throughput: `sweep_statics` over random tensions (0..10 N, loading) for several chunk
   sizes, and `continuation` along a path (warm starts)        [target >= 20,000 eq/s]
2. the tip Jacobian relative to one solve: `tip_jacobian` vs `solve_statics` (public API), and
   the bare jitted functions (jacfwd of the implicit solve vs the solve) [target <= 1.5 x]
3. time to fit 3 parameters (E, G, mu) to the 20 shapes of examples/example_measurements.csv
                                                                 [target <= 10 s after compile]
4. optimisers on that fit: Levenberg-Marquardt (cr_jax, host loop on the shared kernel), Adam
   (optax, same kernel), and optimistix.LevenbergMarquardt (its own jitted loop).

Timings depend on the machine and its load: run it alone, and note the load average it prints.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import statistics
import sys
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import cr_jax as cr
from cr_jax.model import friction_sign

ROOT = pathlib.Path(__file__).resolve().parents[1]


def timed(fn, *args):
    t = time.perf_counter()
    out = fn(*args)
    jax.block_until_ready(jax.tree_util.tree_leaves(out))
    return time.perf_counter() - t, out


def median_time(fn, *args, repeats):
    return statistics.median(timed(fn, *args)[0] for _ in range(repeats))


def bench_sweeps(robot, n, chunks, repeats):
    rng = np.random.default_rng(0)
    tensions = rng.uniform(0.0, 10.0, (n, 3))
    rows = {}
    for chunk in chunks:

        def run(t, chunk=chunk):
            return cr.sweep_statics(
                robot, t, batching=cr.Batching(progress=False, chunk_size=chunk)
            ).q

        first, _ = timed(run, tensions[:chunk])
        warm_one = median_time(run, tensions[:chunk], repeats=repeats)
        t_med = median_time(run, tensions, repeats=repeats)
        res = cr.sweep_statics(
            robot, tensions, batching=cr.Batching(progress=False, chunk_size=chunk)
        )
        rows[chunk] = {
            "compile_s": first - warm_one,
            "median_s": t_med,
            "per_second": n / t_med,
            "all_converged": bool(np.all(np.asarray(res.success))),
        }
    # Continuation: a path of n/10 steps, loading up and unloading down.
    steps = max(n // 20, 10)
    path, modes = cr.cycle_path(robot, 1, 0.0, 10.0, steps)
    first, _ = timed(lambda: cr.continuation(robot, path[:64], friction_bound=modes[:64]).q)
    warm_one = median_time(
        lambda: cr.continuation(robot, path[:64], friction_bound=modes[:64]).q, repeats=repeats
    )
    t_med = median_time(
        lambda: cr.continuation(robot, path, friction_bound=modes).q, repeats=repeats
    )
    rows["continuation"] = {
        "steps": len(path),
        "compile_s": first - warm_one,
        "median_s": t_med,
        "per_second": len(path) / t_med,
    }
    return rows


def interleaved(fa, fb, inputs):
    """Median times of fa and fb, called alternately on the same inputs (so that both see the
    same machine load)."""
    ta, tb = [], []
    for x in inputs:
        ta.append(timed(fa, x)[0])
        tb.append(timed(fb, x)[0])
    return statistics.median(ta), statistics.median(tb)


def bench_jacobian(robot, repeats):
    rng = np.random.default_rng(1)
    tensions = [rng.uniform(0.5, 8.0, 3) for _ in range(repeats)]
    out = {}

    # Public API (validation, dispatch and the full solution object included).
    def api_solve(t):
        return cr.solve_statics(robot, t).q

    def api_jac(t):
        return cr.tip_jacobian(robot, t).position

    first_s, _ = timed(api_solve, tensions[0])
    first_j, _ = timed(api_jac, tensions[0])
    solve, jac = interleaved(api_solve, api_jac, tensions * 3)
    out["api"] = {"solve_ms": 1e3 * solve, "tip_jacobian_ms": 1e3 * jac, "ratio": jac / solve,
                  "solve_compile_s": first_s - solve, "tip_jacobian_compile_s": first_j - jac}
    # Bare jitted functions of the tensions only (what a user's jitted code pays).
    s = jnp.asarray(friction_sign(robot, "loading"))

    def tip(t):
        sol = cr.solve_statics(robot, t, friction_bound=s, throw=False)
        return sol.tip_position, sol.tip_rotation

    f_solve = jax.jit(tip)
    f_jac = jax.jit(jax.jacfwd(tip))
    ts = [jnp.asarray(t) for t in tensions]
    c1, _ = timed(f_solve, ts[0])
    c2, _ = timed(f_jac, ts[0])
    solve_j, jac_j = interleaved(f_solve, f_jac, ts * 3)
    out["jit"] = {"solve_ms": 1e3 * solve_j, "tip_jacobian_ms": 1e3 * jac_j,
                  "ratio": jac_j / solve_j, "solve_compile_s": c1 - solve_j,
                  "tip_jacobian_compile_s": c2 - jac_j}
    # Where the derivative's time goes: the exact 3N x 3N Jacobian of the residual at q*.
    q_star = cr.solve_statics(robot, tensions[0]).q
    t_star = jnp.asarray(tensions[0])

    def residual(q):  # Q(q), what the solver drives to zero (N, 3)
        return cr.model.generalized_forces(robot, q, t_star, friction=s)

    f_res = jax.jit(residual)
    f_dres = jax.jit(lambda q: jax.jacfwd(residual)(q).reshape(q.size, q.size))
    timed(f_res, q_star)
    timed(f_dres, q_star)
    t_res, t_dres = interleaved(f_res, f_dres, [q_star] * (3 * repeats))
    out["residual_jacobian"] = {"residual_ms": 1e3 * t_res, "jacfwd_residual_ms": 1e3 * t_dres}
    # Batched: vmap over 1000 tension vectors.
    batch = jnp.asarray(rng.uniform(0.5, 8.0, (1000, 3)))
    v_solve, v_jac = jax.jit(jax.vmap(tip)), jax.jit(jax.vmap(jax.jacfwd(tip)))
    timed(v_solve, batch)
    timed(v_jac, batch)
    tb_s, tb_j = interleaved(v_solve, v_jac, [batch] * 3)
    out["batch_1000"] = {"solve_s": tb_s, "tip_jacobian_s": tb_j, "ratio": tb_j / tb_s}
    return out


def bench_fit(robot, data, repeats):
    first, fit = timed(lambda: cr.fit_parameters(robot, data, ("E", "G", "mu")).values)
    times, fits = [], []
    for _ in range(repeats):
        t, f = timed(lambda: cr.fit_parameters(robot, data, ("E", "G", "mu")))
        times.append(t)
        fits.append(f)
    f = fits[-1]
    med = statistics.median(times)
    return {"median_s": med, "compile_s": first - med, "num_steps": f.num_steps,
            "evaluations": f.evaluations, "values": f.values.tolist(), "std": f.std.tolist(),
            "sigma_m": f.sigma, "cost": float(f.cost_history[-1])}


def bench_optimisers(robot, data, skip_optimistix):
    out = {}
    for method, steps in (("lm", None), ("adam", 200)):
        options = cr.FitOptions(method=method, max_steps=steps, learning_rate=0.02)
        t, f = timed(lambda: cr.fit_parameters(robot, data, ("E", "G", "mu"), options=options))
        out[method] = {"seconds": t, "num_steps": f.num_steps, "evaluations": f.evaluations,
                       "final_cost_m2": float(np.min(f.cost_history)),
                       "values": f.values.tolist()}
    if skip_optimistix:
        return out
    import optimistix as optx

    tensions = jnp.asarray(data.tensions)
    shape = (robot.n_disks - 1, robot.n_cables)
    s = jnp.broadcast_to(jnp.asarray(data.friction)[:, None, None], (data.n_samples, *shape))
    measured = jnp.asarray(data.positions)
    idx = np.asarray(data.disks) - 1
    e0, g0, mu0 = robot.youngs_modulus, robot.shear_modulus, robot.friction_coefficient

    def residuals(u, _):
        r = eqx.tree_at(
            lambda r: (r.youngs_modulus, r.shear_modulus, r.friction_coefficient),
            robot,
            (e0 * jnp.exp(u[0]), g0 * jnp.exp(u[1]), mu0 * jnp.exp(u[2])),
        )
        sol = jax.vmap(lambda t, f: cr.solve_statics(r, t, friction_bound=f, throw=False))(
            tensions, s
        )
        return (sol.disk_positions[:, idx] - measured).reshape(-1)

    @jax.jit
    def run(u0):
        solver = optx.LevenbergMarquardt(rtol=1e-8, atol=1e-12)
        sol = optx.least_squares(residuals, solver, u0, max_steps=100, throw=False)
        r = residuals(sol.value, None)
        return sol.value, sol.stats["num_steps"], 0.5 * jnp.sum(r * r)

    u0 = jnp.zeros(3)
    first, _ = timed(run, u0)
    t, (u, steps, cost) = timed(run, u0)
    out["optimistix_lm"] = {
        "seconds": t, "compile_s": first - t, "num_steps": int(steps),
        "final_cost_m2": float(cost),
        "values": [
            float(e0[0] * np.exp(u[0])),
            float(g0[0] * np.exp(u[1])),
            float(mu0 * np.exp(u[2])),
        ],
    }
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller batches, fewer repeats")
    parser.add_argument("--json", help="also write the results to this JSON file")
    parser.add_argument("--skip-optimistix", action="store_true",
                        help="skip the optimistix comparison (one more compilation)")
    args = parser.parse_args(argv)
    n = 4096 if args.quick else 20480
    chunks = (256, 1024) if args.quick else (256, 1024, 4096)
    repeats = 3 if args.quick else 5
    robot = cr.paper_robot()
    data = cr.read_measurements(ROOT / "examples" / "example_measurements.csv", robot)
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    results = {"machine": {"cpus": os.cpu_count(), "load_average": load, "jax": jax.__version__,
                           "device": str(jax.devices()[0])}}
    print(f"cr_jax workflow benchmark: paper robot; {os.cpu_count()} CPUs, device "
          f"{jax.devices()[0]}, jax {jax.__version__}; load average at start {load}")
    results["sweep"] = bench_sweeps(robot, n, chunks, repeats)
    for key, row in results["sweep"].items():
        if key == "continuation":
            print(f"continuation ({row['steps']} warm-started steps): {row['per_second']:,.0f} "
                  f"eq/s, compile {row['compile_s']:.1f} s")
        else:
            print(f"sweep_statics {n} eq, chunk {key}: {row['per_second']:,.0f} eq/s "
                  f"({row['median_s']:.3f} s), compile {row['compile_s']:.1f} s, all converged "
                  f"{row['all_converged']}   [target >= 20,000 eq/s]")
    results["tip_jacobian"] = bench_jacobian(robot, 30 if args.quick else 100)
    for key, row in results["tip_jacobian"].items():
        if key == "residual_jacobian":
            print(f"  (one residual {row['residual_ms']:.3f} ms; its exact Jacobian by jacfwd, "
                  f"inside every implicit derivative: {row['jacfwd_residual_ms']:.3f} ms)")
        elif key == "batch_1000":
            print(f"batch of 1000: tip Jacobians {row['tip_jacobian_s']:.3f} s vs solves "
                  f"{row['solve_s']:.3f} s = {row['ratio']:.2f} x")
        else:
            print(f"tip Jacobian ({key}): {row['tip_jacobian_ms']:.3f} ms vs solve "
                  f"{row['solve_ms']:.3f} ms = {row['ratio']:.2f} x; compile "
                  f"{row['tip_jacobian_compile_s']:.1f} s vs {row['solve_compile_s']:.1f} s"
                  "   [target <= 1.5 x]")
    results["fit"] = bench_fit(robot, data, 2 if args.quick else 3)
    fit = results["fit"]
    print(f"fit E, G, mu to {data.n_samples} shapes: {fit['median_s']:.2f} s after compile "
          f"({fit['num_steps']} LM steps, {fit['evaluations']} kernel evaluations), compile "
          f"{fit['compile_s']:.1f} s   [target <= 10 s]")
    results["optimisers"] = bench_optimisers(robot, data, args.skip_optimistix)
    for key, row in results["optimisers"].items():
        extra = f", compile {row['compile_s']:.1f} s" if "compile_s" in row else ""
        print(
            f"optimiser {key}: {row['seconds']:.2f} s, {row['num_steps']} steps, final cost "
            f"{row['final_cost_m2']:.4e} m^2{extra}; values "
            + ", ".join(f"{v:.5g}" for v in row["values"])
        )
    results["machine"]["load_average_end"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
