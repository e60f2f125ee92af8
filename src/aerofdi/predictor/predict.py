"""Whole-recording prediction for the residual stage: one prediction per sample, in batched chunks.

A recording is cut into chunks of `chunk` samples; each is run from `warmup` samples before it and
those warm-up outputs are dropped, so the LSTM's zero initial state has settled by the chunk's first
kept sample. Before a recording's start the warm-up repeats its first sample (the engine is taken to
be steady then, as the physics model and the training windows take it); after its end the last chunk
is padded with its last sample. Every chunk then has the same length, and all chunks of all recordings
run as batches of one gather. With 2,000 + 200 samples this is 10 % extra work for full parallelism.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import torch

from aerofdi.channels import SENSORS, prediction_column
from aerofdi.predictor.data import FEATURES, recording_bounds, window_rows

PREDICTIONS = [prediction_column(s) for s in SENSORS]


def chunk_rows(bounds: np.ndarray, chunk: int, warmup: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row indices (n_chunks, warmup + chunk) of every chunk, and the [keep, end) rows each one predicts."""
    rows, kept = [], []
    for start, end in bounds:
        for keep in range(int(start), int(end), chunk):
            rows.append(window_rows(keep - warmup, warmup + chunk, int(start), int(end)))
            kept.append((keep, min(keep + chunk, int(end))))
    kept = np.array(kept, dtype=np.int64).reshape(-1, 2)
    return np.array(rows, dtype=np.int64).reshape(-1, warmup + chunk), kept[:, 0], kept[:, 1]


def predict_features(
    net, x: np.ndarray, bounds: np.ndarray, chunk: int = 2000, warmup: int = 200, batch_chunks: int = 64
) -> np.ndarray:
    """net's outputs (N, 6) for features x (N, 12) of the recordings in `bounds`, in eval mode, no grad."""
    rows, keeps, ends = chunk_rows(bounds, chunk, warmup)
    out = np.empty((len(x), len(SENSORS)), dtype=np.float32)
    features = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))
    was_training = net.training
    net.eval()
    try:
        with torch.inference_mode():
            for b in range(0, len(rows), batch_chunks):
                y = net(features[torch.from_numpy(rows[b : b + batch_chunks])]).numpy()
                for j, (keep, end) in enumerate(zip(keeps[b : b + batch_chunks], ends[b : b + batch_chunks])):
                    out[keep:end] = y[j, warmup : warmup + end - keep]
    finally:
        net.train(was_training)
    return out


def predict_recordings(
    net, frame: pd.DataFrame, chunk: int = 2000, warmup: int = 200, batch_chunks: int = 64
) -> pd.DataFrame:
    """`recording`, `time` and pred_N1 ... (normalised units) for every row of `frame`, in its order.

    `frame` holds normalised inputs and phys_* columns (predictor.data.load_split).
    """
    bounds, _ = recording_bounds(frame["recording"].to_numpy())
    y = predict_features(
        net, frame[list(FEATURES)].to_numpy(dtype=np.float32), bounds, chunk, warmup, batch_chunks
    )
    return pd.DataFrame(
        {"recording": frame["recording"].to_numpy(), "time": frame["time"].to_numpy()}
        | {c: y[:, j] for j, c in enumerate(PREDICTIONS)}
    )
