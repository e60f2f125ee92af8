"""MLflow tracking: the store's address, the params that ran, and a dead server failing fast with its URI;
what the UI reads, through MlflowClient: the experiment's kind, each stage's datasets and logged model, and
the parent run that spans an execution's stages."""

from __future__ import annotations

import json
import socket
from pathlib import Path

import pytest

from aerofdi.classifier.params import ClassifierParams
from aerofdi.predictor.params import PredictorParams, trained_sections
from aerofdi.stages import log_metrics, tracked
from aerofdi.tracking import (
    EXPERIMENT_KIND,
    TrackingError,
    connect,
    flatten,
    input_md5,
    lineage,
    log_headline,
    log_model_folder,
    repo_root,
    tracking_uri,
)


def test_experiments_run_in_dvc_temp_copies_log_to_the_repository_store(tmp_path, monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    copy = tmp_path / "repo/.dvc/tmp/exps/run/abc123"
    assert repo_root(copy) == tmp_path / "repo"
    assert tracking_uri(repo_root(copy)) == f"sqlite:///{tmp_path / 'repo' / 'mlflow.db'}"


def test_params_are_logged_under_their_params_yaml_keys():
    flat = flatten({"predictor": {"loss": {"w_phy": 0.1}, "variant": "pgnn_lstm"}})
    assert flat == {"predictor.loss.w_phy": 0.1, "predictor.variant": "pgnn_lstm"}


def test_a_stage_run_logs_the_typed_sections_that_ran_not_the_text_of_params_yaml(
    mlflow_store, tmp_path, monkeypatch
):
    from mlflow import MlflowClient

    monkeypatch.chdir(tmp_path)  # no params.yaml here: nothing but the sections can be logged
    Path("input.csv").write_text("a\n1\n")
    sections = trained_sections(PredictorParams(variant="lstm_data")) | {"classifier": ClassifierParams()}
    with tracked("train_predictor", sections, [Path("input.csv")], "test") as run:
        pass
    logged = MlflowClient(mlflow_store).get_run(run.info.run_id).data
    assert logged.params["predictor.variant"] == "lstm_data"
    assert logged.params["predictor.setup.w_phy"] == "0.0"  # what trained, though the section says 1.0
    assert (
        logged.params["predictor.setup.mono"] == "False" and logged.params["predictor.setup.priors"] == "[]"
    )
    assert logged.params["predictor.trainer.progress_bar"] == "False"  # a default params.yaml does not spell
    assert logged.params["predictor.train_samples"] == ""  # None
    assert logged.params["classifier.cnn.filters"] == "[6, 16]"
    assert logged.tags["aerofdi.stage"] == "train_predictor" and "input_md5.input.csv" in logged.tags


def test_unreachable_server_fails_within_seconds_naming_the_uri(monkeypatch):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    uri = f"http://127.0.0.1:{port}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    with pytest.raises(TrackingError, match=uri):
        connect("aerofdi")


def test_the_experiment_opens_on_training_runs_in_a_new_store_and_in_an_old_one(mlflow_store):
    from mlflow import MlflowClient

    client = MlflowClient(mlflow_store)
    old = client.create_experiment("made-before-the-kind")  # a store an earlier aerofdi made
    connect("made-before-the-kind")
    _, new = connect("new")
    for experiment_id in (old, new):
        tags = client.get_experiment(experiment_id).tags
        assert tags[EXPERIMENT_KIND[0]] == "custom_model_development"


def write_files(folder: Path, **files: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (folder / name).write_text(text)
    return folder


def test_each_input_is_a_dataset_of_the_run_named_by_its_path_with_its_md5_as_digest(
    mlflow_store, tmp_path, monkeypatch
):
    from mlflow import MlflowClient

    monkeypatch.chdir(tmp_path)
    folder, file = write_files(Path("data/interim"), **{"train.csv": "a\n1\n"}), Path("scaler.json")
    file.write_text("{}")
    datasets = []
    for text in ("a\n1\n", "a\n2\n"):  # the same stage on other data
        (folder / "train.csv").write_text(text)
        with tracked("physics", {}, [folder, file], "test") as run:
            pass
        inputs = MlflowClient(mlflow_store).get_run(run.info.run_id).inputs.dataset_inputs
        datasets.append({d.dataset.name: d.dataset for d in inputs})
    first, second = datasets
    assert set(first) == {"data/interim", "scaler.json"}
    assert json.loads(first["data/interim"].source) == {"uri": "data/interim"}
    assert first["data/interim"].source_type == "local"
    assert first["data/interim"].digest.endswith(".dir")  # DVC's folder md5, as dvc.lock spells it
    assert second["data/interim"].digest == input_md5(folder)["data/interim"]
    assert first["data/interim"].digest != second["data/interim"].digest
    assert first["scaler.json"].digest == second["scaler.json"].digest


def run_info(client, run_id: str):
    return client.get_run(run_id).info


def test_the_parent_run_spans_its_stages_with_their_params_and_headline_metrics(
    mlflow_store, tmp_path, monkeypatch
):
    from mlflow import MlflowClient

    monkeypatch.chdir(tmp_path)  # one execution: the same (no) commit and params.yaml for every stage
    client = MlflowClient(mlflow_store)
    stages = []
    with tracked("train_predictor", trained_sections(PredictorParams()), [], "test") as run:
        log_headline({"pgnn/val/rmse_true_norm": 0.5, "pgnn/val/rmse_N1": 30.0, "pgnn/steps": 20})
        stages.append(run.info.run_id)
    with pytest.raises(ValueError), tracked("cnn_N1", {"classifier": ClassifierParams()}, [], "test"):
        raise ValueError("a stage that fails")
    parent = client.get_run(stages[0]).data.tags["mlflow.parentRunId"]
    assert run_info(client, parent).status == "FAILED"  # the last stage to end says how it went
    for sensor, score in (("N1", 0.6), ("N2", 0.8)):
        with tracked(f"cnn_{sensor}", {"classifier": ClassifierParams()}, [], "test") as run:
            log_headline({f"cnn_{sensor}/val/balanced_accuracy": score, f"cnn_{sensor}/val/loss": 1.0})
            stages.append(run.info.run_id)
    info, data = run_info(client, parent), client.get_run(parent).data
    assert info.status == "FINISHED"
    assert info.start_time <= min(run_info(client, r).start_time for r in stages)
    assert info.end_time >= max(run_info(client, r).end_time for r in stages)
    assert data.metrics == {
        "pgnn/val/rmse_true_norm": 0.5,
        "cnn_N1/val/balanced_accuracy": 0.6,
        "cnn_N2/val/balanced_accuracy": 0.8,
        "cnn/val/balanced_accuracy_mean": pytest.approx(0.7),
    }
    assert data.params["predictor.variant"] == "pgnn_lstm" and data.params["classifier.seed"] == "7"
    assert data.tags["mlflow.source.name"] == "dvc.yaml"


def test_a_trained_folder_is_a_logged_model_of_its_run_and_what_a_later_stage_read_traces_back_to_it(
    mlflow_store, tmp_path, monkeypatch
):
    from mlflow import MlflowClient

    monkeypatch.chdir(tmp_path)
    client = MlflowClient(mlflow_store)
    write_files(Path("data/residuals"), **{"train.parquet": "windows"})
    with tracked("cnn_N1", {}, [Path("data/residuals")], "test") as run:
        folder = write_files(Path("models/cnn/N1"), **{"cnn.pt": "weights", "cnn.json": "{}"})
        model_id = log_model_folder(folder, "cnn_N1", "cnn")
        log_metrics({"cnn_N1/val/balanced_accuracy": 0.75}, model_id=model_id)
    (model,) = client.search_logged_models([run.info.experiment_id])
    assert model.model_id == model_id and model.source_run_id == run.info.run_id
    assert model.status.name == "READY" and model.model_type == "cnn"
    assert model.tags["aerofdi.md5"] == input_md5(folder)["models/cnn/N1"]
    assert {m.key: m.value for m in model.metrics} == {"cnn_N1/val/balanced_accuracy": 0.75}
    assert {f.path for f in client.list_logged_model_artifacts(model_id)} == {"cnn.pt", "cnn.json"}
    outputs = client.get_run(run.info.run_id).outputs.model_outputs
    assert [o.model_id for o in outputs] == [model_id]  # the runs table's Models column
    with tracked("cnn_N1", {}, [Path("data/residuals")], "test"):  # the same folder trained again
        log_metrics({"cnn_N1/val/balanced_accuracy": 0.8}, model_id=log_model_folder(folder, "cnn_N1", "cnn"))
    with tracked("register", {}, [folder], "test") as later:
        digests, metrics = lineage(later.info.run_id)
    assert digests == input_md5(folder) | input_md5(Path("data/residuals"))
    assert metrics == {"cnn_N1/val/balanced_accuracy": 0.8}  # the newest of the two
