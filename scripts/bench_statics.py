"""Benchmark of the statics solver on the paper robot (8 disks, 3 cables, loading friction).

Reports, in one run: compile time; median warm single-solve time (`solve_statics`, and a call of
`compile_statics(robot)`); batched throughput with vmap for
1,000 and 10,000 tension vectors (also without the load-continuation fallback, to show what it
costs when no member needs it, and by `sweep_statics` in chunks of 256 with one worker and
with one per core); a path of 1,000 tensions by `continuation` (warm starts) beside
`sweep_statics`; the same for the tip Jacobian with respect to the tensions
(implicit differentiation); displacement-controlled statics (`solve_statics` of `Displacements`,
tendons of E_t A_t = 2e4 N, displacements of -1..1 mm: a single solve through the public API,
a `compile_statics` call, a jitted single solve, batches) beside the tension
solve; and, as the baseline, a plain Newton method that forms the dense
autodiff Jacobian at every step (8 fixed steps, the same residual).

    python scripts/bench_statics.py [--quick] [--json FILE]
    python scripts/bench_statics.py --scaling [--json FILE]   # N = 4..64 disks, C = 3..12 cables
    python scripts/bench_statics.py --tiny                    # a smoke run: 3 repeats, batch 20

Median times are after compilation; the single-call rows (public API, compiled solver, jitted
solve, tip Jacobian, and `SEQUENCE` solves one after another in one compiled call, which
separates a solve's arithmetic from the launch of a program) are measured in alternating
rounds (`interleaved_medians`).
Compile time is the first call minus one warm call.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import statistics
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import cr_jax as cr
from cr_jax.model import friction_sign

#: Solves one after another in one compiled call (the "in sequence" row).
SEQUENCE = 10
CORES = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def median_time(fn, *args, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def interleaved_medians(cases: dict, calls: int, rounds: int = 10) -> dict:
    """Median call time (s) of each zero-argument callable in `cases`, measured in `rounds`
    rounds that take turns (`calls` calls per case and round): the median of the rounds'
    medians. On this 2-core machine a single pass of one case after another varied ~2x
    from run to run; alternating rounds give the same ratios run after run."""
    per_round = {name: [] for name in cases}
    for _ in range(rounds):
        for name, fn in cases.items():
            per_round[name].append(median_time(fn, repeats=calls))
    return {name: statistics.median(v) for name, v in per_round.items()}


def first_call(fn, *args) -> float:
    t = time.perf_counter()
    jax.block_until_ready(fn(*args))
    return time.perf_counter() - t


def dense_newton_baseline(robot, s):
    """Newton with a dense jacfwd Jacobian at every one of 8 fixed steps (no line search), on the
    residual the solver drives to zero, Q(q) = `generalized_forces` (N, 3)."""

    def solve(tensions):
        def residual_and_jacobian(q):
            def f(x):
                r = cr.model.generalized_forces(robot, x, tensions, friction=s)
                return r, r

            jac, r = jax.jacfwd(f, has_aux=True)(q)
            return r, jac.reshape(q.size, q.size)

        def step(_, q):
            r, jac = residual_and_jacobian(q)
            return q - jnp.linalg.solve(jac, r.reshape(-1)).reshape(q.shape)

        return jax.lax.fori_loop(0, 8, step, jnp.zeros((robot.n_disks, 3)))

    return solve


#: Tendon stiffness E_t A_t (N) and the range of displacements (m) of the displacement rows.
DISPLACEMENT_STIFFNESS, DISPLACEMENT_RANGE = 2e4, 1e-3


def displacement_rows(sizes, repeats, rng, tension_single_s) -> dict:
    """Displacement statics on the paper robot with tendons of `DISPLACEMENT_STIFFNESS`: a
    single solve end to end (public API, eager), a call of the compiled solver, a jitted
    single solve and a `vmap` batch of each size (random displacements within
    ±`DISPLACEMENT_RANGE`), each with its compile time, beside the jitted tension solve."""
    robot = cr.paper_robot(tendon_stiffness=DISPLACEMENT_STIFFNESS)

    def solve(d):
        sol = cr.solve_statics(robot, cr.Displacements(d), throw=False)
        return sol.tip_position, sol.status

    single, batched = jax.jit(solve), jax.jit(jax.vmap(solve))
    compiled_solve = cr.compile_statics(robot, throw=False)

    def compiled(d):
        return compiled_solve(cr.Displacements(d))
    inputs = [
        jnp.asarray(rng.uniform(-DISPLACEMENT_RANGE, DISPLACEMENT_RANGE, 3)) for _ in range(repeats)
    ]
    rows = {}
    for name, fn in (("end_to_end", lambda d: solve(d)[0]),
                     ("compiled", lambda d: compiled(d).tip_position), ("single", single)):
        t_first = first_call(fn, inputs[0])
        it = iter(inputs * 2)
        t_single = median_time(lambda fn=fn: fn(next(it)), repeats=repeats)
        rows[name] = {"compile_s": t_first - t_single, "median_ms": 1e3 * t_single,
                      "ratio_to_tension_solve": t_single / tension_single_s}
    for n in sizes:
        batch = jnp.asarray(rng.uniform(-DISPLACEMENT_RANGE, DISPLACEMENT_RANGE, (n, 3)))
        t_first = first_call(batched, batch)
        t_med = median_time(batched, batch, repeats=3 if n >= 10000 else 5)
        status = np.asarray(batched(batch)[1])
        rows[f"batch_{n}"] = {"compile_s": t_first - t_med, "median_s": t_med,
                              "per_second": n / t_med,
                              "converged": float(np.mean(status == 0))}
        # `sweep_statics` of the same rows with its default chunks (16 for displacements).
        for workers in sorted({1, CORES}):

            def sweep(b, workers=workers):
                return cr.sweep_statics(robot, cr.Displacements(b), throw=False,
                                        batching=cr.Batching(progress=False, workers=workers)).q

            t_first = first_call(sweep, np.asarray(batch))
            t_med = median_time(sweep, np.asarray(batch), repeats=3 if n >= 10000 else 5)
            rows[f"sweep_{n}_workers_{workers}"] = {"compile_s": t_first - t_med,
                                                    "per_second": n / t_med}
    return rows


def print_displacement_rows(rows, sizes, results) -> None:
    print(
        f"displacement statics (E_t A_t = {DISPLACEMENT_STIFFNESS:g} N, |Δ| <= "
        f"{1e3 * DISPLACEMENT_RANGE:g} mm), beside the jitted tension solve:"
    )
    for name, label in (
        ("end_to_end", "single (public API)"),
        ("compiled", "single (cr.compile_statics of Displacements, a call)"),
        ("single", "single (jit)"),
    ):
        row = rows[name]
        print(f"  {label}: median {row['median_ms']:.3f} ms = "
              f"{row['ratio_to_tension_solve']:.1f} x, compile {row['compile_s']:.1f} s")
    for n in sizes:
        row = rows[f"batch_{n}"]
        print(f"  batch {n}: {row['per_second']:.0f} eq/s (compile {row['compile_s']:.1f} s); "
              f"converged {row['converged']:.1%}")
        for workers in sorted({1, CORES}):
            disp = rows[f"sweep_{n}_workers_{workers}"]["per_second"]
            tens = results[f"batch_{n}"][f"sweep_workers_{workers}"]["per_second"]
            print(f"  sweep_statics {n}, {workers} worker(s): {disp:.0f} eq/s, the tension "
                  f"sweep {tens:.0f} eq/s: {tens / disp:.1f} x per member   [target <= 2 x]")


#: The scaling study: disks at three cables, then cables at the paper's eight disks.
SCALING_CASES = [(n, 3) for n in (4, 8, 16, 32, 64)] + [(8, 6), (8, 12)]


def scaling_table(batch: int = 1000, repeats: int = 20) -> list[dict]:
    """Solve and compile time against the number of disks N and cables C: the paper's disks and
    core with N subsegments of 240 mm / N (the same total length), C cables equally spaced on
    the 12.5 mm circle, random tensions of 0-10 N (loading friction); a jitted single solve and
    a `vmap` batch of `batch` solves, each with its compile time."""
    rng = np.random.default_rng(1)
    rows = []
    for n, c in SCALING_CASES:
        robot = cr.paper_robot(n_disks=n, segment_length=0.24 / n,
                               hole_angle=2 * np.pi * np.arange(c) / c)
        tensions = [jnp.asarray(rng.uniform(0, 10, c)) for _ in range(repeats)]
        batch_t = jnp.asarray(rng.uniform(0, 10, (batch, c)))

        def tip(t, robot=robot):
            sol = cr.solve_statics(robot, t, throw=False)
            return sol.tip_position, sol.status

        single, batched = jax.jit(tip), jax.jit(jax.vmap(tip))
        t_first = first_call(single, tensions[0])
        it = iter(tensions * 2)
        t_single = median_time(lambda: single(next(it)), repeats=repeats)
        b_first = first_call(batched, batch_t)
        t_batch = median_time(batched, batch_t, repeats=3)
        converged = float(np.mean(np.asarray(batched(batch_t)[1]) == 0))
        rows.append({"disks": n, "cables": c, "single_ms": 1e3 * t_single,
                     "single_compile_s": t_first - t_single, "batch_per_s": batch / t_batch,
                     "batch_compile_s": b_first - t_batch, "converged": converged})
        row = rows[-1]
        print(f"N = {n:2d}, C = {c:2d}: single {row['single_ms']:.3f} ms (compile "
              f"{row['single_compile_s']:.1f} s); batch of {batch}: {row['batch_per_s']:.0f} eq/s "
              f"(compile {row['batch_compile_s']:.1f} s); converged {converged:.1%}", flush=True)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, batch 1000 only")
    parser.add_argument("--tiny", action="store_true",
                        help="a smoke run of every row: 3 repeats, a batch of 20, a path of 20")
    parser.add_argument("--json", help="also write the results to this JSON file")
    parser.add_argument("--scaling", action="store_true",
                        help="only the scaling of solve and compile time with disks and cables")
    args = parser.parse_args(argv)
    if args.scaling:
        rows = scaling_table()
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(rows, fh, indent=2)
        return 0
    repeats = 3 if args.tiny else 20 if args.quick else 100
    sizes = (20,) if args.tiny else (1000,) if args.quick else (1000, 10000)
    path_length = 20 if args.tiny else 1000

    robot = cr.paper_robot()
    rng = np.random.default_rng(0)
    results: dict = {"machine": {"cpus": os.cpu_count(), "jax": jax.__version__,
                                 "device": str(jax.devices()[0])}}

    # -- single solve through the public API ------------------------------------------------
    tensions = [jnp.asarray(rng.uniform(0, 10, 3)) for _ in range(repeats)]

    # -- the tip Jacobian d(tip)/dT by implicit differentiation beside the same solve jitted --
    def tip(t):
        return cr.solve_statics(robot, t, throw=False).tip_position

    compiled = cr.compile_statics(robot)
    jac_tip = jax.jit(jax.jacfwd(tip))
    solve_jit = jax.jit(tip)
    # SEQUENCE solves one after another inside one compiled call (`lax.map`): the arithmetic
    # of a solve without the launch of a program and the wait for its result.
    in_sequence = jax.jit(lambda ts: jax.lax.map(tip, ts))
    groups = [jnp.stack(tensions[k:k + SEQUENCE]) for k in
              range(0, len(tensions) - SEQUENCE + 1, SEQUENCE)] or [jnp.stack(tensions)]
    singles = {"public": lambda t: cr.solve_statics(robot, t).q,
               "compiled": lambda t: compiled(t).q, "jacobian": jac_tip, "jitted": solve_jit,
               "sequence": in_sequence}
    inputs = {name: tensions for name in singles} | {"sequence": groups}
    firsts = {name: first_call(fn, inputs[name][0]) for name, fn in singles.items()}
    cycles = {name: itertools.cycle(inputs[name]) for name in singles}
    medians = interleaved_medians(
        {name: (lambda fn=fn, c=cycles[name]: fn(next(c))) for name, fn in singles.items()},
        calls=repeats,
        rounds=3 if repeats < 20 else 10,
    )
    t_single, t_compiled = medians["public"], medians["compiled"]
    t_jac, t_solve_jit = medians["jacobian"], medians["jitted"]
    results["single_solve"] = {"compile_s": firsts["public"] - t_single,
                               "median_ms": 1e3 * t_single}
    results["single_solve_compiled"] = {"compile_s": firsts["compiled"] - t_compiled,
                                        "median_ms": 1e3 * t_compiled}
    t_first = firsts["jacobian"]
    results["tip_jacobian"] = {
        "compile_s": t_first - t_jac, "median_ms": 1e3 * t_jac,
        "solve_same_jit_ms": 1e3 * t_solve_jit, "ratio_to_solve": t_jac / t_solve_jit,
    }
    per_solve = medians["sequence"] / groups[0].shape[0]
    results["single_solve_in_sequence"] = {"per_solve_ms": 1e3 * per_solve,
                                           "solves_per_call": int(groups[0].shape[0]),
                                           "launch_and_wait_ms": 1e3 * (t_solve_jit - per_solve)}

    # -- batched -------------------------------------------------------------------------
    def solve_batch(t):
        sol = cr.solve_statics(robot, t, throw=False)
        return sol.tip_position, sol.status

    batched = jax.jit(jax.vmap(solve_batch))
    quasi_newton = cr.StaticsSolver(continuation=False)
    batched_quasi_newton = jax.jit(jax.vmap(
        lambda t: cr.solve_statics(robot, t, throw=False, solver=quasi_newton).tip_position))
    batched_jac = jax.jit(jax.vmap(jax.jacfwd(tip)))
    s = friction_sign(robot, "loading")
    baseline = jax.jit(jax.vmap(dense_newton_baseline(robot, s)))
    baseline_single = jax.jit(dense_newton_baseline(robot, s))
    t_first = first_call(baseline_single, tensions[0])
    it = iter(tensions * 2)
    t_base_single = median_time(lambda: baseline_single(next(it)), repeats=repeats)
    results["baseline_dense_newton_single"] = {
        "compile_s": t_first - t_base_single, "median_ms": 1e3 * t_base_single,
        "ratio_to_solve_jit": t_base_single / t_solve_jit,
    }
    for n in sizes:
        batch = jnp.asarray(rng.uniform(0, 10, (n, 3)))
        row = {}
        for name, fn in (("solve", batched), ("tip_jacobian", batched_jac),
                         ("baseline_dense_newton", baseline),
                         ("solve_without_fallback", batched_quasi_newton)):
            t_first = first_call(fn, batch)
            t_med = median_time(fn, batch, repeats=3 if n >= 10000 else 5)
            row[name] = {"compile_s": t_first - t_med, "median_s": t_med, "per_second": n / t_med}
        # `sweep_statics`: chunks of 256, one after another and one per core at once.
        for workers in sorted({1, CORES}):

            def sweep(b, workers=workers):
                return cr.sweep_statics(robot, b, throw=False,
                                        batching=cr.Batching(progress=False, workers=workers)).q

            t_first = first_call(sweep, np.asarray(batch))
            t_med = median_time(sweep, np.asarray(batch), repeats=3 if n >= 10000 else 5)
            row[f"sweep_workers_{workers}"] = {"compile_s": t_first - t_med, "median_s": t_med,
                                               "per_second": n / t_med}
        _, status = batched(batch)
        row["all_converged"] = bool(np.all(np.asarray(status) == 0))
        row["speedup_vs_baseline"] = (
            row["baseline_dense_newton"]["median_s"] / row["solve"]["median_s"]
        )
        results[f"batch_{n}"] = row

    # -- displacement-controlled statics beside the tension solve ------------------------------
    results["displacement"] = displacement_rows(sizes, repeats, rng, t_solve_jit)

    # -- warm starts along a path (continuation) beside the same equilibria solved independently
    path = cr.tension_path(robot, 1, 0.0, 10.0, path_length)
    t_first = first_call(lambda p: cr.continuation(robot, p).q, path)
    t_path = median_time(lambda: cr.continuation(robot, path).q, repeats=3)
    t_first_sweep = first_call(lambda p: cr.sweep_statics(robot, p, throw=False).q, path)
    t_sweep = median_time(lambda: cr.sweep_statics(robot, path, throw=False).q, repeats=3)
    steps_path = float(np.mean(cr.continuation(robot, path).num_steps))
    steps_sweep = float(np.mean(cr.sweep_statics(robot, path, throw=False).num_steps))
    results["path_1000"] = {
        "continuation_per_s": path_length / t_path,
        "continuation_compile_s": t_first - t_path,
        "continuation_mean_steps": steps_path,
        "sweep_per_s": path_length / t_sweep,
        "sweep_compile_s": t_first_sweep - t_sweep,
        "sweep_mean_steps": steps_sweep,
    }

    print(f"cr_jax statics benchmark (paper robot, loading friction, exact friction limit); "
          f"{os.cpu_count()} CPUs, jax {jax.__version__}")
    single = results["single_solve"]
    print(f"single solve (public API): median {single['median_ms']:.3f} ms, "
          f"compile {single['compile_s']:.2f} s   [target <= 0.3 ms, compile <= 5 s]")
    comp = results["single_solve_compiled"]
    print(f"single solve (cr.compile_statics(robot), then a call): median "
          f"{comp['median_ms']:.3f} ms, compile {comp['compile_s']:.2f} s")
    print(f"single solve, jitted: median {results['tip_jacobian']['solve_same_jit_ms']:.3f} ms"
          f"   [target <= 0.2 ms]")
    seq = results["single_solve_in_sequence"]
    print(f"  the same, {seq['solves_per_call']} one after another in one compiled call: "
          f"{seq['per_solve_ms']:.3f} ms per solve (so {seq['launch_and_wait_ms']:.3f} ms of a "
          f"jitted call is launching the program and waiting for it)")
    tj = results["tip_jacobian"]
    print(f"tip Jacobian dtip/dT (jit): median {tj['median_ms']:.3f} ms = "
          f"{tj['ratio_to_solve']:.2f} x one jitted solve ({tj['solve_same_jit_ms']:.3f} ms), "
          f"compile {tj['compile_s']:.2f} s   [target <= 1.5 x]")
    bs = results["baseline_dense_newton_single"]
    print(f"baseline dense-Jacobian Newton, single: {bs['median_ms']:.3f} ms "
          f"({bs['ratio_to_solve_jit']:.1f} x ours)")
    for n in sizes:
        row = results[f"batch_{n}"]
        print(f"batch {n}: solve {row['solve']['per_second']:.0f} eq/s "
              f"({row['solve']['median_s']:.3f} s), tip Jacobian "
              f"{row['tip_jacobian']['per_second']:.0f} /s, baseline "
              f"{row['baseline_dense_newton']['per_second']:.0f} eq/s "
              f"-> {row['speedup_vs_baseline']:.1f} x; all converged: {row['all_converged']}"
              f"   [target >= 25000 eq/s]")
        print(f"  the same without the continuation fallback (StaticsSolver(continuation="
              f"False)): {row['solve_without_fallback']['per_second']:.0f} eq/s")
        sweeps = ", ".join(f"{k.split('_')[-1]} worker(s) {v['per_second']:.0f} eq/s"
                           for k, v in row.items() if k.startswith("sweep_workers_"))
        print(f"  sweep_statics (chunks of 256): {sweeps}   [target >= 25000 eq/s]")
    print_displacement_rows(results["displacement"], sizes, results)
    pr = results["path_1000"]
    print(f"path of {path_length:,} tensions (cable 1, 0-10 N): continuation (warm starts) "
          f"{pr['continuation_per_s']:.0f} eq/s, {pr['continuation_mean_steps']:.1f} steps each; "
          f"sweep_statics (independent, from straight) {pr['sweep_per_s']:.0f} eq/s, "
          f"{pr['sweep_mean_steps']:.1f} steps each")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
