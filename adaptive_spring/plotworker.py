"""A process that draws the sweep's figures while the simulations run.

matplotlib costs about 0.3 s to import and warm up, as much as a third of the Table 1
sweep. ``PlotWorker.start()`` forks before the heavy imports, so the child loads
matplotlib on the second core while the parent loads MuJoCo and simulates; the
finished outcomes travel to it pickled through a pipe. This module imports nothing
heavy itself.
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from adaptive_spring.sweep import ScenarioOutcome

FIGURE_FILES = ("fig_torque_angle.png", "fig_torque_cycle.png", "fig_energy.png")


@dataclass
class PlotCase:
    """What the figures need of one scenario, as plain data (so the drawing process never
    imports MuJoCo to unpickle it).

    runs: kind ("baseline", "spring", "refined") -> column -> (n,) array over the run's
    whole-cycle window, columns ``t`` (s), ``alpha`` (rad), ``tau_motor`` (N*m).
    fit: (k, alpha0) of the closed-form spring, or None. row: the table row.
    """

    label: str
    title: str
    period_samples: int
    runs: dict
    fit: tuple[float, float] | None
    row: dict


def plot_cases(outcomes: list[ScenarioOutcome]) -> list[PlotCase]:
    cases = []
    for o in outcomes:
        s = o.baseline.scenario
        runs = {}
        for kind in ("baseline", "spring", "refined"):
            run = getattr(o, kind)
            if run is not None and run.status == "ok":
                runs[kind] = {c: run.windowed(c) for c in ("t", "alpha", "tau_motor")}
        cases.append(
            PlotCase(
                label=o.label,
                title=f"{o.label}: m={s.m:g} T={s.T:g} A={s.A:g} h0={s.h0:g}",
                period_samples=round(s.T * s.control_rate),
                runs=runs,
                fit=(o.fit.k, o.fit.alpha0) if o.fit is not None else None,
                row=dict(o.row),
            )
        )
    return cases


def run_and_exit(job) -> None:
    """Run ``job`` in a forked child and leave with its status, never unwinding into the
    parent's code (SIGINT included)."""
    code = 1
    try:
        job()
        code = 0
    except KeyboardInterrupt:
        code = 130
    except BaseException as e:  # noqa: BLE001 - reported; the parent sees the status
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
            run_and_exit(lambda: _serve(r))
        os.close(r)
        w._pid, w._wfd = pid, wfd
        return w

    def submit(self, outcomes: list[ScenarioOutcome], out_dir: Path) -> None:
        self._pending = (plot_cases(outcomes), Path(out_dir))
        if self._wfd is None:
            return
        payload = pickle.dumps(self._pending, protocol=pickle.HIGHEST_PROTOCOL)
        with os.fdopen(self._wfd, "wb") as f:
            f.write(payload)
        self._wfd = None

    def wait(self) -> list[Path]:
        if self._pending is None:
            raise RuntimeError("PlotWorker.wait() before submit()")
        cases, out_dir = self._pending
        if not self._pid:
            from adaptive_spring.plots import draw_all

            return draw_all(cases, out_dir, parallel=False)
        _, status = os.waitpid(self._pid, 0)
        self._pid = 0
        if os.waitstatus_to_exitcode(status) != 0:
            raise RuntimeError("drawing the sweep figures failed")
        return [out_dir / name for name in FIGURE_FILES]

    def close(self) -> None:
        """Stop a worker that was never given work (bad config, interrupted sweep)."""
        if self._wfd is not None:
            os.close(self._wfd)
            self._wfd = None
        if self._pid:
            os.kill(self._pid, signal.SIGTERM)
            os.waitpid(self._pid, 0)
            self._pid = 0


def _serve(rfd: int) -> None:
    from adaptive_spring import plots

    plots.preload()
    plots.warm_up()
    with os.fdopen(rfd, "rb") as f:
        payload = f.read()
    if not payload:  # closed without work
        return
    cases, out_dir = pickle.loads(payload)
    plots.draw_all(cases, out_dir, parallel=True)
