"""How often the statics converge from straight, over random robots: the converged fraction per
class of the linear bend estimate λ, and the statuses of the rest.

The random robots follow the reliability study of the statics: N disks; subsegment length
1-5 cm; E 50-250 GPa (G = E / 2.6); the paper's disk masses and inertias scaled by 0.2-5; μ 0-0.5;
hole radius 5-20 mm; three cables at 0/120/240 deg tied to the tip; tensions 0-15 N per cable;
friction loading, none or unloading with equal odds. λ = max_j(T_j r_j) L_total / (E J) is the
bend (rad) the linear theory predicts with no friction and no gravity.

    python scripts/statics_convergence.py                 # N = 3, 8, 14; 300 robots each

prints, for the quasi-Newton solve alone and with its load-continuation fallback (the default),
the converged fraction per λ class and friction mode, the other statuses, and the batch's wall
time after compilation.
    python scripts/statics_convergence.py --disks 8 --count 1000 --seed 1

`random_problems` and `convergence_table` are also used by tests/test_statics_convergence.py.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import cr_jax as cr

#: Upper bounds of the λ classes (degrees).
LAMBDA_CLASSES = (90.0, 180.0, 360.0, np.inf)
MODES = ("loading", "none", "unloading")


def random_problems(n_disks: int, count: int, seed: int = 0):
    """`count` random robots of `n_disks` disks, stacked (every leaf has a leading batch axis),
    with their tensions (count, 3) N, friction factors s (count, N-1, 3), mode names (count,) and
    linear bend estimates λ (count,) degrees."""
    rng = np.random.default_rng(seed)
    base = cr.paper_robot(n_disks=n_disks)
    robots, tensions, modes, lam = [], [], [], []
    for _ in range(count):
        length = rng.uniform(0.01, 0.05)
        youngs = rng.uniform(50e9, 250e9)
        mass = rng.uniform(0.2, 5.0)
        radius = rng.uniform(0.005, 0.020)
        robot = cr.paper_robot(
            n_disks=n_disks, segment_length=length, youngs_modulus=youngs,
            shear_modulus=youngs / 2.6,
            disk_mass=mass * base.disk_mass, disk_inertia_radial=mass * base.disk_inertia_radial,
            disk_inertia_axial=mass * base.disk_inertia_axial,
            friction_coefficient=rng.uniform(0.0, 0.5), hole_radius=radius)
        t = rng.uniform(0.0, 15.0, 3)
        robots.append(robot)
        tensions.append(t)
        modes.append(MODES[rng.integers(3)])
        ej = youngs * float(base.area_moment[0])
        lam.append(np.degrees(np.max(t * radius) * length * n_disks / ej))
    stacked = jax.tree_util.tree_map(lambda *leaves: jnp.stack(leaves), *robots)
    s = jnp.stack([cr.model.friction_sign(base, m) for m in modes])
    return stacked, jnp.asarray(np.array(tensions)), s, np.array(modes), np.array(lam)


@jax.jit
@jax.vmap
def solve_batch(robots, tensions, s):
    """Every problem solved from straight with the default solver (`throw=False`), under one
    `vmap`."""
    return cr.solve_statics(robots, tensions, friction_bound=s, throw=False)


@jax.jit
@jax.vmap
def solve_batch_quasi_newton(robots, tensions, s):
    """The same with the quasi-Newton solve alone (no load-continuation fallback)."""
    return cr.solve_statics(robots, tensions, friction_bound=s, throw=False,
                            solver=cr.StaticsSolver(continuation=False))


def timed(fn, *args):
    """`(result, compile s, run s)`: the first call minus the second, and the second."""
    start = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - start
    start = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    second = time.perf_counter() - start
    return out, first - second, second


def convergence_table(lam, status):
    """Rows `(class upper bound deg, cases, converged, {status: count})` per λ class (each class
    holds the cases below its bound, cumulatively)."""
    rows = []
    for bound in LAMBDA_CLASSES:
        sel = lam < bound
        st = status[sel]
        rows.append((bound, int(sel.sum()), int((st == 0).sum()),
                     {int(c): int((st == c).sum()) for c in np.unique(st) if c != 0}))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--disks", type=int, nargs="+", default=[3, 8, 14])
    parser.add_argument("--count", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    cr.enable_compilation_cache()
    for n in args.disks:
        robots, tensions, s, modes, lam = random_problems(n, args.count, args.seed)
        print(f"\nN = {n}: {args.count} random robots from straight")
        for name, fn in (("quasi-Newton alone", solve_batch_quasi_newton),
                         ("with the continuation fallback (default)", solve_batch)):
            sol, compile_s, run_s = timed(fn, robots, tensions, s)
            status = np.asarray(sol.status)
            print(f"  {name}: converged {np.mean(status == 0):.1%}; run {run_s:.2f} s "
                  f"({args.count / run_s:.0f} problems/s), compile {compile_s:.1f} s")
            print("    friction       λ <    cases  converged         other statuses")
            for label, sel in (("all", modes != ""), ("loading+none", modes != "unloading"),
                               ("unloading", modes == "unloading")):
                for bound, cases, ok, other in convergence_table(lam[sel], status[sel]):
                    frac = ok / cases if cases else float("nan")
                    print(f"    {label:12s} {bound:6.0f}°  {cases:5d}  {ok:5d} ({frac:6.1%})  "
                          f"{other}")


if __name__ == "__main__":
    main()
