"""The predictor's metrics: RMSE per sensor and physical inconsistency, as flat `split/name` entries."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np
import pandas as pd
from torch import Tensor

from aerofdi.channels import (
    NORMAL,
    SENSORS,
    fault_column,
    healthy_mask,
    physics_column,
    prediction_column,
    true_column,
)
from aerofdi.data.normalise import Scaler
from aerofdi.predictor.loss import GainTable, inconsistency, level_offsets, window_gains


def _rmse(error: np.ndarray) -> float:
    return float(np.sqrt(np.mean(error**2))) if error.size else float("nan")


def rmse_metrics(
    frame: pd.DataFrame, predictions: pd.DataFrame, scaler: Scaler, split: str
) -> dict[str, float]:
    """RMSE per sensor against the readings (where that sensor is normal) and the truth columns when present.

    `rmse_N1` is in the sensor's physical unit, `rmse_norm_N1` in normalised units; `rmse_norm` and
    `rmse_true_norm` average the normalised RMSEs over the sensors (physical units do not average).
    `rmse_true_norm_healthy` and `_during_faults` split the latter by whether any sensor is faulty.
    """
    if len(frame) != len(predictions):
        raise ValueError(f"{split}: {len(predictions)} predictions for {len(frame)} samples")
    out: dict[str, float] = {}
    truth = all(true_column(s) in frame and frame[true_column(s)].notna().all() for s in SENSORS)
    for s in SENSORS:
        y_hat = predictions[prediction_column(s)].to_numpy(dtype=float)
        ok = frame[fault_column(s)].to_numpy() == NORMAL
        norm = _rmse((frame[s].to_numpy(dtype=float) - y_hat)[ok])
        out[f"{split}/rmse_norm_{s}"], out[f"{split}/rmse_{s}"] = norm, norm * scaler.std[s]
        if truth:
            norm = _rmse(frame[true_column(s)].to_numpy(dtype=float) - y_hat)
            out[f"{split}/rmse_true_norm_{s}"], out[f"{split}/rmse_true_{s}"] = norm, norm * scaler.std[s]
    out[f"{split}/rmse_norm"] = float(np.mean([out[f"{split}/rmse_norm_{s}"] for s in SENSORS]))
    if truth:
        out[f"{split}/rmse_true_norm"] = float(np.mean([out[f"{split}/rmse_true_norm_{s}"] for s in SENSORS]))
        # A fault on a controlled sensor drives the actuators where healthy training data never goes.
        truths = frame[[true_column(s) for s in SENSORS]].to_numpy(dtype=float)
        error = (truths - predictions[[prediction_column(s) for s in SENSORS]].to_numpy(dtype=float)).T
        healthy = healthy_mask(frame)
        for name, rows in (("healthy", healthy), ("during_faults", ~healthy)):
            out[f"{split}/rmse_true_norm_{name}"] = float(np.mean([_rmse(e[rows]) for e in error]))
    return out


def physics_predictions(frame: pd.DataFrame) -> pd.DataFrame:
    """The linear model's predictions in a frame (its phys_* columns) under the predictor's names, pred_*."""
    return pd.DataFrame({prediction_column(s): frame[physics_column(s)].to_numpy() for s in SENSORS})


def physics_rmse_metrics(frames: Mapping[str, pd.DataFrame], scaler: Scaler) -> dict[str, float]:
    """`rmse_metrics` of the linear model alone per split (predictor.data.load_split frames, empty ones
    skipped): the reference the predictor is scored against, on the same samples and by the same function."""
    metrics: dict[str, float] = {}
    for split, frame in frames.items():
        if len(frame):
            metrics |= rmse_metrics(frame, physics_predictions(frame), scaler, split)
    return metrics


def inconsistency_metrics(
    f: Callable[[Tensor], Tensor],
    probes: dict[str, Tensor],
    table: GainTable,
    priors: Sequence,
    levels: int,
    span: float,
    split: str,
) -> dict[str, float]:
    """Mean violation of `priors` and % of probe pairs violating, over probe windows (predictor.data.probe_batch).

    `f` is evaluated as given: pass the network in eval mode (dropout off).
    """
    x = probes["x"]
    result = inconsistency(f, x, window_gains(table, x), priors, level_offsets(levels, span), probes["valid"])
    return {f"{split}/{k}": v for k, v in result.items()}
