"""What the predictor and physics studies share: a training's outcome file, the spread over seeds, and the
linear model alone scored as the predictors are (its phys_* columns taken as the prediction).

Metric names are the `train_predictor` stage's own (`test/rmse_true_norm`, `val/mono_violation_pct`, ...).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from aerofdi.atomic import atomic_write_text
from aerofdi.channels import NORMAL, SENSORS, fault_column, true_column
from aerofdi.data.normalise import Scaler
from aerofdi.predictor.loss import GainTable
from aerofdi.predictor.params import MonoParams, Prior, WindowParams
from aerofdi.studies.layout import RUN_METRICS


def write_outcome(folder: Path, outcome: Mapping) -> None:
    atomic_write_text(Path(folder) / RUN_METRICS, json.dumps(outcome, indent=1, sort_keys=True) + "\n")


def read_outcome(folder: Path) -> dict:
    """A training's (or physics model's) outcome; missing means its stage has not run."""
    path = Path(folder) / RUN_METRICS
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: not there; `dvc repro studies/dvc.yaml` runs the stage that writes it"
        )
    return json.loads(path.read_text())


def seed_spread(values: Sequence[float]) -> dict[str, float]:
    """Mean, sample std and count over seeds, NaN left out."""
    finite = np.asarray([v for v in values if v == v], dtype=float)
    if not finite.size:
        return {"mean": float("nan"), "std": float("nan"), "n": 0}
    return {
        "mean": float(finite.mean()),
        "std": float(finite.std(ddof=1)) if finite.size > 1 else 0.0,
        "n": int(finite.size),
    }


def spread_by_metric(metrics: Sequence[Mapping[str, float]]) -> dict[str, dict[str, float]]:
    """{metric: seed_spread} over the seeds' metric dicts."""
    return {k: seed_spread([m[k] for m in metrics if k in m]) for k in sorted(set().union(*metrics))}


def physics_metrics(
    frames: Mapping[str, pd.DataFrame],
    scaler: Scaler,
    window: WindowParams,
    mono: MonoParams,
    priors: Sequence[Prior],
    table: GainTable,
) -> dict[str, float]:
    """The linear model alone per split (load_split frames), under the predictors' metric names."""
    import torch

    from aerofdi.predictor.data import PHYSICS_SLICE, probe_batch, split_arrays
    from aerofdi.predictor.metrics import inconsistency_metrics, physics_predictions, rmse_metrics

    metrics: dict[str, float] = {}
    physics: Callable[[torch.Tensor], torch.Tensor] = lambda x: x[..., PHYSICS_SLICE]  # noqa: E731
    for split, frame in frames.items():
        metrics |= rmse_metrics(frame, physics_predictions(frame), scaler, split)
        probes = probe_batch(split_arrays(frame), window.length, window.burn_in, mono.probe_windows)
        metrics |= inconsistency_metrics(physics, probes, table, priors, mono.levels, mono.span, split)
        metrics |= noise_floor(frame, split)
    return metrics


def noise_floor(frame: pd.DataFrame, split: str) -> dict[str, float]:
    """RMSE of the readings against the truth where the sensor is normal (normalised, mean over the sensors):
    what a perfect predictor scores against the readings, as `rmse_norm`."""
    if not all(true_column(s) in frame for s in SENSORS):
        return {}
    floors = []
    for s in SENSORS:
        ok = frame[fault_column(s)].to_numpy() == NORMAL
        error = frame[s].to_numpy(float) - frame[true_column(s)].to_numpy(float)
        floors.append(float(np.sqrt(np.mean(error[ok] ** 2))))
    return {f"{split}/noise_floor_norm": float(np.mean(floors))}
