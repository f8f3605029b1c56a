"""The "stiction" friction law on the paper robot with its own light bending damping
(issue 30): a slow ramp and a hold rest at the loading bound and stay there, a quick step rests
inside the band, a staircase 0 -> 5 -> 10 -> 5 -> 0 N follows the hysteresis loop of
`solve_statics_history`, a dither at the first mode does not walk a held state, and the
friction factors and segment tensions stay inside the capstan bounds through loading,
sticking and unloading.

All four simulations share one compiled program: the 8-disk paper robot, the default Tsit5 at
rtol 1e-5, a `SampledTension` of `SAMPLES` samples over `DURATION` s in cable 1, outputs at
`RATE`. The robot rings at its first mode (~4.9 Hz) for seconds after every change of the load
(its damping is light), so a rest position is the mean tip x over a window of `WINDOW` s, ten
periods of that mode. The numbers checked are the same to 5 digits at rtol 1e-4 and 1e-6 (the
steps are set by the robot's fast modes, not by the tolerance). Cold (an empty compilation
cache, one core, optimised XLA) the module takes ~60 s: ~20 s compiling the simulation, ~20 s
for `solve_statics_history` with its row 0, ~3.5 s a run (135 s under the suite's
`JAX_DISABLE_MOST_OPTIMIZATIONS`, the runs' machine code unoptimised). Passivity on random
states, the integrator's coupling and the 4-disk checks of this law are in
tests/test_stiction.py.

The same checks for the law with another stick fraction, or for the Dahl-type law that
"stiction" was before issue 30 (`Dahl` of tests/test_stiction.py, which creeps), with the
numbers they measure (the docstrings' "measured"):

    python tests/test_stiction_hold.py [stiction|stiction:R_BA|dahl] [--rtol R]
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

import cr_jax as cr

pytestmark = pytest.mark.optimised  # long simulations (conftest.py)

ROBOT = cr.paper_robot()
MODEL = cr.ModelOptions(friction="stiction")
INTEGRATOR = cr.Integrator(rtol=1e-5)
DURATION, SAMPLES, RATE = 22.0, 1101, 100.0  # s, profile samples (every 20 ms), output Hz
TIMES = np.linspace(0.0, DURATION, SAMPLES)
WINDOW = 2.05  # s, ten periods of the first mode
HOLD_RAMP, HELD = 6.0, 16.0  # s: 0 -> 5 N over 6 s, 10 s of hold to 16 s
STAIRS = (0.0, 5.0, 10.0, 5.0, 0.0)  # N, each reached by a 3 s ramp and held for 2.5 s
STAIR_RAMP, STAIR = 3.0, 5.5  # s
#: The dither run: 0 -> 5 N over 4 s, down to `DITHER_HELD` N over 2 s (every contact then
#: sticks inside the band), a sine of `DITHER_AMPLITUDE` N at the first mode over `DITHER`
#: (start, end) s, and at the end a quick drop to 1 N (`DROP`) that leaves the held states
#: beyond the shrunken band, |ζ/β| > 1.
DITHER_HELD, DITHER_AMPLITUDE, DITHER_FREQUENCY = 4.8, 1e-3, 4.87  # N, N, Hz
DITHER = (8.55, 8.55 + 20 / DITHER_FREQUENCY)  # s, 20 cycles
DROP = (20.0, 20.2, 1.0)  # s, s, N


def _smooth(t: np.ndarray, start: float, length: float) -> np.ndarray:
    """0 before `start`, 1 after `start + length` (s), a raised cosine between."""
    return 0.5 - 0.5 * np.cos(np.pi * np.clip((t - start) / length, 0.0, 1.0))


def hold_profile(t: np.ndarray) -> np.ndarray:
    """Cable-1 tension (K,) N of the ramp and hold."""
    return 5.0 * _smooth(t, 0.0, HOLD_RAMP)


def step_profile(t: np.ndarray) -> np.ndarray:
    """5 N reached within one sample interval (20 ms, a tenth of the first mode's period)."""
    return 5.0 * np.clip(t / TIMES[1], 0.0, 1.0)


def stair_profile(t: np.ndarray) -> np.ndarray:
    """Cable-1 tension (K,) N through `STAIRS`, each stair a raised cosine of `STAIR_RAMP` s
    and a hold, `STAIR` s in all."""
    value = np.full_like(t, STAIRS[0])
    for k in range(1, len(STAIRS)):
        value += (STAIRS[k] - STAIRS[k - 1]) * _smooth(t, (k - 1) * STAIR, STAIR_RAMP)
    return value


def dither_profile(t: np.ndarray, amplitude: float = DITHER_AMPLITUDE) -> np.ndarray:
    """Cable-1 tension (K,) N of the dither run (`DITHER_HELD`), a sine of `amplitude` N (at
    the samples every 20 ms: ~10 a period)."""
    held = 5.0 * _smooth(t, 0.0, 4.0) - (5.0 - DITHER_HELD) * _smooth(t, 4.0, 2.0)
    on = (t >= DITHER[0]) & (t < DITHER[1])
    held = held + np.where(on, amplitude * np.sin(2 * np.pi * DITHER_FREQUENCY
                                                  * (t - DITHER[0])), 0.0)
    fall = _smooth(t, DROP[0], DROP[1] - DROP[0])
    return held * (1.0 - fall) + DROP[2] * fall


def run(cable1: np.ndarray, model=MODEL, integrator=INTEGRATOR) -> cr.SimulationResult:
    """One simulation of the shared program: cable-1 tension samples (`SAMPLES`,) N."""
    values = np.stack([cable1, 0.0 * cable1, 0.0 * cable1], axis=-1)
    return cr.simulate(ROBOT, cr.Tensions(cr.SampledTension(TIMES, values)), DURATION,
                       sample_rate=RATE, model=model, integrator=integrator)


def rest(res: cr.SimulationResult, end: float) -> float:
    """Rest tip x (m): the mean over the `WINDOW` s before `end` (s)."""
    ts = np.asarray(res.ts)
    w = (ts >= end - WINDOW - 1e-9) & (ts < end - 1e-9)
    return float(np.mean(np.asarray(res.tip_position[w, 0])))


def band(tension: float) -> tuple[float, float]:
    """Tip x (m) at the loading and the unloading bound of `tension` N in cable 1."""
    return tuple(float(cr.solve_statics(ROBOT, cr.Tensions([tension, 0, 0]),
                                        friction_bound=b).tip_position[0])
                 for b in ("loading", "unloading"))


def stair_statics() -> tuple[np.ndarray, bool]:
    """Tip x (m) of `solve_statics_history` at the end of each stair (len(STAIRS) - 1,), the
    staircase in steps of 0.25 N, and whether every row converged."""
    rows = [np.array([STAIRS[0]])]
    for a, b in zip(STAIRS[:-1], STAIRS[1:]):
        rows.append(np.linspace(a, b, int(round(abs(b - a) / 0.25)) + 1)[1:])
    t1 = np.concatenate(rows)
    sol = cr.solve_statics_history(ROBOT, np.stack([t1, 0 * t1, 0 * t1], axis=-1))
    ends = np.cumsum([int(round(abs(b - a) / 0.25)) for a, b in zip(STAIRS[:-1], STAIRS[1:])])
    return np.asarray(sol.tip_position[ends, 0]), bool(np.all(np.asarray(sol.success)))


@jax.jit
@jax.vmap
def _angles_and_scale(q, applied):
    """Contact angles η and presliding scales β (N-1, C) at each output."""
    kin = cr.model.forward_kinematics(q, ROBOT.segment_length)
    eta = cr.model.contact_angles(cr.model.cable_segments(ROBOT, kin)[0])
    return eta, cr.model.presliding_scale(ROBOT, eta, applied)


def bound_violations(res: cr.SimulationResult) -> dict[str, float]:
    """The largest |ζ/β| over the run, the largest |s| - 1 and the largest relative excess of
    a segment-tension ratio T_{i+1}/T_i over the capstan bounds e^{±μη} (rubbing contacts)."""
    eta, beta = map(np.asarray, _angles_and_scale(res.q, res.applied_tensions))
    mask = np.asarray(ROBOT.contact_mask, bool)
    seg = np.asarray(res.segment_tensions)
    loaded = mask[None] & (seg[:, :-1] > 1e-6)
    ratio = np.where(loaded, seg[:, 1:], 1.0) / np.where(loaded, seg[:, :-1], 1.0)
    mu = float(ROBOT.friction_coefficient)
    excess = np.maximum(ratio / np.exp(mu * eta) - 1.0, np.exp(-mu * eta) / ratio - 1.0)
    return {"ratio": float(np.max(np.abs(np.asarray(res.friction_state) / beta)[:, mask])),
            "factor": float(np.max(np.abs(np.asarray(res.friction_factor))) - 1.0),
            "tension": float(np.max(excess[loaded]))}


def measure(results: dict[str, cr.SimulationResult]) -> dict[str, float]:
    """The numbers the tests check (fractions of the band at the tension concerned)."""
    out = {}
    lo, hi = band(5.0)
    width = hi - lo
    if "hold" in results:
        res = results["hold"]
        out["hold_from_loading"] = (rest(res, HELD) - lo) / width
        out["hold_moved_last_5s"] = (rest(res, HELD) - rest(res, HELD - 5.0)) / width
        out["hold_at_end"] = (rest(res, DURATION) - lo) / width
    if "step" in results:
        out["step_rests"] = [(rest(results["step"], t) - lo) / width
                             for t in (4.0, 9.0, 14.0, DURATION)]
    if "stairs" in results:
        want, out["stairs_statics_converged"] = stair_statics()
        got = np.array([rest(results["stairs"], k * STAIR) for k in range(1, len(STAIRS))])
        widths = [abs(np.subtract(*band(t))) if t > 0 else abs(np.subtract(*band(10.0)))
                  for t in STAIRS[1:]]
        out["stairs_error"] = list((got - want) / np.array(widths))
    if "dither" in results:
        res = results["dither"]
        dlo, dhi = band(DITHER_HELD)
        before, after = rest(res, DITHER[0]), rest(res, DROP[0] - 0.05)
        out["dither_rest"] = (before - dlo) / (dhi - dlo)
        out["dither_walk"] = (after - before) / (dhi - dlo)
        ts = np.asarray(res.ts)
        on = (ts >= DITHER[1] - 2 / DITHER_FREQUENCY) & (ts < DITHER[1])
        out["dither_ptp_mm"] = 1e3 * float(np.ptp(np.asarray(res.tip_position[on, 0])))
        out.update({f"bound_{k}": v for k, v in bound_violations(res).items()})
    return out


PROFILES = {"hold": hold_profile, "step": step_profile, "stairs": stair_profile,
            "dither": dither_profile}


@pytest.fixture(scope="module")
def numbers() -> dict[str, float]:
    return measure({name: run(fn(TIMES)) for name, fn in PROFILES.items()})


def test_slow_ramp_and_hold_rest_at_the_loading_bound(numbers):
    """After a 4 s ramp to 5 N and 10 s of hold the tip rests within 2 % of the band of the
    loading bound and moves less than 0.2 % of the band over the last 5 s. Measured: 0.72 %
    and 0.11 % (the Dahl-type law: 6.1 % and 2.2 %, still creeping)."""
    assert abs(numbers["hold_from_loading"]) < 0.02, numbers["hold_from_loading"]
    assert abs(numbers["hold_moved_last_5s"]) < 0.002, numbers["hold_moved_last_5s"]


def test_step_rests_strictly_inside_the_band(numbers):
    """A 5 N step (20 ms) rings and rests inside the band, 4, 9 and 14 s after it, at least
    5 % of the band from either bound. Measured: 43.7, 45.7, 45.4 and 45.1 % (4, 9, 14,
    22 s)."""
    assert all(0.05 < x < 0.95 for x in numbers["step_rests"]), numbers["step_rests"]


def test_staircase_follows_the_loop_of_the_history_statics(numbers):
    """0 -> 5 -> 10 -> 5 -> 0 N with holds: the rest at the end of each hold is the one of
    `solve_statics_history`, to 2.5 % of the band at that tension (10 N's at 0 N).
    Measured: 0.89, -0.03, -2.13, -0.01 % (the Dahl-type law: 5.7, -0.1, -4.3, -0.01 %; the
    -2 % is the rebound of the robot after the ramp, not creep)."""
    assert numbers["stairs_statics_converged"]
    assert np.all(np.abs(numbers["stairs_error"]) < 0.025), numbers["stairs_error"]


def test_dither_at_the_first_mode_does_not_walk_a_held_state(numbers):
    """A held state inside the band (5 N, then 4.8 N) under 20 cycles of a 1 mN dither at the
    first mode (the tip swings 1.3 mm peak to peak): its rest moves less than 0.5 % of the
    band. Measured: -0.08 %, 0.004 % per cycle (the Dahl-type law: +4.1 %, 0.2 % per
    cycle)."""
    assert 0.1 < numbers["dither_rest"] < 0.9, numbers["dither_rest"]
    assert abs(numbers["dither_walk"]) < 0.005, numbers["dither_walk"]


def test_factors_and_tensions_stay_inside_the_capstan_bounds(numbers):
    """Through loading, sticking, the dither and a quick drop to 1 N (which leaves the held
    states beyond the shrunken band, |ζ/β| > 1): every friction factor in [-1, 1] and every
    segment tension within the capstan bounds e^{∓μη} of its neighbour (to rounding).
    Measured: |ζ/β| up to 1.69, max |s| = 1, no tension ratio beyond its bound."""
    assert numbers["bound_ratio"] > 1.05, numbers["bound_ratio"]  # the clip does act
    assert numbers["bound_factor"] <= 0.0, numbers["bound_factor"]
    assert numbers["bound_tension"] < 1e-9, numbers["bound_tension"]


if __name__ == "__main__":
    import argparse
    import time

    p = argparse.ArgumentParser()
    p.add_argument("law", nargs="?", default="stiction")
    p.add_argument("--rtol", type=float, default=1e-5)
    p.add_argument("--only", default=",".join(PROFILES))
    p.add_argument("--dither", type=float, default=DITHER_AMPLITUDE)
    args = p.parse_args()
    name, _, stick = args.law.partition(":")
    if stick:  # the module's functions read ROBOT
        ROBOT = cr.paper_robot(stick_fraction=float(stick))
    if name == "dahl":  # the Dahl-type law, a user-defined law of tests/test_stiction.py
        from test_stiction import Dahl

        law = Dahl()
    else:
        law = name
    model, integrator = cr.ModelOptions(friction=law), cr.Integrator(rtol=args.rtol)
    results = {}
    for key in args.only.split(","):
        start = time.perf_counter()
        cable1 = (dither_profile(TIMES, args.dither) if key == "dither"
                  else PROFILES[key](TIMES))
        results[key] = run(cable1, model, integrator)
        print(f"{key}: {int(results[key].num_steps)} steps, "
              f"{time.perf_counter() - start:.1f} s", flush=True)
    for key, value in measure(results).items():
        shown = value if isinstance(value, bool) else np.round(value, 5).tolist()
        print(f"{args.law} rtol {args.rtol:g}: {key} = {shown}")
