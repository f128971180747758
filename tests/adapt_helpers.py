"""Synthetic knee logs for the estimator and policy tests."""

from __future__ import annotations

import numpy as np


def synthetic(
    *, k: float = 8.0, a0: float = -2.2, n_cycles: float = 8, period: float = 1.88,
    dt: float = 0.01, hold_s: float = 1.5, amp: float = 0.2, center: float = -0.7,
    noise: float = 0.05, steps: float = 1.5, seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(alpha, tau) of a hold then a sinusoid; ``tau = -k*(alpha - a0)`` (the torque the
    spring (k, a0) would supply in full) plus white noise (N*m std) and stick-slip
    steps: a level that jumps between -steps/2 and +steps/2 N*m, about twice a cycle
    (the authors' logs: smooth torque, median step 0.05 N*m, stick-slip jumps 1-2 N*m).
    """
    rng = np.random.default_rng(seed)
    n_hold = int(round(hold_s / dt))
    n_move = int(round(n_cycles * period / dt))
    t = np.arange(n_move) * dt
    alpha = np.concatenate(
        [np.full(n_hold, center), center - amp * np.sin(2 * np.pi * t / period)]
    )
    tau = -k * (alpha - a0) + noise * rng.standard_normal(alpha.size)
    if steps:  # a telegraph level, +-steps/2 (mean 0), flipping about twice a cycle
        flips = rng.random(alpha.size) < 2 * dt / period
        tau += steps * ((np.cumsum(flips) % 2) - 0.5)
    return alpha, tau
