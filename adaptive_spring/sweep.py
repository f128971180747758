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

Scenarios are processed in chunks; inside a chunk each phase runs as one
``experiment.run_batch`` over all cores.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from adaptive_spring.config import SweepConfig
from adaptive_spring.errors import AspringError
from adaptive_spring.experiment import Job, RunResult, run_batch
from adaptive_spring.fit import SpringFit, fit_spring
from adaptive_spring.model import Stand

TABLE_COLUMNS = (
    "label", "m", "T", "A", "h0", "E0", "Ea", "k", "alpha0", "ratio", "P0", "Pa", "ratio_pred",
    "n_cycles", "status", "E_pred", "k_refined", "alpha0_refined", "Ea_refined",
    "Pa_refined", "ratio_refined", "ratio_pred_refined", "dk_refined_rel", "dalpha0_refined",
    "window_start", "window_end", "window_s", "warmup_s", "reason",
)  # fmt: skip

CHUNK = 6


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


def run_sweep(
    cfg: SweepConfig,
    *,
    progress: Callable[[str], None] | None = None,
    nthread: int | None = None,
) -> list[ScenarioOutcome]:
    """Run every scenario of a sweep. Failed scenarios get status "failed" and a reason;
    the sweep goes on."""
    say = progress or (lambda _msg: None)
    nthread = (os.cpu_count() or 1) if nthread is None else nthread
    n = len(cfg.scenarios)
    stands = [Stand() for _ in range(min(CHUNK, n))]
    outcomes: list[ScenarioOutcome] = []
    t0 = time.perf_counter()
    for c0 in range(0, n, CHUNK):
        idx = list(range(c0, min(n, c0 + CHUNK)))
        scen = [cfg.scenarios[i] for i in idx]
        tag = f"[{idx[0] + 1}-{idx[-1] + 1}/{n}]"
        say(f"{tag} baseline runs ({len(idx)})")
        base = run_batch([Job(stands[j], s) for j, s in enumerate(scen)], nthread=nthread)
        chunk = [ScenarioOutcome(cfg.labels[i], b) for i, b in zip(idx, base, strict=True)]
        for o in chunk:
            if o.baseline.status != "ok":
                _fail(o, f"baseline: {o.baseline.reason}")
                continue
            b = o.baseline
            o.fit = _fit_or_fail(
                o,
                lambda b=b: fit_spring(
                    alpha=b.windowed("alpha"), tau=b.windowed("tau_motor"), dt=b.dt, K=b.scenario.K
                ),
            )
        say(f"{tag} spring re-runs")
        _rerun(chunk, stands, "fit", "spring", nthread)
        if cfg.refine:
            for o in chunk:
                if o.status == "ok":
                    o.refit = _fit_or_fail(o, lambda o=o: refit(o.spring))
            say(f"{tag} refined-spring re-runs")
            _rerun(chunk, stands, "refit", "refined", nthread)
        for o in chunk:
            o.row = table_row(o)
            r = o.row
            say(
                f"{tag} {o.label}: k={r['k']:.3f} alpha0={r['alpha0']:.3f} "
                f"ratio={100 * r['ratio']:.3f}% ({o.status})"
            )
        outcomes += chunk
    say(f"done: {n} scenarios in {time.perf_counter() - t0:.2f} s")
    return outcomes


def _rerun(chunk: list[ScenarioOutcome], stands: list[Stand], src: str, dst: str, nthread: int):
    live = [(j, o) for j, o in enumerate(chunk) if o.status == "ok"]
    jobs = [
        Job(stands[j], o.baseline.scenario, k=getattr(o, src).k, ref=getattr(o, src).alpha0)
        for j, o in live
    ]
    for (_, o), r in zip(live, run_batch(jobs, nthread=nthread), strict=True):
        setattr(o, dst, r)
        if r.status != "ok":
            _fail(o, f"{dst} run: {r.reason}")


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
        row.update(Ea=o.spring.E, Pa=o.spring.P, ratio=o.spring.E / b.E)
    if o.refit is not None:
        row.update(
            k_refined=o.refit.k,
            alpha0_refined=o.refit.alpha0,
            ratio_pred_refined=o.refit.E_pred / b.E,
            dk_refined_rel=(o.refit.k - o.fit.k) / o.fit.k,
            dalpha0_refined=o.refit.alpha0 - o.fit.alpha0,
        )
    if o.refined is not None and o.refined.status == "ok":
        row.update(Ea_refined=o.refined.E, Pa_refined=o.refined.P, ratio_refined=o.refined.E / b.E)
    return row
