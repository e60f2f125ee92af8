"""Every path of the pipeline, named once (relative to the repository root, where DVC runs stages)."""

from __future__ import annotations

from pathlib import Path

from aerofdi.config import SPLITS

PARAMS = Path("params.yaml")
RAW = Path("data/raw")
VIRTUAL_RAW = RAW / "virtual"  # the virtual rig's recordings, when ingest.source is "virtual"
INTERIM = Path("data/interim")  # validated recordings in physical units, split by recording
PROCESSED = Path("data/processed")  # z-scored recordings
PHYSICS = Path("data/physics")  # the linear model's predictions
RESIDUALS = Path("data/residuals")  # measured - predicted per sensor, normalised
MODELS = Path("models")
SCALER = MODELS / "scaler.json"
LINEAR_MODEL = MODELS / "linear_model.yaml"
PREDICTOR = MODELS / "predictor"
REGISTERED = MODELS / "registered.json"  # the diagnoser version the `register` stage logged
REPORTS = Path("reports")
METRICS = REPORTS / "metrics"
PLOTS = REPORTS / "plots"  # CSV series that `dvc plots show` renders
FIGURES = REPORTS / "figures"
RETRAIN_REPORT = REPORTS / "retrain.json"  # the last decision of `aerofdi retrain`
RETRAIN_LOCK = Path(".aerofdi/retrain.lock")  # one retrain at a time
DIAGNOSIS = REPORTS / "diagnosis"  # `aerofdi diagnose` output: per-window CSV and a figure per recording


def cnn_dir(sensor: str) -> Path:
    """The trained classifier of one sensor."""
    return MODELS / "cnn" / sensor


def split_file(folder: Path, split: str) -> Path:
    """The Parquet file of one split inside a stage's output folder."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}")
    return folder / f"{split}.parquet"
