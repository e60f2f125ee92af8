"""Every path of the pipeline, named once (relative to the repository root, where DVC runs stages)."""

from __future__ import annotations

from pathlib import Path

from aerofdi.config import SPLITS

PARAMS = Path("params.yaml")
PIPELINE = Path("dvc.yaml")  # the pipeline; studies/dvc.yaml holds the studies
RAW = Path("data/raw")
VIRTUAL_RAW = RAW / "virtual"  # the virtual rig's recordings, when ingest.source is "virtual"
INTERIM = Path("data/interim")  # validated recordings in physical units, split by recording
PROCESSED = Path("data/processed")  # z-scored recordings
PHYSICS = Path("data/physics")  # the linear model's predictions
RESIDUALS = Path("data/residuals")  # measured - predicted per sensor, normalised
# The models/ layout, inside the pipeline's models/ folder and every diagnoser folder
SCALER_FILE = "scaler.json"
LINEAR_MODEL_FILE = "linear_model.yaml"
PREDICTOR_DIR = "predictor"
CNN_DIR = "cnn"  # one folder per sensor
MONITOR_FILE = "monitor.json"  # the monitor's rules, calibrated on validation (stage `calibrate`)
MODELS = Path("models")
SCALER = MODELS / SCALER_FILE
LINEAR_MODEL = MODELS / LINEAR_MODEL_FILE
PREDICTOR = MODELS / PREDICTOR_DIR
MONITOR = MODELS / MONITOR_FILE
REGISTERED = MODELS / "registered.json"  # the diagnoser version the `register` stage logged
REPORTS = Path("reports")
METRICS = REPORTS / "metrics"
PLOTS = REPORTS / "plots"  # CSV series that `dvc plots show` renders
FIGURES = REPORTS / "figures"
RETRAIN_REPORT = REPORTS / "retrain.json"  # the last decision of `aerofdi retrain`
WORK = Path(".aerofdi")  # git-ignored scratch that no stage outputs: locks, checkpoints for resuming
RETRAIN_LOCK = WORK / "retrain.lock"  # one retrain at a time
PREDICTOR_CHECKPOINTS = WORK / "checkpoints" / "predictor"  # Lightning's, with absolute paths inside
DIAGNOSIS = REPORTS / "diagnosis"  # `aerofdi diagnose` output: per-window CSV and a figure per recording
BENCHMARK_CAMPAIGNS = Path("data/benchmark")  # `aerofdi benchmark`'s blind campaigns, one folder per seed


def cnn_dir(sensor: str, models: Path = MODELS) -> Path:
    """The trained classifier of one sensor, in the pipeline's models/ or another folder of its layout."""
    return models / CNN_DIR / sensor


def split_file(folder: Path, split: str) -> Path:
    """The Parquet file of one split inside a stage's output folder."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}")
    return folder / f"{split}.parquet"
