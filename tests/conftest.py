"""Shared pytest configuration for the cr_jax test suite.

- float64 everywhere (cr_jax also turns it on at import; we set it before anything is traced).
- `tests/` is put on sys.path so test modules can `import helpers`.
- The CLI's persistent XLA compilation cache is switched on for the whole session (the CLI tests
  would switch it on anyway, midway): a first run on a machine compiles everything, and the two
  workers share what either compiled; later runs reuse it (the cold time is in
  docs/guide/development.md).
  `CR_JAX_CACHE_DIR=""` disables it.
- A few cheap robot fixtures. Expensive, compiled objects live in `helpers.py` at module level so
  that every test module shares one compiled version.
- The suite runs on two pytest-xdist workers (pyproject's addopts), one whole module at a time per
  worker (`--dist loadfile`), so module fixtures and their compiled programs stay together. The
  modules are handed out heaviest first (`HEAVY_MODULES`, with `--no-loadscope-reorder`; xdist's
  own order is by number of tests, which left two 1-minute modules for the end of a cold run):
  longest-first keeps both workers busy until the end.
- XLA compiles most of the suite's programs without its backend (LLVM) optimisations
  (`JAX_DISABLE_MOST_OPTIMIZATIONS=1`, set before jax is imported so that the subprocesses of
  the CLI and notebook tests inherit it; an explicit value in the environment wins). Most
  modules are dominated by compilation, of which LLVM's passes are ~1/3 (test_statics.py alone,
  cold, one core: 141 s optimised, 94 s not); the programs are the same (XLA's graph passes,
  fusion included, still run), only their machine code is slower. Modules whose time is spent
  running long fits or simulations are marked `pytestmark = pytest.mark.optimised` and compile
  optimised (test_sysid.py's quick fit: 29 s optimised, 194 s not). The benchmarks and
  `scripts/regression_values.py --check` run the optimised build.
- Both builds use XLA's elemental fusion emitters (`cr.XLA_CPU_FLAGS`), which about halve the
  compile time of every program: the cold suite went from 1,180 s to 406 s wall (2,169 s to
  684 s of CPU) on 2026-12-25 (the numbers above were measured before that).
"""

from __future__ import annotations

import contextlib
import math
import os
import pathlib
import sys

os.environ.setdefault("JAX_DISABLE_MOST_OPTIMIZATIONS", "1")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).parent))

import cr_jax  # noqa: E402

cr_jax.enable_compilation_cache()

#: Test modules by their cost in a cold run, heaviest first (seconds summed over the module's
#: tests, `--durations`, 2026-12-25 after the switch to XLA's elemental emitters, a fresh clone,
#: nothing else running: relative costs only); the rest follow in collection order.
HEAVY_MODULES = (
    "test_dynamics_batch.py",  # 61 s: reverse and forward mode through diffrax
    "test_displacement_dynamics.py",  # 59
    "test_notebooks.py",  # 54
    "test_statics.py",  # 50
    "test_sysid.py",  # 49
    "test_stiction_hold.py",  # 49: one fixture, 4 runs of the paper robot
    "test_sharding.py",  # 43: one subprocess that compiles its programs anew
    "test_identify_history.py",  # 41
    "test_cli_workflows.py",  # 37
    "test_displacement_statics.py",  # 35
    "test_dynamics.py",  # 31
    "test_kane.py",  # 28
    "test_stiction.py",  # 26
    "test_paper_dynamics.py",  # 25
    "test_compiled_statics.py",  # 21
    "test_trajectory_optimisation.py",  # ~30 (new): forward and reverse mode through diffrax
    "test_control.py",  # ~20 (new)
    "test_rosenbrock.py",  # 20
    "test_displacement_sweep.py",  # 13
    "test_derivatives.py",  # 11
    "test_cli.py",  # 11
)


@contextlib.contextmanager
def _optimisation(node):
    """XLA's backend optimisations on while `node` (a module or a test) runs if it is marked
    `optimised` (module docstring), in this process and in the subprocesses it starts."""
    optimised = node.get_closest_marker("optimised") is not None
    before = (jax.config.read("jax_disable_most_optimizations"),
              os.environ.get("JAX_DISABLE_MOST_OPTIMIZATIONS"))
    disable = before[0] and not optimised
    jax.config.update("jax_disable_most_optimizations", disable)
    os.environ["JAX_DISABLE_MOST_OPTIMIZATIONS"] = "1" if disable else "0"
    try:
        yield
    finally:
        jax.config.update("jax_disable_most_optimizations", before[0])
        if before[1] is None:
            del os.environ["JAX_DISABLE_MOST_OPTIMIZATIONS"]
        else:
            os.environ["JAX_DISABLE_MOST_OPTIMIZATIONS"] = before[1]


@pytest.fixture(scope="module", autouse=True)
def _module_optimisation(request):
    """A module marked `optimised` (`pytestmark`), its module fixtures included."""
    with _optimisation(request.node):
        yield


@pytest.fixture(autouse=True)
def _test_optimisation(request, _module_optimisation):
    """A single test marked `optimised` (e.g. one parameter of a parametrized test)."""
    with _optimisation(request.node):
        yield


def pytest_collection_modifyitems(config, items):
    """Run the heavy modules first (stable: tests keep their order inside a module)."""
    rank = {name: k for k, name in enumerate(HEAVY_MODULES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


@pytest.fixture(scope="session")
def paper_robot() -> cr_jax.Robot:
    """The robot of Table I: 8 disks, 3 cables at 0/120/240 deg, g along -x0."""
    return cr_jax.paper_robot()


@pytest.fixture(scope="session")
def small_robot() -> cr_jax.Robot:
    """A 4-disk version of the paper robot (same disks, core and holes)."""
    return cr_jax.paper_robot(n_disks=4)


@pytest.fixture(scope="session")
def two_segment_robot() -> cr_jax.Robot:
    """A 2-segment robot: 4 disks, 4 cables, two tied to the middle disk 2 and two to the tip.

    Non-uniform disks, subsegment lengths and hole radii so that nothing relies on symmetry.
    """
    return cr_jax.Robot(
        n_disks=4,
        segment_length=[0.030, 0.025, 0.035, 0.028],
        disk_mass=[1.7e-3, 1.5e-3, 1.2e-3, 1.0e-3],
        disk_inertia_radial=9.8e-8,
        disk_inertia_axial=1.65e-7,
        youngs_modulus=2.1e11,
        shear_modulus=8.0e10,
        area_moment=5.743e-14,
        polar_moment=1.149e-13,
        hole_radius=[0.0125, 0.011, 0.0125, 0.009],
        hole_angle=[0.0, 0.5 * math.pi + 0.2, math.pi, 1.5 * math.pi],
        tie_disk=(2, 4, 2, 4),
        friction_coefficient=0.15,
    )


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20140101)
