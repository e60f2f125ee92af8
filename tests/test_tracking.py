"""MLflow tracking: the store's address, the params that ran, and a dead server failing fast with its URI."""

from __future__ import annotations

import socket
from collections.abc import Iterator
from pathlib import Path

import pytest

from aerofdi.classifier.params import ClassifierParams
from aerofdi.predictor.params import PredictorParams, trained_sections
from aerofdi.stages import tracked
from aerofdi.tracking import TrackingError, connect, flatten, repo_root, tracking_uri


def test_experiments_run_in_dvc_temp_copies_log_to_the_repository_store(tmp_path, monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    copy = tmp_path / "repo/.dvc/tmp/exps/run/abc123"
    assert repo_root(copy) == tmp_path / "repo"
    assert tracking_uri(repo_root(copy)) == f"sqlite:///{tmp_path / 'repo' / 'mlflow.db'}"


def test_params_are_logged_under_their_params_yaml_keys():
    flat = flatten({"predictor": {"loss": {"w_phy": 0.1}, "variant": "pgnn_lstm"}})
    assert flat == {"predictor.loss.w_phy": 0.1, "predictor.variant": "pgnn_lstm"}


@pytest.fixture
def mlflow_store(tmp_path, monkeypatch) -> Iterator[str]:
    """A SQLite store of the test's own, by MLFLOW_TRACKING_URI; MLflow's process-wide URI reset after it."""
    import mlflow

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    yield uri
    mlflow.set_tracking_uri(None)  # `connect` set it: left, it would outrank the next test's store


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
