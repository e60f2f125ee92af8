"""End to end: `dvc repro` of the tiny profile in a scratch clone, on the virtual rig and on a rig folder."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from aerofdi.benchmark.scoring import fault_events
from aerofdi.channels import SENSORS
from aerofdi.config import SPLITS
from engines import another_engine, another_engine_model
from shell import copy_repo, sh, words

ROOT = Path(__file__).resolve().parents[1]


def set_params(repo: Path, **sections) -> None:
    path = repo / "params.yaml"
    params = yaml.safe_load(path.read_text())
    for dotted, value in sections.items():
        section, key = dotted.split("__")
        params[section][key] = value
    path.write_text(yaml.safe_dump(params, sort_keys=False))


def tree_md5(folder: Path) -> str:
    digest = hashlib.md5()
    for path in sorted(folder.rglob("*")):
        if path.is_file():
            digest.update(path.relative_to(folder).as_posix().encode() + path.read_bytes())
    return digest.hexdigest()


@pytest.fixture(scope="module")
def repo(tiny_pipeline, tmp_path_factory) -> Path:
    """A scratch clone of the working tree with the tiny profile, after one `dvc repro` (the module's own copy)."""
    return copy_repo(tiny_pipeline[0], tmp_path_factory.mktemp("repo") / "clone")


def test_repro_writes_splits_scaler_and_physics_metrics(repo):
    manifest = json.loads((repo / "data/interim/manifest.json").read_text())
    by_split = {s: {m["recording"] for m in manifest if m["split"] == s} for s in SPLITS}
    for split in SPLITS:
        frame = pd.read_parquet(repo / f"data/interim/{split}.parquet")
        assert set(frame["recording"].unique()) == by_split[split]
        assert len(frame) > 0
    assert all(r.startswith("holdout/") for r in by_split["holdout"])
    scaler = json.loads((repo / "models/scaler.json").read_text())
    assert set(scaler["mean"]) >= {"LM", "N1", "PH"}
    train = pd.read_parquet(repo / "data/processed/train.parquet")
    healthy = np.logical_and.reduce([train[c] == "normal" for c in train if c.startswith("fault_")])
    assert abs(train.loc[healthy, "N1"].mean()) < 1e-6
    metrics = json.loads((repo / "reports/metrics/physics.json").read_text())
    assert set(metrics) == set(SPLITS)
    assert metrics["test"]["N1"]["rmse"] > 0
    assert (repo / "models/linear_model.yaml").read_text().startswith("format: aerofdi-linear-model/1")
    events = json.loads((repo / "reports/metrics/residuals.json").read_text())  # the tiny rig: one of each
    assert {
        e["recorded"] for split in ("train", "val") for s in events[split].values() for e in s.values()
    } == {1}
    assert not any(e["injected"] for s in events["train"].values() for e in s.values())  # top_up 1: none


def test_no_recording_is_in_two_splits(repo):
    seen: dict[str, str] = {}
    for split in SPLITS:
        for rec in pd.read_parquet(repo / f"data/interim/{split}.parquet")["recording"].unique():
            assert rec not in seen, f"{rec} in {seen.get(rec)} and {split}"
            seen[rec] = split


def test_second_repro_does_nothing_and_opens_no_run(repo):
    import mlflow

    client = mlflow.MlflowClient(f"sqlite:///{repo / 'mlflow.db'}")
    experiment = client.get_experiment_by_name("aerofdi").experiment_id
    lock, runs = (repo / "dvc.lock").read_text(), len(client.search_runs([experiment]))
    out = sh(repo, sys.executable, "-m", "dvc", "repro").stdout
    assert "Running stage" not in out
    assert (repo / "dvc.lock").read_text() == lock
    assert len(client.search_runs([experiment])) == runs


def stale_stages(repo: Path) -> set[str]:
    return set(json.loads(sh(repo, sys.executable, "-m", "dvc", "status", "dvc.yaml", "--json").stdout))


CLASSIFY = {f"classify@{s}" for s in ("N1", "N2", "P31", "P6", "T25", "PH")}


def test_a_changed_param_makes_stale_only_the_stages_that_read_it(repo):
    points = yaml.safe_load((repo / "params.yaml").read_text())["physics"]["operating_pla"]
    set_params(repo, physics__operating_pla=[50.0])
    assert stale_stages(repo) == {"physics"}  # DVC re-runs what follows once physics' outputs change
    set_params(repo, physics__operating_pla=points, classifier__seed=8)
    assert stale_stages(repo) == CLASSIFY
    set_params(repo, classifier__seed=7)
    assert stale_stages(repo) == set()


def test_predictor_residuals_and_one_cnn_per_sensor(repo):
    assert (repo / "models/predictor/predictor.pt").exists()
    predictor = json.loads((repo / "reports/metrics/predictor.json").read_text())
    assert predictor["pgnn/test/rmse_norm"] > 0
    residuals = pd.read_parquet(repo / "data/residuals/test.parquet")
    interim = pd.read_parquet(repo / "data/interim/test.parquet")
    assert len(residuals) == len(interim) and residuals.filter(like="residual_").notna().all().all()
    for sensor in ("N1", "N2", "P31", "P6", "T25", "PH"):
        assert (repo / f"models/cnn/{sensor}/cnn.pt").exists()
        metrics = json.loads((repo / f"reports/metrics/cnn_{sensor}.json").read_text())
        assert 0 <= metrics[f"cnn_{sensor}/test/balanced_accuracy"] <= 1


def test_the_monitor_is_calibrated_on_the_validation_recordings(repo):
    from aerofdi.config import load_params
    from aerofdi.diagnoser.monitor import Monitor

    monitor = Monitor.model_validate_json((repo / "models/monitor.json").read_text())
    rules = load_params(repo / "params.yaml").diagnoser.monitor
    metrics = json.loads((repo / "reports/metrics/calibrate.json").read_text())
    interim = pd.read_parquet(repo / "data/interim/val.parquet")
    for sensor, calibration in monitor.sensors.items():
        assert calibration.threshold in rules.thresholds
        assert calibration.frozen_samples >= rules.min_frozen_samples
        hours = (interim[f"fault_{sensor}"] == "normal").sum() / 40 / 3600
        assert 0 < calibration.healthy_hours <= hours
        assert metrics[f"calibrate/{sensor}/threshold"] == calibration.threshold
        for kind, floor in calibration.departure_floors.items():
            assert metrics[f"calibrate/{sensor}/departure_floors/{kind}"] == floor
    assert metrics["calibrate/val/events"] == sum(
        len(fault_events(r, s)) for _, r in interim.groupby("recording") for s in monitor.sensors
    )
    assert 0 <= metrics["calibrate/val/detection"] <= 1


def test_every_stage_is_one_mlflow_run_under_the_execution(repo):
    import mlflow

    client = mlflow.MlflowClient(f"sqlite:///{repo / 'mlflow.db'}")
    experiment = client.get_experiment_by_name("aerofdi")
    runs = client.search_runs([experiment.experiment_id])
    parents = [r for r in runs if r.data.tags.get("aerofdi.kind") == "execution"]
    stages = [r for r in runs if r.data.tags.get("aerofdi.kind") == "stage"]
    assert len(parents) == 1
    assert {r.data.tags["aerofdi.stage"] for r in stages} == {
        "physics",
        "train_predictor",
        "calibrate",
        "register",
    } | {f"cnn_{s}" for s in ("N1", "N2", "P31", "P6", "T25", "PH")}
    assert all(r.data.tags["mlflow.parentRunId"] == parents[0].info.run_id for r in stages)
    physics = next(r for r in stages if r.data.tags["aerofdi.stage"] == "physics")
    assert "physics/test/rmse_N1" in physics.data.metrics
    assert physics.data.params["physics.model"] == "virtual"


@pytest.fixture()
def tracking_server(tmp_path):
    """A slim `mlflow server` on 127.0.0.1 with its own SQLite store, stopped by its PID."""
    import signal
    import socket
    import time
    import urllib.request

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    env = dict(os.environ, MLFLOW_SERVER_ENABLE_JOB_EXECUTION="false")
    server = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mlflow",
            "server",
            "--workers",
            "1",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--backend-store-uri",
            f"sqlite:///{tmp_path / 'server.db'}",
            "--artifacts-destination",
            str(tmp_path / "artifacts"),
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    uri = f"http://127.0.0.1:{port}"
    try:
        for _ in range(120):
            try:
                urllib.request.urlopen(f"{uri}/health", timeout=1)
                break
            except OSError:
                time.sleep(0.5)
        else:
            raise AssertionError("mlflow server did not start within 60 s")
        yield uri
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)


@pytest.mark.slow
def test_two_executions_against_a_tracking_server_compare_side_by_side(repo, tracking_server, monkeypatch):
    import mlflow

    monkeypatch.setenv("MLFLOW_TRACKING_URI", tracking_server)
    for seed in (8, 9):  # two experiments that differ in one param: only the classifiers re-run
        set_params(repo, classifier__seed=seed)
        out = sh(repo, sys.executable, "-m", "dvc", "repro").stdout
        assert "Running stage 'classify@N1'" in out and "Running stage 'train_predictor'" not in out
    client = mlflow.MlflowClient(tracking_server)
    experiment = client.get_experiment_by_name("aerofdi").experiment_id
    runs = client.search_runs([experiment])
    executions = {r.info.run_id: r for r in runs if r.data.tags["aerofdi.kind"] == "execution"}
    assert len(executions) == 2
    n1 = {r.data.tags["mlflow.parentRunId"]: r for r in runs if r.data.tags.get("aerofdi.stage") == "cnn_N1"}
    assert set(n1) == set(executions)
    first, second = n1.values()
    assert {first.data.params["classifier.seed"], second.data.params["classifier.seed"]} == {"8", "9"}
    assert set(first.data.metrics) == set(second.data.metrics)
    assert "cnn_N1/test/balanced_accuracy" in first.data.metrics
    differs = [k for k in first.data.metrics if first.data.metrics[k] != second.data.metrics[k]]
    assert differs, "two seeds gave identical metrics"
    assert first.data.tags["input_md5.data/residuals"] == second.data.tags["input_md5.data/residuals"]

    shown = json.loads(sh(repo, sys.executable, "-m", "dvc", "metrics", "show", "--json").stdout)
    assert "cnn_N1/test/balanced_accuracy" in json.dumps(shown)
    plots = sh(repo, sys.executable, "-m", "dvc", "plots", "show", "--json").stdout
    assert "cnn_N1_confusion.csv" in plots and "cnn_N1_training.csv" in plots
    set_params(repo, classifier__seed=7)


# --- the studies: studies/dvc.yaml on the pipeline's data (tiny grids from profiles/tiny.yaml) -----------

STUDIES = "studies/dvc.yaml"
# One process per core (studies/README.md): each matrix group at once, then `dvc repro` for what is left.
TWO_CORES = (
    "for group in 'predictors|physics_model|diagnosis_windows' 'physics_train|diagnosis_[a-z_]+'; do "
    f'dvc stage list --name-only {STUDIES} | grep -E ":($group)@" '
    "| xargs -P 2 -n 1 dvc --wait-for-lock repro -s; done"
)


def study_stages(repo: Path) -> set[str]:
    """The stale stages of studies/dvc.yaml, by their names there."""
    stale = json.loads(sh(repo, sys.executable, "-m", "dvc", "status", STUDIES, "--json").stdout)
    return {name.removeprefix(f"{STUDIES}:") for name in stale}


def ran(out: str) -> set[str]:
    """The stages a `dvc repro` output says it ran (not those it skipped or restored from the run-cache)."""
    return set(re.findall(rf"Running stage '{re.escape(STUDIES)}:([^']+)'", out))


def study_runs(repo: Path) -> list:
    import mlflow

    client = mlflow.MlflowClient(f"sqlite:///{repo / 'mlflow.db'}")
    experiment = client.get_experiment_by_name("aerofdi").experiment_id
    return client.search_runs([experiment], filter_string="tags.`aerofdi.study` != ''", max_results=1000)


@pytest.fixture(scope="module")
def studied(repo: Path) -> Path:
    """The tiny repo after its studies: the stage groups two at a time on two cores, then `dvc repro`."""
    sh(repo, "bash", "-c", TWO_CORES)
    sh(repo, sys.executable, "-m", "dvc", "repro", STUDIES)
    return repo


@pytest.mark.slow
def test_predictor_study_reports_every_variant_and_size_under_issue_15s_names(studied):
    from aerofdi.studies.predictors import contract_name

    report = json.loads((studied / "reports/predictor_comparison.json").read_text())
    assert set(report) == {"800", "full"} and set(report["800"]) == {"pgnn_lstm", "physics"}
    trained, full = report["800"]["pgnn_lstm"], report["full"]["pgnn_lstm"]
    assert set(trained["test_rmse_true_mean"]) == {"mean", "std", "n"}
    assert trained["test_rmse_true_mean"]["n"] == 2  # over the two seeds
    assert trained["train_healthy_samples"]["mean"] == 800 < full["train_healthy_samples"]["mean"]
    assert report["full"]["physics"]["test_rmse_true_mean"]["std"] == 0.0
    stage = json.loads((studied / "reports/metrics/predictor.json").read_text())
    predictor_keys = {k for k in stage if k.startswith("pgnn/")}  # beside them, the physics reference's
    assert {contract_name(k.removeprefix("pgnn/")) for k in predictor_keys} <= set(trained)  # every one
    assert (studied / "reports/figures/predictor_study/test_recording.png").stat().st_size > 0
    assert "| 800 | pgnn_lstm |" in (studied / "reports/predictor_comparison.md").read_text()


@pytest.mark.slow
def test_physics_study_linearises_at_the_centres_of_equal_slices_of_the_throttle_range(studied, params):
    from aerofdi.studies.physics_model import slice_centres

    assert slice_centres(params.rig.pla, 3) == params.physics.operating_pla  # 3 points: the pipeline's
    physics = json.loads((studied / "reports/physics_comparison.json").read_text())
    assert set(physics) == set(params.studies.physics.models) == {"1pt", "3pt", "5pt", "poorer"}
    assert physics["3pt"]["points"] == params.physics.operating_pla
    assert physics["poorer"]["points"] == physics["1pt"]["points"] and physics["poorer"]["gain"] < 1
    one, poorer = (physics[k]["physics"]["test/rmse_true_norm"] for k in ("1pt", "poorer"))
    assert poorer > one > 0  # the same point made to err is a poorer model
    assert physics["poorer"]["pgnn_lstm"]["test/rmse_true_norm"]["n"] == 1


@pytest.mark.slow
def test_diagnosis_study_scores_every_row_with_the_same_keys_and_logs_a_child_run_each(studied):
    report = json.loads((studied / "reports/diagnosis_comparison.json").read_text())
    assert list(report) == ["pgnn_cnn", "lstm_data_svm", "physics_rf", "kf_bank"]
    assert all(set(row) == set(report["pgnn_cnn"]) for row in report.values())
    holdout = report["kf_bank"]["balanced_accuracy"]["holdout"]
    assert set(holdout) == {"N1", "N2", "mean"} and 0 <= holdout["mean"] <= 1
    assert (studied / "reports/figures/diagnosis_study/physics/N1_tsne.png").stat().st_size > 0
    rows = {r.data.tags["aerofdi.row"]: r for r in study_runs(studied) if "aerofdi.row" in r.data.tags}
    assert set(rows) == set(report)
    assert rows["pgnn_cnn"].data.metrics["cnn_N1/test/balanced_accuracy"] == pytest.approx(
        report["pgnn_cnn"]["balanced_accuracy"]["test"]["N1"]
    )


@pytest.mark.slow
def test_diagnoser_study_reports_events_false_alarms_and_reconstruction(studied):
    report = json.loads((studied / "reports/diagnoser_evaluation.json").read_text())
    assert report["split"] == "holdout" and report["recordings"] > 0
    assert set(report["per_type"]) >= {"bias", "drift", "short_circuit", "all"}
    assert report["per_type"]["all"]["events"] > 0
    assert set(report["false_alarms"]) == {"healthy", "spillover"}
    assert report["false_alarms"]["healthy"]["all"]["hours"] > 0
    assert report["reconstruction"] and all(  # a faulty reading is off the truth; the rebuilt one is a number
        r["rmse_raw"] > 0 and np.isfinite(r["rmse_reconstructed"]) for r in report["reconstruction"].values()
    )


@pytest.mark.slow
def test_every_training_is_a_child_of_one_study_run_though_stages_ran_two_at_a_time(studied):
    runs = study_runs(studied)
    studies = [r for r in runs if r.data.tags["aerofdi.kind"] == "study"]
    assert sorted(r.data.tags["aerofdi.study"] for r in studies) == ["diagnosis", "physics", "predictors"]
    parents = {
        r.data.tags["aerofdi.study"]: r for r in studies
    }  # one each, though two stages started at once
    trainings = [
        r for r in runs if r.data.tags["aerofdi.study"] == "predictors" and "aerofdi.seed" in r.data.tags
    ]
    assert sorted(r.info.run_name for r in trainings) == [
        f"pgnn_lstm-{s}-{n}" for s in (0, 1) for n in (800, "full")
    ]
    assert {r.data.tags["mlflow.parentRunId"] for r in trainings} == {parents["predictors"].info.run_id}
    assert trainings[0].data.params["predictor.variant"] == "pgnn_lstm"
    assert "pgnn/test/rmse_true_norm" in trainings[0].data.metrics  # as the train_predictor stage logs it


@pytest.mark.slow
def test_a_second_study_repro_does_nothing_and_opens_no_run(studied):
    lock, runs = (studied / "studies/dvc.lock").read_text(), len(study_runs(studied))
    out = sh(studied, sys.executable, "-m", "dvc", "repro", STUDIES).stdout
    assert "Running stage" not in out
    assert (studied / "studies/dvc.lock").read_text() == lock and len(study_runs(studied)) == runs


@pytest.mark.slow
def test_editing_a_module_reruns_exactly_the_study_stages_that_import_it(studied):
    svm = studied / "src/aerofdi/classifier/svm.py"
    source = svm.read_text()
    svm.write_text(source + "\n# an edit\n")
    svm_stages = {"diagnosis_svm@lstm_data-N1", "diagnosis_svm@lstm_data-N2"}
    assert study_stages(studied) == svm_stages
    out = sh(studied, sys.executable, "-m", "dvc", "repro", STUDIES).stdout
    assert ran(out) == svm_stages | {"diagnosis_report"}  # new fit times, so a new report
    svm.write_text(source)  # back: the run-cache has the stages' outcomes of this code
    assert ran(sh(studied, sys.executable, "-m", "dvc", "repro", STUDIES).stdout) == {"diagnosis_report"}
    assert study_stages(studied) == set()


@pytest.mark.slow
def test_a_param_makes_stale_only_the_study_stages_that_read_it(studied):
    params = yaml.safe_load((studied / "params.yaml").read_text())
    svm, steps = params["studies"]["svm"], params["classifier"]["max_steps"]
    set_params(studied, studies__svm=svm | {"C": 3.0})
    assert study_stages(studied) == {"diagnosis_svm@lstm_data-N1", "diagnosis_svm@lstm_data-N2"}
    set_params(studied, studies__svm=svm, classifier__max_steps=steps + 1)
    assert study_stages(studied) == {"diagnosis_cnn@pgnn-N1", "diagnosis_cnn@pgnn-N2", "diagnosis_report"}
    set_params(
        studied, classifier__max_steps=steps, retrain__isolation_tolerance=0.5, rig__seed=1
    )  # no study reads them
    assert study_stages(studied) == set()
    tolerance = params["retrain"]["isolation_tolerance"]
    set_params(studied, retrain__isolation_tolerance=tolerance, rig__seed=params["rig"]["seed"])


@pytest.mark.slow
def test_another_machine_gathers_a_study_from_the_shared_run_cache_without_training(studied, tmp_path):
    """A SLURM array's last job: the trainings ran elsewhere and pushed their run-cache; none runs again."""
    remote = str(tmp_path / "remote")
    sh(studied, sys.executable, "-m", "dvc", "remote", "add", "--local", "shared", remote)
    try:
        sh(studied, sys.executable, "-m", "dvc", "push", "--run-cache", "-r", "shared")
    finally:
        sh(studied, sys.executable, "-m", "dvc", "remote", "remove", "--local", "shared")
    fresh = ("data/interim", "data/processed", "data/physics", "data/residuals", "studies/predictors")
    made = {
        studied / p for p in (*fresh, ".dvc/cache", ".dvc/tmp", "studies/dvc.lock", "mlflow.db", "mlruns")
    }
    machine = tmp_path / "machine"  # a fresh checkout of the same commit: no data, no outcomes, no lock
    shutil.copytree(
        studied, machine, ignore=lambda folder, names: [n for n in names if Path(folder, n) in made]
    )
    sh(machine, sys.executable, "-m", "dvc", "remote", "add", "--local", "-d", "shared", remote)
    out = sh(machine, sys.executable, "-m", "dvc", "repro", "--pull", f"{STUDIES}:predictors_report").stdout
    assert ran(out) == {"predictors_report"}  # its outputs stay in git, so the run-cache does not hold it
    restored = set(re.findall(rf"Stage '{re.escape(STUDIES)}:([^']+)' is cached", out))
    assert restored == {f"predictors@pgnn_lstm-{s}-{n}" for s in (0, 1) for n in (800, "full")}  # pulled
    report = "reports/predictor_comparison.json"
    assert (machine / report).read_text() == (studied / report).read_text()


@pytest.mark.slow
def test_bench_measures_training_and_diagnosis_on_the_pipeline_models(repo):
    sh(repo, "aerofdi", "bench", "--no-pipeline", "--hours", "0.02,0.04", "--steps", "6")
    report = json.loads((repo / "reports/bench.json").read_text())
    assert report["predictor_training"]["plain_s_per_step"] > 0
    lengths = report["diagnosis"]["lengths"]
    assert [row["samples"] for row in lengths.values()] == [2880, 5760]
    assert set(lengths["0.04h"]["steps_s"]) >= {"physics", "predictor", "cnns"}
    assert report["diagnosis"]["flops_per_sample_predictor"] > 0
    assert report["diagnosis"]["every_core"]["1h"]["samples"] == 144_000  # the goal's hour, on every core
    streaming = report["diagnosis"]["streaming_1s_chunk"]
    assert set(streaming) == {"0.02h", "0.04h"} and all(row["median_ms"] > 0 for row in streaming.values())
    assert all(row["predicted_rows"] <= 2 * 40 for row in streaming.values())  # a 1-s chunk's rows


@pytest.mark.slow
def test_a_tiny_benchmark_scores_the_champion_and_its_references_on_a_blind_campaign_and_tags_its_version(
    repo,
):
    import mlflow

    refused = sh(repo, "aerofdi", "benchmark", "--seed", "20231", check=False)
    assert refused.returncode != 0 and "rig.seed" in refused.stderr  # a pipeline seed is never a campaign's
    args = ["--seed", "777", "--healthy-hours", "0.1", "--events", "1", "--unknown-events", "1"]
    refused = sh(repo, "aerofdi", "benchmark", *args, "--rows", "physics_svm", check=False)
    assert refused.returncode != 0 and "physics_svm: a row is one of physics_rf, pgnn_rf" in words(
        refused.stderr
    )
    itself = "models:/aerofdi-diagnoser/1"  # a row may be a model: here the champion itself
    sh(repo, "aerofdi", "benchmark", *args, "--resamples", "50", "--rows", f"physics_rf,pgnn_rf,{itself}")
    report = json.loads((repo / "reports/benchmark.json").read_text())
    assert sorted(report["rows"]) == [itself, "pgnn_rf", "physics_rf"] and report["campaign"]["seed"] == 777
    same = report["rows"].pop(itself)["model_minus_row"]
    assert (
        same["isolation_accuracy"] == same["false_alarms_per_sensor_hour"] == {"value": 0.0, "ci95": [0, 0]}
    )
    for row in report["rows"].values():
        assert set(row["headline"]) == set(report["headline"]) and set(row["per_sensor"]) == set(SENSORS)
        isolation = row["model_minus_row"]["isolation_accuracy"]  # paired over the same resamples
        assert isolation["value"] == pytest.approx(
            report["headline"]["isolation_accuracy"]["value"] - row["headline"]["isolation_accuracy"]["value"]
        )
    # pgnn_rf reads the model's residuals, physics_rf those against the linear model alone
    spread = {name: row["healthy_residual_spread"] for name, row in report["rows"].items()}
    assert spread["pgnn_rf"] == pytest.approx(report["healthy_residual_spread"], rel=1e-6)
    assert spread["physics_rf"] != pytest.approx(report["healthy_residual_spread"], rel=1e-3)
    assert "| physics_rf |" in (repo / "reports/benchmark.md").read_text()
    assert report["seed"] == 777 and report["model"]["version"] == 1
    assert report["events"] >= 6 * 7 + 6 * 2 and set(report["per_type"]) >= {"stuck", "noise_burst"}
    assert report["healthy_sensor_hours"] > 6 * 0.1
    assert report["provenance"]["campaign_md5"].endswith(".dir")
    for key in ("detection_rate", "isolation_accuracy", "kappa", "false_alarms_per_sensor_hour"):
        assert key in report["headline"]
    assert "## Per sensor" in (repo / "reports/benchmark.md").read_text()
    client = mlflow.MlflowClient(f"sqlite:///{repo / 'mlflow.db'}")
    tags = client.get_model_version("aerofdi-diagnoser", "1").tags
    runs = client.search_runs(
        [client.get_experiment_by_name("aerofdi").experiment_id], "tags.`aerofdi.kind` = 'benchmark'"
    )
    assert len(runs) == 1 and tags["benchmark/run_id"] == runs[0].info.run_id
    assert float(tags["benchmark/false_alarms_per_sensor_hour"]) == pytest.approx(
        report["headline"]["false_alarms_per_sensor_hour"]["value"], rel=1e-3
    )
    assert not [t for t in tags if "_rf/" in t]  # the version's tags are its own scores
    logged = runs[0].data.metrics
    assert logged["benchmark/pgnn_rf/kappa"] == pytest.approx(
        report["rows"]["pgnn_rf"]["headline"]["kappa"]["value"]
    )
    assert logged["benchmark/models_aerofdi-diagnoser_1/model_minus_row/kappa"] == 0.0
    assert logged["benchmark/pgnn_rf/model_minus_row/isolation_accuracy"] == pytest.approx(
        report["rows"]["pgnn_rf"]["model_minus_row"]["isolation_accuracy"]["value"]
    )
    before = (repo / "data/benchmark/seed-777/truth.csv").stat().st_mtime_ns
    sh(repo, "aerofdi", "benchmark", *args, "--resamples", "50", "--no-track")
    assert (repo / "data/benchmark/seed-777/truth.csv").stat().st_mtime_ns == before  # the campaign is reused


@pytest.mark.slow
def test_another_engines_rig_folder_and_linear_model_run_the_pipeline_after_describe(repo):
    """Issue 18's target: another engine's files and model, `aerofdi describe DIR --params params.yaml`,
    then the two settings `ingest.source` and `physics.model`."""
    from aerofdi.physics.model_file import save_linear_model
    from aerofdi.physics.virtual import virtual_linear_model

    bench = repo / "data/raw/bench_b"
    # Healthy runs without labels, as real rigs mostly record: the residual stage injects faults.
    sh(
        repo,
        "aerofdi",
        "simulate",
        "--out",
        str(bench),
        "--recordings",
        "10",
        "--duration",
        "60",
        "--faults",
        "0",
        "--format",
        "csv",
        "--seed",
        "11",
    )
    for path in bench.glob("*.csv"):
        another_engine(pd.read_csv(path)).to_csv(path, index=False)
    model = another_engine_model(virtual_linear_model([48.0, 57.0]))
    save_linear_model(model, repo / "data/raw/bench_b_model.yaml")
    refused = sh(repo, "aerofdi", "validate", str(bench), check=False)
    assert refused.returncode == 1 and "set by contract.plausible.PH" in refused.stdout  # the virtual rig's
    sh(repo, "aerofdi", "describe", str(bench), "--params", "params.yaml")
    sh(repo, "aerofdi", "validate", str(bench))
    set_params(repo, ingest__source="data/raw/bench_b", physics__model="data/raw/bench_b_model.yaml")
    out = sh(repo, sys.executable, "-m", "dvc", "repro").stdout
    assert "Running stage 'physics'" in out
    manifest = json.loads((repo / "data/interim/manifest.json").read_text())
    assert {m["recording"] for m in manifest} == {f"rig-011-{i:04d}" for i in range(10)}
    assert "fault events injected" in out
    assert (repo / "data/residuals/injected_faults.json").exists()
    events = json.loads((repo / "reports/metrics/residuals.json").read_text())["train"]
    assert not any(e["recorded"] for s in events.values() for e in s.values())  # no labels: all injected
    assert sum(e["injected"] for s in events.values() for e in s.values()) > 0
    model = yaml.safe_load((repo / "models/linear_model.yaml").read_text())
    assert model["schedule"] == "LM" and len(model["points"]) == 2
    predictor = json.loads((repo / "reports/metrics/predictor.json").read_text())
    scored = next(s for s in ("test", "val") if s in {m["split"] for m in manifest})
    assert predictor[f"physics/{scored}/rmse_true_norm_PH"] < 1.0  # the engine's own model: PH 350 kPa up
    diagnosed = sh(repo, "aerofdi", "diagnose", str(bench / "rig-011-0002.csv"), "--model", "models")
    assert "rig-011-0002.csv" in diagnosed.stdout
    before = tree_md5(repo / "data/interim")

    # A bad file fails ingestion with the file, column and row, and the cache gives the data back.
    bad = pd.read_csv(bench / "rig-011-0003.csv")
    bad.loc[57, "P6"] = np.nan
    bad.to_csv(bench / "rig-011-0003.csv", index=False)
    broken = bench / "rig-011-0005.csv"
    broken.write_text(broken.read_text().replace("T25", "T2X", 1))
    result = sh(repo, sys.executable, "-m", "dvc", "repro", check=False)
    assert result.returncode != 0
    assert "rig-011-0003.csv: column P6, row 57: NaN or inf" in result.stderr
    assert "rig-011-0005.csv: column T25" in result.stderr
    assert "2 of 10 files failed" in result.stderr
    assert "dvc checkout" in result.stderr
    assert not list((repo / "data").glob(".interim*"))  # nothing half-written
    sh(repo, sys.executable, "-m", "dvc", "checkout", "data/interim")
    assert tree_md5(repo / "data/interim") == before


def test_a_campaign_generated_and_diagnosed_by_two_processes_is_the_one_a_single_process_makes(
    repo, tmp_path
):
    from aerofdi.benchmark.campaign import CampaignParams, write_campaign
    from aerofdi.benchmark.run import diagnose_campaign
    from aerofdi.config import load_params
    from aerofdi.diagnoser.files import load_diagnoser, settings_from_params

    params = load_params(repo / "params.yaml")
    campaign = CampaignParams(seed=778, events_per_combo=1, unknown_events=0, healthy_hours=0.05)
    folders = {workers: tmp_path / f"workers-{workers}" for workers in (1, 2)}
    truth = {w: write_campaign(params, campaign, folder, workers=w) for w, folder in folders.items()}
    assert tree_md5(folders[2]) == tree_md5(folders[1]) and len(truth[1]) >= 6 * 7
    settings = settings_from_params(
        params.residuals, params.diagnoser, params.predictor.predict, params.contract
    )
    diagnoser = load_diagnoser(repo / "models", settings)
    alone, shared = (diagnose_campaign(diagnoser, folders[1], truth[1], workers=w) for w in (1, 2))
    assert len(alone.intervals) > 0
    key = ["recording", "sensor", "kind", "start", "end"]
    pd.testing.assert_frame_equal(
        alone.intervals[key], shared.intervals[key]
    )  # each in the recordings' order
    assert shared.intervals["confidence"].to_numpy() == pytest.approx(alone.intervals["confidence"], abs=1e-6)
    assert shared.residual_spread == pytest.approx(alone.residual_spread, rel=1e-6)
    assert shared.reconstruction.keys() == alone.reconstruction.keys()
    for sensor, rmse in alone.reconstruction.items():
        assert shared.reconstruction[sensor] == pytest.approx(rmse, rel=1e-6)
