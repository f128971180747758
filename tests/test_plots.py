"""The plot worker: figures drawn in forked processes, early and late, atomically."""

from __future__ import annotations

import time

import pytest

from adaptive_spring.plotworker import FIGURE_FILES, PlotWorker, plot_cases

PNG = b"\x89PNG\r\n\x1a\n"


def test_worker_draws_early_and_late_figures(table1, tmp_path):
    outcomes = list(table1.values())
    w = PlotWorker.start()
    try:
        w.submit(outcomes, tmp_path, figures=(FIGURE_FILES[0],))
        w.submit(outcomes, tmp_path, figures=FIGURE_FILES[1:])
        paths = w.wait()
    finally:
        w.close()
    assert [p.name for p in paths] == list(FIGURE_FILES)
    for p in paths:
        assert p.read_bytes()[:8] == PNG
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp files


def test_worker_closed_without_work_exits_quickly():
    w = PlotWorker.start()
    t = time.monotonic()
    w.close()
    assert time.monotonic() - t < 5


def test_failed_drawing_is_reported(table1, tmp_path):
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("a file where the output folder should be")
    w = PlotWorker.start()
    try:
        w.submit(list(table1.values()), blocker, figures=FIGURE_FILES[:1])
        with pytest.raises(RuntimeError, match="failed"):
            w.wait()
    finally:
        w.close()


def test_unknown_figure_is_rejected(table1, tmp_path):
    w = PlotWorker.start()
    try:
        with pytest.raises(ValueError):
            w.submit(list(table1.values()), tmp_path, figures=("fig_nope.png",))
    finally:
        w.close()


def test_plot_cases_hold_whole_cycle_windows(table1):
    cases = plot_cases(list(table1.values()))
    base = table1["baseline"]
    c = cases[0]
    assert c.label == "baseline"
    assert len(c.runs["baseline"]["alpha"]) == base.row["window_end"] - base.row["window_start"]
    assert c.fit == (base.fit.k, base.fit.alpha0)
    assert c.period_samples == 188
