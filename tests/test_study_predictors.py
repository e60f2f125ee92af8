"""Issue 15's target table (both studies'): each target judged on every seed, not on the mean."""

from __future__ import annotations

import json

import pytest

from aerofdi.studies import layout
from aerofdi.studies.params import PredictorStudy
from aerofdi.studies.predictors import contract_json, grid_outcomes, summarise
from aerofdi.studies.targets import FAULTS, HEADLINE, HEALTHY, MONO_CHECK, target_table

PHYSICS = {HEADLINE: 0.10, HEALTHY: 0.08, FAULTS: 0.12}


def run(size: str, variant: str, seed: int, overall: float, healthy: float, faults: float, mono: float = 0.0):
    metrics = {HEADLINE: overall, HEALTHY: healthy, FAULTS: faults, MONO_CHECK: mono}
    return {"size": size, "variant": variant, "seed": seed, "metrics": metrics}


def verdicts(table: str) -> dict[tuple[str, str], str]:
    rows = [line.strip("|").split(" | ") for line in table.splitlines()[2:]]
    return {(size.strip(), target): verdict.strip() for size, target, _, verdict in rows}


def test_one_bad_seed_fails_a_target_that_the_mean_would_pass():
    runs = [
        run("5300", "pgnn_lstm", 0, 0.06, 0.04, 0.09),
        run("5300", "pgnn_lstm", 1, 0.11, 0.05, 0.14, mono=0.2),  # over physics, and 1.17 x during faults
        run("5300", "lstm_data", 0, 0.30, 0.10, 0.5),
        run("5300", "lstm_hybrid", 0, 0.105, 0.06, 0.13),  # better than the method's worst seed
    ]
    got = verdicts(target_table(runs, PHYSICS))
    assert got[("5300", "not worse than physics over all test samples, every seed")] == "**not met**"
    assert got[("5300", "during faults ≤ 1.1 × physics, every seed")] == "**not met**"
    assert got[("5300", "healthy ≤ 0.7 × physics")] == "met"  # worst seed 0.05 / 0.08 = 0.625
    assert got[("5300", "healthy ≤ 0.6 × lstm_data (the paper: 0.59)")] == "met"  # 0.045 / 0.10
    assert got[("5300", "below lstm_hybrid, beyond the seed spread")] == "**not met**"
    assert got[("5300", "below lstm_data, beyond the seed spread")] == "met"
    assert got[("5300", "monotonicity violations < 0.1 % on the independent probe")] == "**not met**"


def test_the_paper_size_targets_are_not_applied_to_other_sizes():
    runs = [run("full", "pgnn_lstm", 0, 0.05, 0.045, 0.06), run("full", "lstm_data", 0, 0.3, 0.06, 0.5)]
    got = verdicts(target_table(runs, PHYSICS))
    assert got[("full", "healthy ≤ 0.5 × physics")] == "**not met**"  # 0.045 / 0.08 = 0.56
    assert not any("lstm_data (the paper" in target for _, target in got)
    assert got[("full", "during faults ≤ 1.1 × physics, every seed")] == "met"


def test_the_json_has_issue_15s_shape_the_paper_size_as_paper_and_the_means_by_their_contract_names():
    runs = [
        run(size, "pgnn_lstm", seed, 0.05 + seed / 100, 0.04, 0.06)
        for size in ("5300", "20000")
        for seed in (0, 1)
    ]
    for r in runs:
        r["metrics"] |= {"test/mono_violation_pct": 0.0, "test/rmse_true_norm_N1": 0.03, "val/rmse_norm": 0.1}
    report = contract_json(summarise(runs, {HEADLINE: 0.10, HEALTHY: 0.08, FAULTS: 0.12}))
    assert set(report) == {"paper", "20000"} and set(report["paper"]) == {"pgnn_lstm", "physics"}
    method = report["paper"]["pgnn_lstm"]
    assert {
        "test_rmse_true_mean",
        "test_rmse_true_healthy",
        "test_rmse_true_faults",
        "test_mono_violation_pct",
    } <= set(method)
    mean = method["test_rmse_true_mean"]
    assert mean["mean"] == pytest.approx(0.055) and mean["std"] > 0 and mean["n"] == 2
    assert method["test_rmse_true_healthy"]["mean"] == pytest.approx(0.04)
    assert {"test_rmse_true_norm_N1", "val_rmse_mean", "test_mono_violation_pct_check"} <= set(method)
    assert report["20000"]["physics"]["test_rmse_true_faults"] == {"mean": 0.12, "std": 0.0, "n": 1}


def test_a_grid_stopped_part_way_reports_the_trainings_it_has_and_names_the_rest(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    grid = PredictorStudy(variants=["pgnn_lstm", "lstm_data"], seeds=[0, 1], sizes=[5300, "full"])
    done = run("5300", "pgnn_lstm", 1, 0.06, 0.04, 0.09)
    folder = layout.predictor_run("pgnn_lstm", 1, "5300")
    folder.mkdir(parents=True)
    (folder / layout.RUN_METRICS).write_text(json.dumps(done))
    layout.predictor_run("lstm_data", 0, "full").mkdir(parents=True)  # a folder without its outcome
    runs, missing = grid_outcomes(grid)
    assert runs == [done]
    assert len(missing) == 7 and "predictors@pgnn_lstm-1-5300" not in missing
    assert "predictors@lstm_data-0-full" in missing
