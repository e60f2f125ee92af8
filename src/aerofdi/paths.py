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
REPORTS = Path("reports")
METRICS = REPORTS / "metrics"
PLOTS = REPORTS / "plots"  # CSV series that `dvc plots show` renders
FIGURES = REPORTS / "figures"


def cnn_dir(sensor: str) -> Path:
    """The trained classifier of one sensor."""
    return MODELS / "cnn" / sensor


def split_file(folder: Path, split: str) -> Path:
    """The Parquet file of one split inside a stage's output folder."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}")
    return folder / f"{split}.parquet"
