"""Sweep plots (PNG, matplotlib's Agg backend; imported only when plots are written).

Torques are knee motor torques in N*m (positive in the joint's positive direction),
angles are knee angles in rad (authors' convention).
"""

from __future__ import annotations

import math

import numpy as np

from adaptive_spring.sweep import ScenarioOutcome

DPI = 80


def preload() -> None:
    """Import the plotting stack (before forking the processes that draw)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: F401
    from matplotlib.figure import Figure  # noqa: F401


def _figure(**kw):
    # The object API, without pyplot: no global state, and a quicker import.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(**kw)
    FigureCanvasAgg(fig)
    return fig


def _grid(n: int):
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig = _figure(figsize=(4.2 * cols, 3.3 * rows))
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    fig.subplots_adjust(left=0.07, right=0.99, bottom=0.1 / rows ** 0.5, top=1 - 0.06 / rows ** 0.5,
                        wspace=0.3, hspace=0.45)  # fmt: skip
    return fig, axes.flat


def _title(o: ScenarioOutcome) -> str:
    s = o.baseline.scenario
    return f"{o.label}: m={s.m:g} T={s.T:g} A={s.A:g} h0={s.h0:g}"


def torque_angle(outcomes: list[ScenarioOutcome], path: str) -> None:
    """The paper's Fig. 2: knee motor torque against knee angle, without and with the
    fitted spring, and the fitted spring line."""
    fig, axes = _grid(len(outcomes))
    for ax, o in zip(axes, outcomes, strict=False):
        b = o.baseline
        if b.status == "ok":
            a = b.windowed("alpha")
            ax.plot(a, b.windowed("tau_motor"), lw=0.8, label="no spring")
            if o.fit is not None:
                xs = np.linspace(a.min(), a.max(), 2)
                ax.plot(xs, o.fit.k * (xs - o.fit.alpha0) * -1, "k--", lw=0.8,
                        label=f"fit: -{o.fit.k:.2f}(α-({o.fit.alpha0:.2f}))")  # fmt: skip
        if o.spring is not None and o.spring.status == "ok":
            ax.plot(o.spring.windowed("alpha"), o.spring.windowed("tau_motor"), lw=0.8,
                    label="with spring (motor)")  # fmt: skip
        ax.set_title(_title(o), fontsize=8)
        ax.set_xlabel("knee angle α (rad)")
        ax.set_ylabel("knee motor torque (N·m)")
        ax.locator_params(nbins=5)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    fig.savefig(path, dpi=DPI, format="png")


def torque_cycle(outcomes: list[ScenarioOutcome], path: str) -> None:
    """Knee motor torque over the last whole cycle of the window, without and with
    the spring."""
    fig, axes = _grid(len(outcomes))
    for ax, o in zip(axes, outcomes, strict=False):
        for run, name in ((o.baseline, "no spring"), (o.spring, "spring"), (o.refined, "refined")):
            if run is None or run.status != "ok":
                continue
            n = round(run.scenario.T * run.scenario.control_rate)
            s, e = run.window
            t = run.log["t"][e - n : e] - run.log["t"][e - n]
            ax.plot(t, run.log["tau_motor"][e - n : e], lw=0.9, label=name)
        ax.set_title(_title(o), fontsize=8)
        ax.set_xlabel("time in cycle (s)")
        ax.set_ylabel("knee motor torque (N·m)")
        ax.locator_params(nbins=5)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    fig.savefig(path, dpi=DPI, format="png")


def energy_bars(outcomes: list[ScenarioOutcome], path: str) -> None:
    """Joule energy over the whole-cycle window per scenario (log scale)."""
    fig = _figure(figsize=(max(5.0, 1.2 * len(outcomes)), 3.5))
    ax = fig.subplots()
    fig.subplots_adjust(left=0.12, right=0.98, bottom=0.2, top=0.9)
    x = np.arange(len(outcomes))
    rows = [o.row for o in outcomes]
    w = 0.27
    for i, (key, name) in enumerate((("E0", "no spring"), ("Ea", "closed-form spring"),
                                     ("Ea_refined", "refined spring"))):  # fmt: skip
        vals = np.array([r.get(key, float("nan")) for r in rows], dtype=float)
        ax.bar(x + (i - 1) * w, np.where(np.isfinite(vals), vals, 0), w, label=name)
    ax.set_yscale("log")
    ax.set_xticks(x, [o.label for o in outcomes], rotation=20, fontsize=8)
    ax.set_ylabel("knee Joule energy E (J)")
    ax.set_title("E = K·Σ τ²·Δt over whole cycles", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, axis="y")
    fig.savefig(path, dpi=DPI, format="png")
