"""Run a sweep: for each scenario the baseline, the fit, the spring re-run and a row.

Per scenario, on one compiled model whose mass and spring change at run time:

1. baseline run without a spring;
2. closed-form fit (``fit.fit_spring``) of knee motor torque on knee angle over the
   baseline's whole-cycle window: ``k``, ``alpha0``, ``ratio_pred``;
3. re-run with that spring: ``Ea``, ``ratio = Ea/E0`` (both over the same whole-cycle
   window, so ``ratio`` also equals ``Pa/P0``);
4. refinement (config ``refine: true``): the closed form ignores that the motion
   changes once the spring is in (less sag under load). Refit the total torque the
   joint needed in the re-run (motor + spring) on the re-run's angles, and re-run the
   refined spring: ``k_refined``, ``alpha0_refined``, ``Ea_refined``.

Scenarios run in parallel threads, one per core, each scenario in turn on its own
compiled model (``mujoco.rollout`` releases the GIL while it steps).

Interruption: a KeyboardInterrupt (Ctrl-C, or SIGTERM turned into one by the CLI)
while the sweep waits for its threads cancels every queued scenario and stops the
running ones at their next rollout chunk (``experiment.CHUNK_STEPS``), then re-raises:
the sweep stops within a fraction of a second whatever the grid or the timestep.
"""

from __future__ import annotations

import os
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

from adaptive_spring.config import SweepConfig
from adaptive_spring.errors import AspringError
from adaptive_spring.experiment import Job, RunResult, Scenario, run_batch
from adaptive_spring.fit import SpringFit, fit_spring
from adaptive_spring.model import Stand

TABLE_COLUMNS = (
    "label", "m", "T", "A", "h0", "E0", "Ea", "k", "alpha0", "ratio", "P0", "Pa", "ratio_pred",
    "n_cycles", "status", "E_pred", "k_refined", "alpha0_refined", "Ea_refined",
    "Pa_refined", "ratio_refined", "ratio_pred_refined", "dk_refined_rel", "dalpha0_refined",
    "window_start", "window_end", "window_s", "warmup_s", "reason",
)  # fmt: skip


@dataclass
class ScenarioOutcome:
    """Everything a sweep learned about one scenario."""

    label: str
    baseline: RunResult
    fit: SpringFit | None = None
    spring: RunResult | None = None
    refit: SpringFit | None = None
    refined: RunResult | None = None
    status: str = "ok"
    reason: str = ""
    row: dict = field(default_factory=dict)


def refit(run: RunResult) -> SpringFit:
    """Fit a spring to the torque the joint needed in a spring run (motor + spring)."""
    tau = run.windowed("tau_motor") + run.windowed("tau_spring")
    return fit_spring(alpha=run.windowed("alpha"), tau=tau, dt=run.dt, K=run.scenario.K)


def _fail(o: ScenarioOutcome, reason: str) -> None:
    if o.status == "ok":
        o.status, o.reason = "failed", reason


def _fit_or_fail(o: ScenarioOutcome, fitter: Callable[[], SpringFit]) -> SpringFit | None:
    try:
        f = fitter()
    except AspringError as e:
        _fail(o, str(e))
        return None
    if not f.k > 0:
        _fail(o, f"fitted k = {f.k:.4g} <= 0: no passive spring helps")
        return None
    return f


def _ratio(a: float, b: float) -> float:
    return a / b if b != 0 else float("nan")


def spring_stage(
    stand: Stand, scenario: Scenario, label: str, *, cancel: threading.Event | None = None
) -> ScenarioOutcome:
    """Baseline, closed-form fit and spring re-run of one scenario on one compiled model.
    Failures are recorded in the outcome, never raised (only an interruption is)."""
    (base,) = run_batch([Job(stand, scenario)], cancel=cancel)
    o = ScenarioOutcome(label, base)
    if base.status != "ok":
        _fail(o, f"baseline: {base.reason}")
    else:
        o.fit = _fit_or_fail(
            o,
            lambda: fit_spring(
                alpha=base.windowed("alpha"), tau=base.windowed("tau_motor"), dt=base.dt,
                K=scenario.K,
            ),
        )  # fmt: skip
    if o.status == "ok":
        (o.spring,) = run_batch([Job(stand, scenario, k=o.fit.k, ref=o.fit.alpha0)], cancel=cancel)
        if o.spring.status != "ok":
            _fail(o, f"spring run: {o.spring.reason}")
    o.row = table_row(o)
    return o


def refine_stage(
    stand: Stand, o: ScenarioOutcome, *, cancel: threading.Event | None = None
) -> ScenarioOutcome:
    """Refit on the spring re-run and re-run the refined spring (in place)."""
    if o.status == "ok":
        o.refit = _fit_or_fail(o, lambda: refit(o.spring))
    if o.status == "ok":
        sc = o.baseline.scenario
        (o.refined,) = run_batch([Job(stand, sc, k=o.refit.k, ref=o.refit.alpha0)], cancel=cancel)
        if o.refined.status != "ok":
            _fail(o, f"refined run: {o.refined.reason}")
    o.row = table_row(o)
    return o


def run_sweep(
    cfg: SweepConfig,
    *,
    progress: Callable[[str], None] | None = None,
    nthread: int | None = None,
    on_spring_runs: Callable[[list[ScenarioOutcome]], None] | None = None,
) -> list[ScenarioOutcome]:
    """Run every scenario of a sweep, ``nthread`` scenarios at a time (default: one per
    core; MuJoCo releases the GIL while it steps).

    Two stages, each over all scenarios: baseline, fit and spring re-run; then (with
    ``cfg.refine``) the refinement. ``on_spring_runs(outcomes)`` is called between the
    two (the sweep uses it to start drawing). Failed scenarios get status "failed" and
    a reason; the sweep goes on. Results are in config order.
    """
    say = progress or (lambda _msg: None)
    nthread = max(1, (os.cpu_count() or 1) if not nthread else nthread)
    n = len(cfg.scenarios)
    workers = min(nthread, n)
    stands: queue.SimpleQueue[Stand] = queue.SimpleQueue()
    for _ in range(workers):
        stands.put(Stand())
    lock = threading.Lock()
    cancel = threading.Event()
    t0 = time.perf_counter()
    done = {"spring": 0, "refined": 0}

    def on_stand(stage: str, fn: Callable[[Stand], ScenarioOutcome]) -> ScenarioOutcome:
        stand = stands.get()
        try:
            o = fn(stand)
        finally:
            stands.put(stand)
        with lock:
            done[stage] += 1
            r = o.row
            ratio = r["ratio"] if stage == "spring" else r["ratio_refined"]
            k = r["k"] if stage == "spring" else r["k_refined"]
            a0 = r["alpha0"] if stage == "spring" else r["alpha0_refined"]
            say(
                f"[{stage} {done[stage]}/{n}] {o.label}: k={k:.3f} alpha0={a0:.3f} "
                f"ratio={100 * ratio:.3f}% ({o.status}) {time.perf_counter() - t0:.1f} s"
            )
        return o

    say(f"sweep {cfg.name}: {n} scenarios on {workers} thread(s)")
    pool = ThreadPoolExecutor(max_workers=workers)
    try:
        outcomes = list(
            pool.map(
                lambda i: on_stand(
                    "spring",
                    lambda st: spring_stage(st, cfg.scenarios[i], cfg.labels[i], cancel=cancel),
                ),
                range(n),
            )
        )
        if on_spring_runs is not None:
            on_spring_runs(outcomes)
        if cfg.refine:
            outcomes = list(
                pool.map(
                    lambda o: on_stand("refined", lambda st: refine_stage(st, o, cancel=cancel)),
                    outcomes,
                )
            )
    except BaseException:
        # Without this, the pool's exit would run every queued scenario first.
        cancel.set()
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown()
    say(f"done: {n} scenarios in {time.perf_counter() - t0:.2f} s")
    return outcomes


def table_row(o: ScenarioOutcome) -> dict:
    """One row of table.csv (see TABLE_COLUMNS); missing values are NaN."""
    nan = float("nan")
    b = o.baseline
    s = b.scenario
    row = dict.fromkeys(TABLE_COLUMNS, nan)
    row.update(
        label=o.label, m=s.m, T=s.T, A=s.A, h0=s.h0, E0=b.E, P0=b.P, n_cycles=b.n_cycles,
        status=o.status, reason=o.reason, window_start=b.window[0], window_end=b.window[1],
        window_s=(b.window[1] - b.window[0]) * b.dt, warmup_s=s.warmup,
    )  # fmt: skip
    if o.fit is not None:
        row.update(k=o.fit.k, alpha0=o.fit.alpha0, ratio_pred=o.fit.ratio_pred, E_pred=o.fit.E_pred)
    if o.spring is not None and o.spring.status == "ok":
        row.update(Ea=o.spring.E, Pa=o.spring.P, ratio=_ratio(o.spring.E, b.E))
    if o.refit is not None:
        row.update(
            k_refined=o.refit.k,
            alpha0_refined=o.refit.alpha0,
            ratio_pred_refined=_ratio(o.refit.E_pred, b.E),
            dk_refined_rel=(o.refit.k - o.fit.k) / o.fit.k,
            dalpha0_refined=o.refit.alpha0 - o.fit.alpha0,
        )
    if o.refined is not None and o.refined.status == "ok":
        row.update(
            Ea_refined=o.refined.E, Pa_refined=o.refined.P, ratio_refined=_ratio(o.refined.E, b.E)
        )
    return row
