"""What the load-continuation fallback costs a batched sweep: `sweep_statics` of 256 tension rows
of the paper robot (unloading friction), of which k need the fallback (k = 0, 1, 8, 64: rows of
40-60 N, whose quasi-Newton solve fails), against the same batch with the continuation inside the
batch's one program (every chunk runs it while any member needs it: what the sweep did before
it ran the continuation only for the members that failed).

    python scripts/bench_sweep_fallback.py [--repeats 3] [--workers 1]

Median wall time after compilation (compile time: the first call minus a warm one), both ways
in one run, one worker.
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

import cr_jax as cr

BATCH = 256  # one chunk of `sweep_statics` (its default chunk size)


def rows(k: int, rng) -> np.ndarray:
    """BATCH tension rows (N): k of 40-60 N (the fallback's), the rest 0-5 N."""
    t = rng.uniform(0.0, 5.0, (BATCH, 3))
    t[rng.choice(BATCH, k, replace=False)] = rng.uniform(40.0, 60.0, (k, 3))
    return t


def timed(fn, repeats: int) -> tuple[float, float]:
    """(first call, median warm call) in s."""
    t = time.perf_counter()
    fn()
    first = time.perf_counter() - t
    warm = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        warm.append(time.perf_counter() - t)
    return first, statistics.median(warm)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args(argv)
    robot = cr.paper_robot()
    batching = cr.Batching(workers=args.workers)

    @jax.jit
    def in_batch_program(t):
        # Traced, a solve carries its continuation in its own program: under `vmap` a chunk
        # runs it while any member needs it.
        return jax.vmap(lambda row: cr.solve_statics(robot, row, friction_bound="unloading",
                                                     throw=False))(t)

    rng = np.random.default_rng(0)
    print(f"paper robot, {BATCH} rows, unloading friction, one chunk, "
          f"{args.workers} worker(s); median of {args.repeats} after compilation")
    print("| rows needing the fallback | continuation only for them (s) | converged | "
          "continuation in the batch's program (s) | converged | ratio |")
    print("|---|---|---|---|---|---|")
    for k in (0, 1, 8, 64):
        t = rows(k, rng)

        def two_pass():
            return cr.sweep_statics(robot, t, friction_bound="unloading", throw=False,
                                    batching=batching).solutions

        def in_batch():
            return in_batch_program(jnp.asarray(t))

        first_a, warm_a = timed(lambda: jax.block_until_ready(two_pass().q), args.repeats)
        first_b, warm_b = timed(lambda: jax.block_until_ready(in_batch().q), args.repeats)
        ok_a = int(np.sum(np.asarray(two_pass().status) == 0))
        ok_b = int(np.sum(np.asarray(in_batch().status) == 0))
        print(f"| {k} | {warm_a:.3f} (compile {first_a - warm_a:.1f}) | {ok_a} | "
              f"{warm_b:.3f} (compile {first_b - warm_b:.1f}) | {ok_b} | "
              f"{warm_b / warm_a:.1f}x |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
