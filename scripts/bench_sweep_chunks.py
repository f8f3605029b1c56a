"""`sweep_statics` throughput against the chunk size (`Batching.chunk_size`), tension and
displacement inputs of the paper robot (tendons of E_t A_t = 2e4 N), in one run: the evidence
for the sweeps' default chunks (256 equilibria for tensions, 16 for displacements).

    python scripts/bench_sweep_chunks.py [--rows 1024] [--chunks 4,8,16,32,64,256] [--workers 1]

Random tensions 0-10 N and displacements of -1..1 mm, the loading friction bound; the best of
two timed sweeps after a first (compiling) one, equilibria per second.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import cr_jax as cr


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=1024)
    ap.add_argument("--chunks", default="4,8,16,32,64,256")
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args()
    robot = cr.paper_robot(tendon_stiffness=2e4)
    rng = np.random.default_rng(0)
    inputs = {"tensions": cr.Tensions(rng.uniform(0.0, 10.0, (args.rows, 3))),
              "displacements": cr.Displacements(rng.uniform(-1e-3, 1e-3, (args.rows, 3)))}
    print(f"sweep_statics of {args.rows} rows, paper robot, {args.workers} worker(s)")
    print(f"{'chunk':>6s} {'tensions eq/s':>14s} {'displacements eq/s':>19s} {'ratio':>6s}")
    for chunk in (int(c) for c in args.chunks.split(",")):
        batching = cr.Batching(chunk_size=chunk, workers=args.workers, progress=False)
        rates = {}
        for kind, x in inputs.items():
            cr.sweep_statics(robot, x, batching=batching)
            best = float("inf")
            for _ in range(2):
                t = time.perf_counter()
                sol = cr.sweep_statics(robot, x, batching=batching)
                best = min(best, time.perf_counter() - t)
            assert np.all(np.asarray(sol.status) == 0), kind
            rates[kind] = args.rows / best
        print(f"{chunk:6d} {rates['tensions']:14.0f} {rates['displacements']:19.0f} "
              f"{rates['tensions'] / rates['displacements']:6.1f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
