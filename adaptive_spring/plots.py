"""Sweep plots (PNG, matplotlib's Agg backend; imported only when plots are written).

Torques are knee motor torques in N*m (positive in the joint's positive direction),
angles are knee angles in rad (authors' convention).
"""

from __future__ import annotations

import math
import os
import pickle
import sys
from pathlib import Path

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
    fig.savefig(path, dpi=DPI, format="png")


def _title(o: ScenarioOutcome) -> str:
    s = o.baseline.scenario
    return f"{o.label}: m={s.m:g} T={s.T:g} A={s.A:g} h0={s.h0:g}"


def torque_angle(outcomes: list[ScenarioOutcome], path: str) -> None:
    """The paper's Fig. 2: knee motor torque against knee angle, without and with the
    fitted spring, and the fitted spring line."""
    fig, axes = _grid(len(outcomes))
    for ax, o in zip(axes.flat, outcomes, strict=False):
        b = o.baseline
        title = _title(o)
        if b.status == "ok":
            a = b.windowed("alpha")
            ax.plot(a, b.windowed("tau_motor"), lw=0.8, label="no spring")
            if o.fit is not None:
                xs = np.array([a.min(), a.max()])
                ax.plot(xs, -o.fit.k * (xs - o.fit.alpha0), "k--", lw=0.8,
                        label="fitted line -k*(α-α0*)")  # fmt: skip
                title += f"\nk*={o.fit.k:.2f} N·m/rad, α0*={o.fit.alpha0:.2f} rad"
        if o.spring is not None and o.spring.status == "ok":
            ax.plot(o.spring.windowed("alpha"), o.spring.windowed("tau_motor"), lw=0.8,
                    label="with the spring (motor torque)")  # fmt: skip
        ax.set_title(title, fontsize=7)
    _finish(fig, axes, xlabel="knee angle α (rad)", ylabel="knee motor torque (N·m)", path=path)


def torque_cycle(outcomes: list[ScenarioOutcome], path: str) -> None:
    """Knee motor torque over the last whole cycle of the window, without and with
    the spring."""
    fig, axes = _grid(len(outcomes))
    for ax, o in zip(axes.flat, outcomes, strict=False):
        for run, name in ((o.baseline, "no spring"), (o.spring, "spring"), (o.refined, "refined")):
            if run is None or run.status != "ok":
                continue
            n = round(run.scenario.T * run.scenario.control_rate)
            s, e = run.window
            t = run.log["t"][e - n : e] - run.log["t"][e - n]
            ax.plot(t, run.log["tau_motor"][e - n : e], lw=0.9, label=name)
        ax.set_title(_title(o), fontsize=7)
    _finish(fig, axes, xlabel="time in the last cycle (s)", ylabel="knee motor torque (N·m)",
            path=path)  # fmt: skip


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


FIGURES = (
    ("fig_torque_angle.png", "torque_angle"),
    ("fig_torque_cycle.png", "torque_cycle"),
    ("fig_energy.png", "energy_bars"),
)


def draw_all(outcomes: list[ScenarioOutcome], out_dir: Path, *, parallel: bool) -> list[Path]:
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
            lambda draw=draw, path=path: atomic_write_with(path, lambda tmp: draw(outcomes, tmp))
        )
    pid = 0
    if parallel and hasattr(os, "fork"):
        pid = os.fork()
        if pid == 0:
            _child(jobs[0])
        jobs = jobs[1:]
    for job in jobs:
        job()
    if pid and os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]) != 0:
        raise RuntimeError(f"drawing {FIGURES[0][0]} failed")
    return paths


def _child(job) -> None:
    """Run ``job`` in a forked child and leave with its status, never unwinding into the
    parent's code (SIGINT included)."""
    code = 1
    try:
        job()
        code = 0
    except KeyboardInterrupt:
        code = 130
    except BaseException as e:  # noqa: BLE001 - reported, the parent sees the status
        print(f"error: drawing failed: {e}", file=sys.stderr)
    finally:
        os._exit(code)


class PlotWorker:
    """A forked process that imports matplotlib while the simulations run, then draws.

    ``start()`` forks before the simulations (and their threads) start; ``submit()``
    hands over the finished outcomes through a pipe (pickled); ``wait()`` returns the
    figure paths once drawn, or raises RuntimeError. ``close()`` without ``submit()``
    lets the worker exit without drawing. Where fork is missing, everything is drawn in
    ``wait()`` in this process.
    """

    def __init__(self) -> None:
        self._pid = 0
        self._wfd: int | None = None
        self._pending: tuple | None = None

    @classmethod
    def start(cls) -> PlotWorker:
        w = cls()
        if not hasattr(os, "fork"):
            return w
        r, wfd = os.pipe()
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            os.close(wfd)
            _child(lambda: _serve(r))
        os.close(r)
        w._pid, w._wfd = pid, wfd
        return w

    def submit(self, outcomes: list[ScenarioOutcome], out_dir: Path) -> None:
        self._pending = (outcomes, Path(out_dir))
        if self._wfd is None:
            return
        payload = pickle.dumps(self._pending, protocol=pickle.HIGHEST_PROTOCOL)
        with os.fdopen(self._wfd, "wb") as f:
            f.write(payload)
        self._wfd = None

    def wait(self) -> list[Path]:
        if self._pending is None:
            raise RuntimeError("PlotWorker.wait() before submit()")
        outcomes, out_dir = self._pending
        if not self._pid:
            return draw_all(outcomes, out_dir, parallel=False)
        _, status = os.waitpid(self._pid, 0)
        self._pid = 0
        if os.waitstatus_to_exitcode(status) != 0:
            raise RuntimeError("drawing the sweep figures failed")
        return [out_dir / name for name, _ in FIGURES]

    def close(self) -> None:
        """Stop a worker that was never given work (e.g. the sweep was interrupted)."""
        if self._wfd is not None:
            os.close(self._wfd)
            self._wfd = None
        if self._pid:
            os.waitpid(self._pid, 0)
            self._pid = 0


def _serve(rfd: int) -> None:
    preload()
    with os.fdopen(rfd, "rb") as f:
        payload = f.read()
    if not payload:  # closed without work
        return
    outcomes, out_dir = pickle.loads(payload)
    draw_all(outcomes, out_dir, parallel=True)
