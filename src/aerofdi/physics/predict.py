"""The physics predictions of each recording and the linear model's error per sensor."""

from __future__ import annotations

import numpy as np
import pandas as pd

from aerofdi.channels import (
    INPUTS,
    NORMAL,
    SAMPLE_RATE_HZ,
    SENSORS,
    fault_column,
    physics_column,
    true_column,
)
from aerofdi.config import ContractParams
from aerofdi.physics.linear_model import LinearEngineModel, discretise
from aerofdi.physics.simulation import simulate_batch

PLA_BANDS = 3  # low, middle and top third of the throttle range: where a single linearisation fails


def predict_recordings(model: LinearEngineModel, frame: pd.DataFrame) -> pd.DataFrame:
    """Physics predictions (phys_N1 ...) of every recording in `frame`, from its measured inputs."""
    dt = 1.0 / SAMPLE_RATE_HZ
    discrete = discretise(model, dt) if model.dt == 0 else model
    out = np.empty((len(frame), len(SENSORS)))
    u = frame[list(INPUTS)].to_numpy()
    by_length: dict[int, list[np.ndarray]] = {}
    for rows in frame.groupby("recording", sort=False).indices.values():
        by_length.setdefault(len(rows), []).append(rows)
    for group in by_length.values():  # equal-length recordings run as one batch
        rows = np.stack(group)
        out[rows] = simulate_batch(discrete, u[rows], dt)
    return pd.DataFrame(
        {"recording": frame["recording"].to_numpy(), "time": frame["time"].to_numpy()}
        | {physics_column(s): out[:, j] for j, s in enumerate(SENSORS)}
    )


def _rmse(error: np.ndarray) -> float:
    return float(np.sqrt(np.mean(error**2))) if error.size else float("nan")


def physics_errors(frame: pd.DataFrame, predicted: pd.DataFrame, contract: ContractParams) -> dict:
    """RMSE per sensor against the readings (samples where that sensor is normal) and the truth."""
    metrics: dict = {}
    bands = None
    if "PLA" in frame and frame["PLA"].notna().all() and len(frame):
        edges = np.linspace(frame["PLA"].min(), frame["PLA"].max(), PLA_BANDS + 1)
        bands = np.clip(np.digitize(frame["PLA"], edges[1:-1]), 0, PLA_BANDS - 1)
    for s in SENSORS:
        ok = frame[fault_column(s)].to_numpy() == NORMAL
        error = (frame[s].to_numpy() - predicted[physics_column(s)].to_numpy())[ok]
        span = contract.sensor_range[s].max - contract.sensor_range[s].min
        m = {"rmse": _rmse(error), "rmse_pct_range": 100 * _rmse(error) / span}
        if true_column(s) in frame and frame[true_column(s)].notna().all():
            m["rmse_true"] = _rmse(frame[true_column(s)].to_numpy() - predicted[physics_column(s)].to_numpy())
        if bands is not None:
            for b, name in enumerate(("low", "mid", "high")):
                m[f"rmse_pla_{name}"] = _rmse(error[bands[ok] == b])
        metrics[s] = m
    return metrics
