"""Sweep plots (PNG, matplotlib's Agg backend; imported only when plots are written).

The figures are drawn from ``plotworker.PlotCase`` records (plain data), usually in the
plot worker process.

Torques are knee motor torques in N*m (positive in the joint's positive direction),
angles are knee angles in rad (authors' convention).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from adaptive_spring.plotworker import FIGURE_FILES, PlotCase, run_and_exit

DPI = 80
PNG_OPTIONS = {"compress_level": 3}  # zlib 3 vs the default 6: ~12 % faster, files 5 % larger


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
    fig.subplots_adjust(left=0.07, right=0.99, bottom=0.1 / rows**0.5, top=1 - 0.13 / rows**0.5,
                        wspace=0.22, hspace=0.35)  # fmt: skip
    return fig, axes


def _finish(fig, axes, *, xlabel: str, ylabel: str, path: str) -> None:
    # Labels on the outer axes and one legend for the figure: matplotlib's cost is per
    # text artist, and these figures are drawn on every sweep.
    for ax in axes[-1, :]:
        ax.set_xlabel(xlabel, fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel(ylabel, fontsize=8)
    for ax in axes.flat:
        ax.locator_params(nbins=4)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    handles, labels = {}, []
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in handles:
                handles[lab] = h
                labels.append(lab)
    fig.legend([handles[x] for x in labels], labels, loc="upper center", ncols=len(labels),
               fontsize=7, frameon=False)  # fmt: skip
    fig.savefig(path, dpi=DPI, format="png", pil_kwargs=PNG_OPTIONS)


def torque_angle(cases: list[PlotCase], path: str) -> None:
    """The paper's Fig. 2: knee motor torque against knee angle, without and with the
    fitted spring, and the fitted spring line."""
    fig, axes = _grid(len(cases))
    for ax, c in zip(axes.flat, cases, strict=False):
        title = c.title
        base = c.runs.get("baseline")
        if base is not None:
            a = base["alpha"]
            ax.plot(a, base["tau_motor"], lw=0.8, label="no spring")
            if c.fit is not None:
                k, a0 = c.fit
                xs = np.array([a.min(), a.max()])
                ax.plot(xs, -k * (xs - a0), "k--", lw=0.8, label="fitted line -k*(α-α0*)")
                title += f"\nk*={k:.2f} N·m/rad, α0*={a0:.2f} rad"
        spring = c.runs.get("spring")
        if spring is not None:
            ax.plot(spring["alpha"], spring["tau_motor"], lw=0.8,
                    label="with the spring (motor torque)")  # fmt: skip
        ax.set_title(title, fontsize=7)
    _finish(fig, axes, xlabel="knee angle α (rad)", ylabel="knee motor torque (N·m)", path=path)


def torque_cycle(cases: list[PlotCase], path: str) -> None:
    """Knee motor torque over the last whole cycle of the window, without and with
    the spring."""
    fig, axes = _grid(len(cases))
    names = {"baseline": "no spring", "spring": "closed-form spring", "refined": "refined spring"}
    for ax, c in zip(axes.flat, cases, strict=False):
        n = c.period_samples
        for kind, run in c.runs.items():
            t = run["t"][-n:] - run["t"][-n]
            ax.plot(t, run["tau_motor"][-n:], lw=0.9, label=names[kind])
        ax.set_title(c.title, fontsize=7)
    _finish(fig, axes, xlabel="time in the last cycle (s)", ylabel="knee motor torque (N·m)",
            path=path)  # fmt: skip


def energy_bars(cases: list[PlotCase], path: str) -> None:
    """Joule energy over the whole-cycle window per scenario (log scale)."""
    fig = _figure(figsize=(max(5.0, 1.2 * len(cases)), 3.5))
    ax = fig.subplots()
    fig.subplots_adjust(left=0.12, right=0.98, bottom=0.2, top=0.9)
    x = np.arange(len(cases))
    w = 0.27
    for i, (key, name) in enumerate((("E0", "no spring"), ("Ea", "closed-form spring"),
                                     ("Ea_refined", "refined spring"))):  # fmt: skip
        vals = np.array([c.row.get(key, float("nan")) for c in cases], dtype=float)
        ax.bar(x + (i - 1) * w, np.where(np.isfinite(vals), vals, 0), w, label=name)
    ax.set_yscale("log")
    ax.set_xticks(x, [c.label for c in cases], rotation=20, fontsize=8)
    ax.set_ylabel("knee Joule energy E (J)")
    ax.set_title("E = K·Σ τ²·Δt over whole cycles", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, axis="y")
    fig.savefig(path, dpi=DPI, format="png", pil_kwargs=PNG_OPTIONS)


FIGURES = tuple(zip(FIGURE_FILES, ("torque_angle", "torque_cycle", "energy_bars"), strict=True))


def draw_all(cases: list[PlotCase], out_dir: Path, *, parallel: bool) -> list[Path]:
    """Draw every sweep figure into ``out_dir`` (atomically). With ``parallel`` (POSIX),
    the first figure is drawn in a forked child while this process draws the others."""
    from adaptive_spring.io import atomic_write_with

    preload()
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    jobs = []
    for name, fn_name in FIGURES:
        path = out_dir / name
        paths.append(path)
        draw = globals()[fn_name]
        jobs.append(
            lambda draw=draw, path=path: atomic_write_with(path, lambda tmp: draw(cases, tmp))
        )
    pid = 0
    if parallel and hasattr(os, "fork"):
        pid = os.fork()
        if pid == 0:
            run_and_exit(jobs[0])
        jobs = jobs[1:]
    for job in jobs:
        job()
    if pid and os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]) != 0:
        raise RuntimeError(f"drawing {FIGURES[0][0]} failed")
    return paths


def warm_up() -> None:
    # The first draw of a process loads fonts and builds caches (~0.1 s): do it while
    # the simulations still run.
    import io

    fig = _figure(figsize=(2, 2))
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1], label="α τ N·m")
    ax.set_title("warm-up", fontsize=7)
    fig.legend(fontsize=7)
    fig.savefig(io.BytesIO(), dpi=DPI, format="png")
