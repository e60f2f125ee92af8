"""Shared fixtures: the repository's own params, read once, a tracking store of a test's own, and the tiny
pipeline run once per session."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from aerofdi.config import Params, load_params
from shell import sh

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def params() -> Params:
    return load_params(ROOT / "params.yaml")


@pytest.fixture
def mlflow_store(tmp_path, monkeypatch) -> Iterator[str]:
    """A SQLite store of the test's own, by MLFLOW_TRACKING_URI; MLflow's process-wide URI reset after it."""
    import mlflow

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    yield uri
    mlflow.set_tracking_uri(None)  # `connect` set it: left, it would outrank the next test's store


@pytest.fixture(scope="session")
def tiny_pipeline(tmp_path_factory) -> tuple[Path, str]:
    """A scratch clone of the working tree with the tiny profile after one `dvc repro`, and that command's output.

    Run once per session and never changed: each test module that needs the pipeline's outputs works on
    a copy of it (`shell.copy_repo`), so that what one module does to its repository reaches no other.
    """
    from aerofdi.bench.pipeline import scratch_clone

    clone = scratch_clone(ROOT, tmp_path_factory.mktemp("tiny-pipeline"))
    sh(clone, "aerofdi", "profile", "profiles/tiny.yaml")
    out = sh(clone, sys.executable, "-m", "dvc", "repro")
    return clone, out.stdout + out.stderr
