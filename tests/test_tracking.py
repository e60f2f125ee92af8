"""MLflow tracking: the store's address, flat params, and a dead server failing fast with its URI."""

from __future__ import annotations

import socket

import pytest

from aerofdi.tracking import TrackingError, connect, flatten, repo_root, tracking_uri


def test_experiments_run_in_dvc_temp_copies_log_to_the_repository_store(tmp_path, monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    copy = tmp_path / "repo/.dvc/tmp/exps/run/abc123"
    assert repo_root(copy) == tmp_path / "repo"
    assert tracking_uri(repo_root(copy)) == f"sqlite:///{tmp_path / 'repo' / 'mlflow.db'}"


def test_params_are_logged_under_their_params_yaml_keys():
    flat = flatten({"predictor": {"loss": {"w_phy": 0.1}, "variant": "pgnn_lstm"}})
    assert flat == {"predictor.loss.w_phy": 0.1, "predictor.variant": "pgnn_lstm"}


def test_unreachable_server_fails_within_seconds_naming_the_uri(monkeypatch):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    uri = f"http://127.0.0.1:{port}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    with pytest.raises(TrackingError, match=uri):
        connect("aerofdi")
