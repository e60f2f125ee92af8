"""Every path of the studies' outcomes, named once (relative to the repository root, where their stages run).

studies/dvc.yaml declares the same paths as its stages' outs; DVC caches them like the pipeline's.
"""

from __future__ import annotations

from pathlib import Path

from aerofdi import paths

STUDIES = Path("studies")
DIAGNOSIS_FIGURES = paths.FIGURES / "diagnosis_study"  # PCA and t-SNE maps, a folder per residual source
RUN_METRICS = "metrics.json"  # a training's or a physics model's figures, in its folder
EXAMPLE = "example.parquet"  # a training's prediction of the example test recording


def predictor_run(variant: str, seed: int, size: str) -> Path:
    """One training of the predictor study (`predictors@<variant>-<seed>-<size>`)."""
    return STUDIES / "predictors" / f"{variant}-{seed}-{size}"


def physics_model(name: str) -> Path:
    """A linear model of the physics study (`physics_model@<name>`): the model, its predictions, its error."""
    return STUDIES / "physics" / "models" / name


def physics_run(model: str, variant: str, seed: int) -> Path:
    """One training of the physics study on its model `model`."""
    return STUDIES / "physics" / "runs" / f"{model}-{variant}-{seed}"


def windows_dir(source: str) -> Path:
    """The diagnosis study's windows of every sensor cut from one residual source (a folder per sensor)."""
    return STUDIES / "diagnosis" / "windows" / source


def outcome_file(row: str, sensor: str) -> Path:
    """One (row, sensor) of the diagnosis study: confusion matrices, false alarms and times per split."""
    return STUDIES / "diagnosis" / "outcomes" / row / f"{sensor}.json"
