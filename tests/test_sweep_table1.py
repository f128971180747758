"""The Table 1 sweep: the issue's acceptance figures and the paper's trends."""

from __future__ import annotations

import pytest


def test_all_ratios_below_5_percent_and_k_positive(table1):
    assert len(table1) == 6
    for o in table1.values():
        r = o.row
        assert r["status"] == "ok", o.reason
        assert 0 < r["ratio"] < 0.05, o.label
        assert r["k"] > 0, o.label


def test_measured_ratio_agrees_with_prediction_within_25_percent(table1):
    for o in table1.values():
        r = o.row
        assert abs(r["ratio"] - r["ratio_pred"]) / r["ratio_pred"] < 0.25, o.label


def test_paper_trends(table1):
    k = {lab: o.row["k"] for lab, o in table1.items()}
    assert k["freq_high"] > k["baseline"] > k["freq_low"]
    assert k["mass"] > k["baseline"]
    assert table1["amp"].row["ratio"] > table1["baseline"].row["ratio"]


def test_energy_is_over_whole_cycles(table1):
    for o in table1.values():
        s = o.baseline.scenario
        n = o.row["window_end"] - o.row["window_start"]
        assert n == round(o.row["n_cycles"] * s.T * s.control_rate)
        assert o.row["n_cycles"] == int(s.duration // s.T + 1e-9)
        # mean power does not depend on the window length
        assert o.row["P0"] == pytest.approx(o.row["E0"] / (n / s.control_rate))


def test_refinement_is_reported_and_no_worse(table1):
    for o in table1.values():
        r = o.row
        assert r["k_refined"] > 0
        assert abs(r["dk_refined_rel"]) < 0.1
        # the refined spring is fitted to the spring re-run, so it can only help a little
        assert r["Ea_refined"] <= 1.02 * r["Ea"]
        # its own prediction holds
        assert r["ratio_refined"] == pytest.approx(r["ratio_pred_refined"], rel=0.05)


def test_warmup_is_recorded_and_at_least_one_period(table1):
    for o in table1.values():
        s = o.baseline.scenario
        assert o.row["warmup_s"] >= max(s.T, 5.0) - 1e-9
        assert o.baseline.summary()["conventions"]["warmup_s"] == o.row["warmup_s"]
