"""Analysis of finished trajectories, in plain numpy: the paper's FFT and its peaks, the timings
of the first extrema, disk position errors and window means. Used by the dynamics
reproduction; public as `cr_jax.paper`.

Signals are sampled at times `ts` (T,) s; positions are in m (base frame).
"""

from __future__ import annotations

from typing import Any

import numpy as np

FFT_RATE = 30_000.0  # Hz, the paper's uniform resampling rate
FFT_POINTS = 2**15  # the paper's FFT length: bins of FFT_RATE / FFT_POINTS = 0.9155 Hz


def disk_errors_percent(positions, reference) -> np.ndarray:
    """100 |p_i − p_i,ref| / |p_i,ref| per disk, (N,) for positions/reference (N, 3) m."""
    p, r = np.asarray(positions), np.asarray(reference)
    return 100.0 * np.linalg.norm(p - r, axis=-1) / np.linalg.norm(r, axis=-1)


def fft_magnitude(ts, signal, rate: float = FFT_RATE, n_fft: int = FFT_POINTS):
    """The paper's FFT: `signal` (T,) at times `ts` (s) resampled linearly at `rate` Hz over
    [ts[0], ts[-1]], zero-padded to `n_fft` points. Returns (frequencies (n_fft//2+1,) Hz,
    magnitude |X_k| / number of samples, the samples used)."""
    ts, signal = np.asarray(ts, float), np.asarray(signal, float)
    n = int(np.floor((ts[-1] - ts[0]) * rate + 1e-9)) + 1
    if n > n_fft:
        raise ValueError(f"{n} samples at {rate} Hz do not fit a {n_fft}-point FFT")
    uniform = ts[0] + np.arange(n) / rate
    x = np.interp(uniform, ts, signal)
    spectrum = np.abs(np.fft.rfft(x, n_fft)) / n
    return np.fft.rfftfreq(n_fft, 1.0 / rate), spectrum, n


def spectral_peaks(freqs, magnitude, f_min: float = 0.5, f_max: float = 50.0, count: int = 3):
    """The `count` largest local maxima of `magnitude` in (f_min, f_max) Hz, by height:
    list of (frequency Hz, magnitude)."""
    f, m = np.asarray(freqs), np.asarray(magnitude)
    inner = np.arange(1, len(m) - 1)
    is_peak = (m[inner] >= m[inner - 1]) & (m[inner] >= m[inner + 1])
    idx = inner[is_peak & (f[inner] > f_min) & (f[inner] < f_max)]
    idx = idx[np.argsort(m[idx])[::-1][:count]]
    return [(float(f[i]), float(m[i])) for i in idx]


def first_extremum(ts, x, kind: str, start: int = 0) -> int:
    """Index of the first local minimum (`kind="min"`) or maximum of x (T,) at or after `start`."""
    x = np.asarray(x)
    sign = 1.0 if kind == "max" else -1.0
    for k in range(max(start, 1), len(x) - 1):
        if sign * x[k] >= sign * x[k - 1] and sign * x[k] > sign * x[k + 1]:
            return k
    raise ValueError(f"no local {kind} after t = {float(np.asarray(ts)[start]):.4f} s")


#: The zero-actuation timings count only swings of at least this fraction of the signal's range
#: (the ripples of the higher modes riding on the first one are not extrema of the motion).
SWING_FRACTION = 0.05


def large_extrema(x, fraction: float = SWING_FRACTION) -> list[tuple[int, str]]:
    """The extrema of x (T,) that end a swing of at least `fraction` of its range, in order, as
    (index, "min" | "max"): a zigzag filter, which skips the small ripples between them."""
    x = np.asarray(x, dtype=float)
    threshold = fraction * float(np.ptp(x))
    out: list[tuple[int, str]] = []
    hi = lo = 0  # running extremes since the last kept extremum
    trend = 0  # +1 rising, -1 falling, 0 not yet known
    for k in range(1, len(x)):
        if x[k] > x[hi]:
            hi = k
        if x[k] < x[lo]:
            lo = k
        if trend >= 0 and x[hi] - x[k] >= threshold and hi > 0:
            out.append((hi, "max"))
            trend, lo = -1, k
        elif trend <= 0 and x[k] - x[lo] >= threshold and lo > 0:
            out.append((lo, "min"))
            trend, hi = 1, k
    return out


def zero_actuation_timings(ts, x, fraction: float = SWING_FRACTION) -> dict[str, float]:
    """Drop (release → first large minimum of x) and spring-up (→ the next large maximum)
    times, s, for the x (T,) of one disk; "large": `large_extrema` with `fraction`."""
    ts = np.asarray(ts)
    extrema = large_extrema(x, fraction)
    minima = [k for k, kind in extrema if kind == "min"]
    if not minima:
        raise ValueError("no local min of the signal: it does not drop")
    i_min = minima[0]
    maxima = [k for k, kind in extrema if kind == "max" and k > i_min]
    if not maxima:
        raise ValueError(f"no local max after t = {float(ts[i_min]):.4f} s")
    i_max = maxima[0]
    return {"drop_s": float(ts[i_min] - ts[0]), "spring_up_s": float(ts[i_max] - ts[i_min]),
            "drop_index": i_min, "spring_up_index": i_max}


def step_timings(ts, disk_x) -> dict[str, Any]:
    """Cable-step phases from disk x positions (T, N): "downward" ends at the deepest dip of any
    disk below its start before the tip's first maximum; "upward" runs from there to that
    maximum."""
    ts, x = np.asarray(ts), np.asarray(disk_x)
    dx = x - x[0]
    i_peak = first_extremum(ts, x[:, -1], "max")
    window = dx[: i_peak + 1]
    i_down, disk = np.unravel_index(int(np.argmin(window)), window.shape)
    depth = float(window[i_down, disk])
    if depth >= 0:  # no disk moves down first
        i_down, disk, depth = 0, -1, 0.0
    return {"down_s": float(ts[i_down] - ts[0]), "up_s": float(ts[i_peak] - ts[i_down]),
            "dip_mm": float(-1e3 * depth), "dip_disk": int(disk) + 1, "down_index": int(i_down),
            "up_index": int(i_peak), "first_tip_peak_s": float(ts[i_peak] - ts[0])}


def window_mean(ts, positions, t0: float, t1: float) -> np.ndarray:
    """Mean of `positions` (T, ...) over the samples with t0 <= ts <= t1 (s), ends included."""
    ts = np.asarray(ts)
    sel = (ts >= t0 - 1e-12) & (ts <= t1 + 1e-12)
    return np.asarray(positions)[sel].mean(axis=0)
