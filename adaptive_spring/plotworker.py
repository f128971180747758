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

    ``start()`` forks before the heavy imports and the simulation threads. Each
    ``submit(outcomes, out_dir, figures=...)`` sends the named figures' data down a pipe
    (length-prefixed pickles of ``PlotCase`` lists); the worker draws each figure in a
    forked child of its own, so a figure whose data is ready early (the torque-angle
    plot needs no refined runs) is drawn while the simulations go on. ``wait()`` closes
    the pipe and returns the paths once everything is drawn, or raises RuntimeError.
    ``close()`` stops a worker (bad config, Ctrl-C). Where fork is missing, ``wait()``
    draws everything in this process.
    """

    def __init__(self) -> None:
        self._pid = 0
        self._wfd: int | None = None
        self._sent: list[tuple[list[PlotCase], Path, tuple[str, ...]]] = []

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

    def submit(
        self,
        outcomes: list[ScenarioOutcome],
        out_dir: Path,
        *,
        figures: tuple[str, ...] = FIGURE_FILES,
    ) -> None:
        """Queue ``figures`` (names from FIGURE_FILES) drawn from ``outcomes``."""
        unknown = set(figures) - set(FIGURE_FILES)
        if unknown:
            raise ValueError(f"unknown figure(s) {sorted(unknown)}")
        job = (plot_cases(outcomes), Path(out_dir), tuple(figures))
        self._sent.append(job)
        if self._wfd is not None:
            payload = pickle.dumps(job, protocol=pickle.HIGHEST_PROTOCOL)
            os.write(self._wfd, len(payload).to_bytes(8, "little"))
            view = memoryview(payload)
            while view:
                view = view[os.write(self._wfd, view) :]

    @property
    def submitted(self) -> set[str]:
        """Names of the figures submitted so far."""
        return {name for _, _, names in self._sent for name in names}

    def wait(self) -> list[Path]:
        """Wait until every submitted figure is drawn; returns their paths."""
        paths = [out / name for _, out, names in self._sent for name in names]
        if not self._pid:
            from adaptive_spring.plots import draw

            for cases, out, names in self._sent:
                for name in names:
                    draw(name, cases, out)
            return paths
        os.close(self._wfd)
        self._wfd = None
        _, status = os.waitpid(self._pid, 0)
        self._pid = 0
        if os.waitstatus_to_exitcode(status) != 0:
            raise RuntimeError("drawing the sweep figures failed")
        return paths

    def close(self) -> None:
        """Stop the worker if it is still running (bad config, interrupted sweep)."""
        if self._wfd is not None:
            os.close(self._wfd)
            self._wfd = None
        if self._pid:
            os.kill(self._pid, signal.SIGTERM)
            os.waitpid(self._pid, 0)
            self._pid = 0


def _read_exact(f, n: int) -> bytes:
    data = f.read(n)
    if len(data) != n:
        raise EOFError("plot pipe closed mid-message")
    return data


def _serve(rfd: int) -> None:
    from adaptive_spring import plots

    plots.preload()
    plots.warm_up()
    children = []
    with os.fdopen(rfd, "rb") as f:
        while first := f.read(1):  # EOF between messages: all work has been sent
            size = int.from_bytes(first + _read_exact(f, 7), "little")
            cases, out_dir, names = pickle.loads(_read_exact(f, size))
            for name in names:
                pid = os.fork()
                if pid == 0:
                    run_and_exit(lambda n=name, c=cases, o=out_dir: plots.draw(n, c, o))
                children.append(pid)
    failed = [p for p in children if os.waitstatus_to_exitcode(os.waitpid(p, 0)[1]) != 0]
    if failed:
        raise RuntimeError(f"{len(failed)} figure(s) failed")
