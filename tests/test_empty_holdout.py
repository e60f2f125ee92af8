"""A rig folder without holdout/ (an empty holdout split): every study finishes and reports the split as absent,
the benchmark injects its campaign into the rig's later healthy recordings, and a retrain, whose gate decides
on the holdout, refuses at once with what to do."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from aerofdi.channels import SENSORS
from aerofdi.classifier.features import FEATURES, window_features
from aerofdi.classifier.forest import fit_rf
from aerofdi.classifier.svm import fit_svm
from aerofdi.studies.diagnoser import markdown, summarise
from aerofdi.studies.diagnosis.evaluate import Method, evaluate
from aerofdi.studies.diagnosis.report import (
    NO_WINDOWS,
    comparison_markdown,
    flat_metrics,
    row_report,
    summary_table,
)
from aerofdi.studies.diagnosis.windows import cut_windows, reference_windows
from shell import sh, words
from test_pipeline import set_params, tree_md5
from test_study_diagnosis import SMALL, frames, small_params  # noqa: F401 (fixtures)

ROOT = Path(__file__).resolve().parents[1]


def test_the_features_of_no_window_are_an_empty_table():
    assert window_features(np.empty((0, 1, 200)), spread=0.1, noise=0.1).shape == (0, len(FEATURES))


def test_a_split_without_windows_is_absent_from_the_outcome_the_report_and_its_tables(
    frames,  # noqa: F811
    small_params,  # noqa: F811
):
    frames = frames | {"holdout": frames["holdout"].iloc[:0]}
    windows = {s: reference_windows(frames, s, small_params.residuals) for s in SMALL}
    for s in SMALL:  # the other residual sources' windows, cut where the reference's are
        assert len(cut_windows(frames["holdout"], s, windows[s]["holdout"]).y) == 0
    predict = lambda model, w, _: model.predict(w.X).astype(np.int64)  # noqa: E731
    methods = {  # the forest in the CNN's row too: its tables are the report's fullest, the forest quick
        "pgnn_cnn": Method(
            lambda w: fit_rf(w["train"].X, w["train"].y, small_params.studies.rf, 3.0), predict
        ),
        "pgnn_svm": Method(lambda w: fit_svm(w["train"].X, w["train"].y, small_params.studies.svm), predict),
    }
    outcomes = {row: {s: evaluate(m, windows[s]) for s in SMALL} for row, m in methods.items()}
    assert all(
        set(o["splits"]) == {"val", "test"} for by_sensor in outcomes.values() for o in by_sensor.values()
    )
    report = {row: row_report(by_sensor, SMALL) for row, by_sensor in outcomes.items()}
    for row in report.values():
        assert all(
            set(row[m]) == {"val", "test"} for m in ("balanced_accuracy", "recall", "false_alarm_rate")
        )
        assert row["balanced_accuracy"]["test"]["mean"] > 0.5
    assert not [k for k in flat_metrics("pgnn_cnn", report["pgnn_cnn"]) if "/holdout/" in k]
    md = comparison_markdown(report, outcomes, SMALL, "Written at commit abc.")
    assert "### holdout\n\n" + NO_WINDOWS in md and "### balanced accuracy, holdout\n\n" + NO_WINDOWS in md
    assert "| pgnn_svm | N1 |" in md and "no windows" in md  # the confusions: test's, and none of holdout
    assert summary_table(report).splitlines()[1].split()[2] == "–"  # holdout BA of the first row


def test_the_diagnoser_on_an_empty_split_reports_no_rows():
    summary = {"split": "holdout", "recordings": 0} | summarise({}, pd.DataFrame(), [], grace_s=2.0)
    assert summary == {
        "split": "holdout",
        "recordings": 0,
        "per_type": {},
        "false_alarms": {},
        "confidence": {},
        "reconstruction": {},
    }
    assert "The holdout split has no recordings: nothing to score." in markdown(summary)


# End to end: the tiny scenario's labelled recordings as a rig folder, its holdout/ left out


@pytest.fixture(scope="module")
def rig_repo(tmp_path_factory):
    """A tiny-profile clone after `dvc repro` on data/raw/rig, the virtual rig's files without holdout/."""
    from aerofdi.bench import scratch_clone

    clone = scratch_clone(ROOT, tmp_path_factory.mktemp("clone"))
    with pytest.MonkeyPatch.context() as env:
        env.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{clone / 'mlflow.db'}")
        sh(clone, "aerofdi", "profile", "profiles/tiny.yaml")
        sh(clone, sys.executable, "-m", "aerofdi.stages.simulate")  # balanced over sensors and fault types
        virtual, rig = clone / "data/raw/virtual", clone / "data/raw/rig"
        rig.mkdir()
        for path in virtual.glob("*.parquet"):
            shutil.move(path, rig / path.name)
        shutil.rmtree(virtual)
        # One row of each kind (a CNN, an SVM, a forest, the filter bank) on one sensor; no LSTM to train.
        grid = {
            "sensors": ["N1"],
            "sources": ["pgnn", "physics"],
            "cnn": ["pgnn"],
            "svm": ["physics"],
            "rf": ["physics"],
        }
        set_params(clone, ingest__source="data/raw/rig", studies__diagnosis=grid)
        sh(clone, sys.executable, "-m", "dvc", "repro")
        yield clone


@pytest.mark.slow
def test_the_diagnosis_and_diagnoser_studies_finish_and_report_the_empty_holdout_as_absent(rig_repo):
    ingest = json.loads((rig_repo / "reports/metrics/ingest.json").read_text())
    assert "holdout" not in ingest and ingest["test"]["recordings"] > 0
    sh(rig_repo, "aerofdi", "study", "diagnosis")
    report = json.loads((rig_repo / "reports/diagnosis_comparison.json").read_text())
    assert list(report) == ["pgnn_cnn", "physics_svm", "physics_rf", "kf_bank"]
    for row in report.values():
        assert set(row["balanced_accuracy"]) == {"val", "test"}
        assert 0 <= row["balanced_accuracy"]["test"]["mean"] <= 1
    assert NO_WINDOWS in (rig_repo / "reports/diagnosis_comparison.md").read_text()

    sh(rig_repo, "aerofdi", "study", "diagnoser")
    diagnoser = json.loads((rig_repo / "reports/diagnoser_evaluation.json").read_text())
    assert diagnoser.pop("provenance").startswith("Written at commit ")
    assert diagnoser == {
        "split": "holdout",
        "recordings": 0,
        "grace_s": 2.0,
        "per_type": {},
        "false_alarms": {},
        "confidence": {},
        "reconstruction": {},
    }


@pytest.mark.slow
def test_the_retrain_gate_refuses_an_empty_holdout_and_says_what_to_do(rig_repo, monkeypatch):
    import mlflow

    from aerofdi import paths
    from aerofdi.config import load_params
    from aerofdi.retrain import RetrainError
    from aerofdi.retrain.run import Summary, _gate

    monkeypatch.chdir(rig_repo)
    params = load_params(paths.PARAMS)
    try:
        with pytest.raises(
            RetrainError, match=r"no holdout recordings to gate on: put a frozen set in data/raw/rig/holdout/"
        ):
            _gate(Summary(Path("incoming")), params, Path("data/raw/rig"), print)
    finally:
        mlflow.set_tracking_uri(None)  # `connect` set it: left, it would outrank the next test's store


@pytest.mark.slow
def test_a_retrain_and_its_dry_run_refuse_at_once_taking_nothing_in(rig_repo):
    simulate = ["--recordings", "2", "--duration", "60", "--faults", "0", "--seed", "41"]
    sh(rig_repo, "aerofdi", "simulate", "--out", "incoming", *simulate)
    before = tree_md5(rig_repo / "data/raw/rig")
    for dry_run in (["--dry-run"], []):
        refused = sh(rig_repo, "aerofdi", "retrain", "--incoming", "incoming", *dry_run, check=False)
        assert refused.returncode == 1, refused.stdout
        said = words(refused.stderr)
        assert "no holdout recordings to gate on: put a frozen set in data/raw/rig/holdout/" in said
        assert "pipeline" not in refused.stdout  # refused before the intake and `dvc repro`
    assert tree_md5(rig_repo / "data/raw/rig") == before and not (rig_repo / "data/raw/rig.dvc").exists()


@pytest.mark.slow
def test_the_diagnosis_timing_runs_over_the_test_split_of_a_rig_without_a_holdout(rig_repo, monkeypatch):
    from aerofdi.bench.diagnosis import diagnosis_speed

    monkeypatch.chdir(rig_repo)
    timed = diagnosis_speed(rig_repo, hours=(0.01,))["lengths"]["0.01h"]
    assert timed["samples"] == round(0.01 * 3600 * 40) and timed["real_time_factor"] > 0


@pytest.mark.slow
def test_the_benchmark_of_a_rig_folder_injects_its_events_into_the_rigs_later_healthy_recordings(rig_repo):
    import pandas as pd

    from aerofdi.benchmark.campaign import KINDS

    args = ["benchmark", "--seed", "777", "--events", "1", "--unknown-events", "1", "--model", "models"]
    args += ["--resamples", "50", "--no-track", "--out-dir", "reports/rig_benchmark"]
    refused = sh(rig_repo, "aerofdi", *args, check=False)  # the virtual rig's campaign: another engine
    assert refused.returncode != 0
    assert "--recordings: ingest.source is data/raw/rig" in words(refused.stderr)
    # ... unless the folder holds the virtual rig's own recordings, as this one does
    sh(rig_repo, "aerofdi", *args, "--virtual", "--healthy-hours", "0.02")
    assert (
        json.loads((rig_repo / "reports/rig_benchmark/benchmark.json").read_text())["campaign"]["source"]
        is None
    )
    later = rig_repo / "later_week"  # outside data/raw: the pipeline never reads it
    simulate = ["--recordings", "3", "--duration", "60", "--faults", "0", "--seed", "31"]
    sh(rig_repo, "aerofdi", "simulate", "--out", str(later), *simulate)
    seen = sorted((rig_repo / "data/raw/rig").glob("*.parquet"))[0]
    shutil.copyfile(seen, later / seen.name)
    refused = sh(rig_repo, "aerofdi", *args, "--recordings", "later_week", check=False)
    assert refused.returncode != 0
    assert f"the same file as data/raw/rig/{seen.name}, which the pipeline reads" in words(refused.stderr)
    (later / seen.name).unlink()

    sh(rig_repo, "aerofdi", *args, "--recordings", "later_week")
    campaign = rig_repo / "data/benchmark/later_week-seed-777"
    truth, recordings = (pd.read_csv(campaign / f) for f in ("truth.csv", "recordings.csv"))
    assert set(truth.kind) == set(KINDS) and not truth.spill_over.any()
    assert sorted(recordings.source[recordings.healthy]) == [f"rig-031-{i:04d}" for i in range(3)]
    report = json.loads((rig_repo / "reports/rig_benchmark/benchmark.json").read_text())
    assert report["events"] == len(truth)
    sensor_hours = recordings.duration_s * len(SENSORS) / 3600
    assert sensor_hours[recordings.healthy].sum() <= report["healthy_sensor_hours"] < sensor_hours.sum()
    assert 0 <= report["headline"]["detection_rate"]["value"] <= 1
