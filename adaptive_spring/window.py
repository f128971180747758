"""Automatic whole-cycle window of a periodic log.

The energy of a cyclic task is only comparable between runs over whole cycles of the
steady motion: a partial cycle weighs some phases twice, and the start-up transient
(the body dropping onto the leg, the hold, the first cycle while the tracking lag
settles) is not part of the task. :func:`find_window` returns ``[start, end)`` (sample
indices, end excluded) covering an integer number of periods of the steady part.

Method, in samples (``P`` may be fractional; signals are linearly interpolated):

1. Period, coarse: the normalized difference function of the mean-removed angle,
   ``d(L) = mean((x_i - x_{i+L})**2)`` (the autocorrelation in difference form,
   computed with an FFT), divided by its running mean (the YIN normalisation). The
   period is the smallest lag whose local minimum is within ``OCTAVE_SLACK`` of the
   deepest one, which avoids picking a multiple of the period; a parabola through the
   three samples around it gives a sub-sample value.
2. Steady state: for each candidate start ``s``, the cycle ``[s, s+P)`` is compared with
   the next one: ``D(s) = rms(x(t) - x(t+P))`` over the cycle, for the angle and for the
   torque. A cycle is steady when both are small: the angle within
   ``hypot(shape_tol, noise_factor*floor)`` of its typical cycle peak-to-peak, with
   ``shape_tol`` = 0.5 %, ``floor`` its best (10th percentile) mismatch, and
   ``noise_factor`` = 1.5 (noise adds to every cycle's mismatch in quadrature); the
   torque within ``torque_factor`` (2) times its median cycle-to-cycle difference, or
   ``TORQUE_TOL`` (5 %) of its cycle peak-to-peak, whichever is larger (the
   torque of a real stand is never exactly periodic: stick-slip steps, hysteresis, so
   only its start-up transient is rejected). The steady part is the longest run of
   steady starts.
3. Period, fine: on the later half of the steady part (where a slowly decaying lag,
   which mimics a longer period, is smallest), ``sum_m mean((x(t) - x(t+m*P))**2)``
   over all available multiples ``m`` is minimized by golden-section search in
   ``P +- 1``. Steps 2-3 are done twice, then step 2 once more with the final period.
4. Window: from the first steady sample, ``floor(len/P)`` whole cycles; ``end = start +
   round(n_cycles*P)`` (so the window is whole cycles to half a sample). Fewer than
   ``min_cycles`` (2) raises :class:`~adaptive_spring.errors.LogError`.

Nothing here depends on a particular log: there are no fixed sample counts, and every
tolerance is relative to the log's own amplitude or repeatability.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from adaptive_spring.errors import FitError, LogError
from adaptive_spring.optimize import golden_section

MIN_PERIOD = 4.0  # samples; below this a "cycle" is sampling noise
OCTAVE_SLACK = 0.1  # a shorter-lag minimum this close to the deepest one is preferred
TORQUE_TOL = 0.05  # torque cycle-to-cycle RMS difference always accepted, / cycle ptp
ANGLE_MIN_STD = 1e-3  # rad; an angle that moves less leaves the spring fit degenerate


@dataclass(frozen=True)
class Window:
    """An automatic window.

    start, end: sample indices, end excluded; period_samples: period in samples
    (fractional); period_s: period in s; n_cycles: whole cycles in the window;
    steady_start, steady_end: the steady part found (end excluded); mismatch: the
    largest angle cycle-to-cycle RMS difference inside the window, relative to the
    angle's cycle peak-to-peak.
    """

    start: int
    end: int
    period_samples: float
    period_s: float
    n_cycles: int
    steady_start: int
    steady_end: int
    mismatch: float

    @property
    def n(self) -> int:
        return self.end - self.start


def check_angle_moves(alpha: np.ndarray, *, what: str = "the log") -> None:
    """Raise FitError when the angle's std is below ``ANGLE_MIN_STD`` (degenerate fit)."""
    std = float(np.std(alpha)) if alpha.size else 0.0
    if not std >= ANGLE_MIN_STD:
        raise FitError(
            f"angle hardly moves over {what} (std {std:.2e} rad < {ANGLE_MIN_STD:g} rad): "
            "the spring fit is degenerate"
        )


def difference_function(x: np.ndarray, *, max_lag: int) -> np.ndarray:
    """``d(L) = mean_i (x_i - x_{i+L})**2`` for ``L = 0..max_lag`` (FFT, O(n log n))."""
    x = np.asarray(x, dtype=float) - float(np.mean(x))
    n = x.size
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    spec = np.fft.rfft(x, nfft)
    r = np.fft.irfft(spec * np.conj(spec), nfft)[: max_lag + 1]
    c = np.concatenate([[0.0], np.cumsum(x * x)])
    lag = np.arange(max_lag + 1)
    d = (c[n - lag] + (c[n] - c[lag]) - 2.0 * r) / (n - lag)
    return np.maximum(d, 0.0)


def coarse_period(x: np.ndarray, *, min_cycles: int = 2) -> float:
    """Period of ``x`` in samples (sub-sample by parabolic interpolation).

    Raises:
      LogError: no repeating motion with at least ``min_cycles`` cycles in the signal.
    """
    n = x.size
    max_lag = int(n // min_cycles)
    if max_lag < MIN_PERIOD + 2:
        raise LogError(f"fewer than {min_cycles} whole cycles: only {n} samples")
    d = difference_function(x, max_lag=max_lag)
    lag = np.arange(1, max_lag + 1)
    cm = np.cumsum(d[1:]) / lag
    dn = np.ones_like(d)
    dn[1:] = np.where(cm > 0, d[1:] / np.where(cm > 0, cm, 1.0), 1.0)
    lo = int(math.ceil(MIN_PERIOD))
    # Local minima in the open range (the last lag cannot be one: no right neighbour).
    idx = np.arange(lo, max_lag)
    is_min = (dn[idx] < dn[idx - 1]) & (dn[idx] <= dn[idx + 1])
    mins = idx[is_min]
    # A true period repeats: its normalized difference is well below 1 (random ~ 1).
    mins = mins[dn[mins] < 0.6]
    if mins.size == 0:
        raise LogError(
            f"fewer than {min_cycles} whole cycles: no repeating motion found in {n} samples"
        )
    best = float(dn[mins].min())
    L = int(mins[dn[mins] <= best + OCTAVE_SLACK][0])
    y0, y1, y2 = d[L - 1], d[L], d[L + 1]
    den = y0 - 2.0 * y1 + y2
    frac = 0.5 * (y0 - y2) / den if den > 0 else 0.0
    return float(L + np.clip(frac, -0.5, 0.5))


def _shifted(x: np.ndarray, lag: float) -> tuple[np.ndarray, np.ndarray]:
    """(x[t], x(t + lag)) for the t where t + lag lies inside the signal."""
    n = x.size
    m = int(math.floor(n - 1 - lag)) + 1
    if m <= 0:
        return x[:0], x[:0]
    t = np.arange(m) + lag
    return x[:m], np.interp(t, np.arange(n), x)


def cycle_mismatch(x: np.ndarray, *, period: float) -> np.ndarray:
    """``D(s) = rms over t in [s, s+P) of x(t) - x(t+P)``, for every start s that has
    two whole cycles after it (length ``n - 2P`` roughly)."""
    a, b = _shifted(x, period)
    w = int(round(period))
    e2 = (a - b) ** 2
    if e2.size < w:
        return np.empty(0)
    c = np.concatenate([[0.0], np.cumsum(e2)])
    return np.sqrt(np.maximum(c[w:] - c[:-w], 0.0) / w)


def _cycle_ptp(x: np.ndarray, *, period: float) -> float:
    """Median peak-to-peak of x over one-period windows."""
    w = max(int(round(period)), 1)
    if x.size <= w:
        return float(np.ptp(x))
    view = np.lib.stride_tricks.sliding_window_view(x, w)[:: max(w // 8, 1)]
    return float(np.median(view.max(axis=1) - view.min(axis=1)))


def steady_mask(
    alpha: np.ndarray,
    tau: np.ndarray | None,
    *,
    period: float,
    shape_tol: float,
    noise_factor: float,
    torque_factor: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Boolean steady flag per candidate start, and the angle mismatch relative to the
    angle's cycle peak-to-peak (see the module docstring, step 2)."""
    da = cycle_mismatch(alpha, period=period)
    scale = max(_cycle_ptp(alpha, period=period), 1e-12)
    rel = da / scale
    if rel.size == 0:
        return np.zeros(0, dtype=bool), rel
    # Noise adds the same amount to every cycle's mismatch, in quadrature; the floor is
    # the log's best (10th percentile) repeatability.
    floor = float(np.quantile(rel, 0.1))
    thr_a = math.hypot(shape_tol, noise_factor * floor)
    ok = rel <= thr_a
    if tau is not None:
        dt_ = cycle_mismatch(tau, period=period)[: rel.size]
        # Floor: a perfectly periodic (simulated) torque has a tiny median difference.
        scale_t = _cycle_ptp(tau, period=period)
        thr_t = max(torque_factor * float(np.median(dt_)), TORQUE_TOL * scale_t)
        ok &= dt_ <= thr_t
    return ok, rel


def _longest_run(ok: np.ndarray) -> tuple[int, int]:
    """(first, last+1) of the longest run of True; the earliest one on a tie."""
    best = (0, 0)
    i = 0
    n = ok.size
    while i < n:
        if ok[i]:
            j = i
            while j < n and ok[j]:
                j += 1
            if j - i > best[1] - best[0]:
                best = (i, j)
            i = j
        else:
            i += 1
    return best


def refine_period(x: np.ndarray, *, period: float) -> float:
    """Sub-sample period: minimize the mean squared difference of x with itself shifted
    by every available multiple of P, over ``P +- 1`` (golden section)."""

    def cost(p: float) -> float:
        total = 0.0
        m = 1
        while (m + 1) * p <= x.size - 1 or m == 1:
            a, b = _shifted(x, m * p)
            if a.size == 0:
                break
            total += float(np.mean((a - b) ** 2))
            m += 1
        return total

    lo, hi = max(period - 1.0, MIN_PERIOD), period + 1.0
    if hi * 2 > x.size - 1:
        hi = max((x.size - 1) / 2.0, lo)
    return golden_section(cost, lo, hi, iters=40)  # bracket shrinks to ~2e-8 samples


def find_window(
    alpha: np.ndarray,
    *,
    dt: float,
    tau: np.ndarray | None = None,
    min_cycles: int = 2,
    shape_tol: float = 0.005,
    noise_factor: float = 1.5,
    torque_factor: float = 2.0,
) -> Window:
    """Whole-cycle window of the steady part of a log.

    Args:
      alpha: (n,) knee angle, rad (the commanded motion shows best in it).
      dt: sample period, s.
      tau: (n,) motor torque, N*m, or None; when given, its transient must have settled
        too.
      min_cycles: fewest whole cycles accepted.
      shape_tol: angle cycle-to-cycle RMS difference accepted, relative to the angle's
        cycle peak-to-peak.
      noise_factor: multiple of the angle's own best repeatability accepted.
      torque_factor: multiple of the torque's median cycle-to-cycle difference accepted.

    Raises:
      FitError: the angle hardly moves.
      LogError: no repeating motion, or fewer than ``min_cycles`` steady whole cycles.
    """
    alpha = np.asarray(alpha, dtype=float)
    tau = None if tau is None else np.asarray(tau, dtype=float)
    check_angle_moves(alpha)
    n = alpha.size
    period = coarse_period(alpha, min_cycles=min_cycles)
    for it in range(3):
        ok, rel = steady_mask(
            alpha,
            tau,
            period=period,
            shape_tol=shape_tol,
            noise_factor=noise_factor,
            torque_factor=torque_factor,
        )
        first, last = _longest_run(ok)
        if last <= first:
            raise LogError(
                f"fewer than {min_cycles} whole cycles: no two consecutive cycles agree "
                f"(period {period * dt:.4g} s, {n} samples)"
            )
        # Starts first..last-1 are steady: each cycle agrees with the next, so the data
        # from `first` to the end of the cycle after the last steady start is steady.
        s0, s1 = first, min(n, int(math.floor(last - 1 + 2 * period)) + 1)
        if it == 2:
            break
        # Refine on the later half of the steady part: a slowly decaying tracking lag
        # looks like a longer period, and is smallest there.
        late = alpha[max(s0, s1 - max((s1 - s0) // 2, int(2.2 * period) + 2)) : s1]
        if late.size > 2 * period + 2:
            try:
                period = refine_period(late, period=coarse_period(late, min_cycles=2))
            except LogError:
                period = refine_period(late, period=period)
    n_cycles = int(math.floor((s1 - s0) / period + 1e-9))
    if n_cycles < min_cycles:
        raise LogError(
            f"fewer than {min_cycles} whole cycles: the steady part [{s0}, {s1}) holds "
            f"{(s1 - s0) / period:.2f} cycles of {period * dt:.4g} s"
        )
    end = s0 + int(round(n_cycles * period))
    end = min(end, n)
    inside = rel[s0 : max(s0 + 1, end - int(round(2 * period)) + 1)]
    return Window(
        start=s0,
        end=end,
        period_samples=period,
        period_s=period * dt,
        n_cycles=n_cycles,
        steady_start=s0,
        steady_end=s1,
        mismatch=float(inside.max()) if inside.size else float("nan"),
    )


def estimate_period(alpha: np.ndarray, *, dt: float) -> float | None:
    """Period of the steady motion in s, or None when none is found (for reporting with
    an explicit window)."""
    try:
        return find_window(alpha, dt=dt).period_s
    except (LogError, FitError):
        return None
