"""What the MLflow UI shows of one `dvc repro` of the tiny profile, read through MlflowClient as the UI reads it:
the experiment's kind, each stage run's datasets and logged models, the parent run of the execution, the
registered version; and a repro log free of framework advertisements and deprecation warnings."""

from __future__ import annotations

import json
import re
import statistics
from pathlib import Path

import pytest
import yaml

from aerofdi.channels import SENSORS

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def repro(tiny_pipeline) -> tuple[Path, str]:
    """A scratch clone with the tiny profile after one `dvc repro`, and that command's whole output (read only)."""
    return tiny_pipeline


@pytest.fixture(scope="module")
def store(repro):
    """(client, experiment, the execution's parent run, its stage runs by `aerofdi.stage`)."""
    import mlflow

    client = mlflow.MlflowClient(f"sqlite:///{repro[0] / 'mlflow.db'}")
    experiment = client.get_experiment_by_name("aerofdi")
    runs = client.search_runs([experiment.experiment_id])
    (parent,) = [r for r in runs if r.data.tags["aerofdi.kind"] == "execution"]
    stages = {r.data.tags["aerofdi.stage"]: r for r in runs if r.data.tags["aerofdi.kind"] == "stage"}
    return client, experiment, parent, stages


def lock_md5(repo: Path, stage: str, section: str = "deps") -> dict[str, str]:
    """path -> md5 of a stage's deps (or outs) in dvc.lock."""
    entries = yaml.safe_load((repo / "dvc.lock").read_text())["stages"][stage][section]
    return {e["path"]: e["md5"] for e in entries}


def dvc_stage(mlflow_stage: str) -> str:
    """The dvc.yaml name of a stage run's stage: `cnn_N1` is `classify@N1`."""
    return re.sub("^cnn_", "classify@", mlflow_stage)


def datasets(run) -> dict[str, str]:
    """name -> digest of the run's datasets, each checked to have its name as local source."""
    for d in run.inputs.dataset_inputs:
        assert (d.dataset.source_type, json.loads(d.dataset.source)) == ("local", {"uri": d.dataset.name})
    return {d.dataset.name: d.dataset.digest for d in run.inputs.dataset_inputs}


def test_the_experiment_is_of_the_kind_the_ui_opens_on_training_runs(store):
    assert store[1].tags["mlflow.experimentKind"] == "custom_model_development"


def test_every_stage_run_lists_the_data_it_read_with_the_md5_that_dvc_lock_has(repro, store):
    _, _, parent, stages = store
    assert set(stages) == {"physics", "train_predictor", "calibrate", "register"} | {
        f"cnn_{s}" for s in SENSORS
    }
    for name, run in stages.items():
        lock = lock_md5(repro[0], dvc_stage(name))
        data = {path for path in lock if not path.startswith("src/")} - {"data/raw"}  # raw: a YAML model only
        assert datasets(run) == {path: lock[path] for path in data}, name
    assert datasets(parent) == {p: d for run in stages.values() for p, d in datasets(run).items()}


def test_the_predictor_and_every_cnn_are_logged_models_of_their_runs_with_their_metrics(repro, store):
    client, experiment, _, stages = store
    models = {m.name: m for m in client.search_logged_models([experiment.experiment_id])}
    trained = {"predictor": ("train_predictor", "models/predictor")}
    trained |= {f"cnn_{s}": (f"cnn_{s}", f"models/cnn/{s}") for s in SENSORS}
    for name, (stage, folder) in trained.items():
        model, run = models[name], stages[stage]
        assert model.source_run_id == run.info.run_id and model.status.name == "READY"
        assert [o.model_id for o in run.outputs.model_outputs] == [model.model_id]  # the Models column
        assert model.tags["aerofdi.md5"] == lock_md5(repro[0], dvc_stage(stage), "outs")[folder]
        linked = {m.key: m.value for m in model.metrics}
        headline = "pgnn/test/rmse_true_norm" if name == "predictor" else f"{name}/test/balanced_accuracy"
        assert linked[headline] == run.data.metrics[headline]
        assert model.params == run.data.params
    assert models["predictor"].model_type == "pgnn_lstm"
    assert models["diagnoser"].source_run_id == stages["register"].info.run_id


def test_the_parent_run_spans_its_stages_and_carries_their_headline_metrics_and_params(store):
    client, _, parent, stages = store
    info = client.get_run(parent.info.run_id).info
    assert info.status == "FINISHED"
    assert info.start_time <= min(r.info.start_time for r in stages.values())
    assert info.end_time >= max(r.info.end_time for r in stages.values())
    metrics, predictor = parent.data.metrics, stages["train_predictor"].data.metrics
    for split in ("val", "test"):
        assert metrics[f"pgnn/{split}/rmse_true_norm"] == predictor[f"pgnn/{split}/rmse_true_norm"]
        scores = [stages[f"cnn_{s}"].data.metrics[f"cnn_{s}/{split}/balanced_accuracy"] for s in SENSORS]
        assert metrics[f"cnn/{split}/balanced_accuracy_mean"] == pytest.approx(statistics.mean(scores))
    every = {k: v for run in stages.values() for k, v in run.data.params.items()}
    assert parent.data.params == every


def test_the_registered_version_says_what_trained_it_and_how_well(repro, store):
    client, _, parent, stages = store
    version = client.get_model_version("aerofdi-diagnoser", "1")
    tags = version.tags
    assert tags["md5.data/residuals"] == lock_md5(repro[0], "classify@N1")["data/residuals"]
    assert tags["md5.data/processed"] == lock_md5(repro[0], "train_predictor")["data/processed"]
    assert tags["md5.models/predictor"] == lock_md5(repro[0], "register")["models/predictor"]
    assert tags["git.commit"] == "none"  # the scratch clone has no commit
    for name in ("pgnn/val/rmse_true_norm", "cnn/val/balanced_accuracy_mean"):
        assert float(tags[name]) == pytest.approx(parent.data.metrics[name], rel=1e-5)
        assert name in version.description
    assert "data/residuals" in version.description
    assert version.run_id == stages["register"].info.run_id


def test_the_repro_log_has_no_framework_advertisement_progress_bar_or_deprecation_warning(repro):
    _, log = repro
    assert "Running stage 'classify@N1'" in log  # the log of a repro that trained
    assert "litlogger" not in log and "Tip:" not in log
    assert "Downloading artifacts" not in log
    noise = [line for line in log.splitlines() if re.search(r"Deprecat|FutureWarning|is deprecated", line)]
    assert noise == []
