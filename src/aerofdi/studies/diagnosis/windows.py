"""The diagnosis study's windows: chosen on the reference residuals, cut from every source, kept on disk.

A sensor's windows are a folder: per split, X as `<split>.npy` and the table (recording, start, time, label,
context) as `<split>.parquet`; both are byte-for-byte the same for the same input, so a rerun that changes
nothing leaves the rows scored on them up to date.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from aerofdi.channels import NORMAL, SENSORS, fault_column
from aerofdi.classifier.params import Context, ResidualParams
from aerofdi.classifier.windows import CLASS_INDEX, Windows, healthy_spread, input_series, sensor_windows
from aerofdi.config import SPLITS


def recording_context(frame: pd.DataFrame, sensor: str) -> pd.Series:
    """Per recording: `healthy` (no sensor faulty), `spillover` (another sensor faulty) or `own`."""
    columns = [fault_column(s) for s in SENSORS if fault_column(s) in frame]
    faulty = frame[columns].ne(NORMAL).groupby(frame["recording"], sort=False).any()
    others = faulty.drop(columns=fault_column(sensor)).any(axis=1)
    context = np.where(~faulty.any(axis=1), "healthy", np.where(others, "spillover", "own"))
    return pd.Series(context, index=faulty.index)


def reference_windows(
    frames: Mapping[str, pd.DataFrame], sensor: str, residuals: ResidualParams, context: Context = "none"
) -> dict[str, Windows]:
    """The pipeline's windows of one sensor per split (with the CNN's `context`, as the pipeline's CNN
    reads them), each tagged with its recording's context."""
    spread = healthy_spread(frames["train"], sensor, residuals)
    out = {}
    for split, frame in frames.items():
        w = sensor_windows(frame, sensor, residuals, spread, context)
        table = w.table.assign(context=w.table["recording"].map(recording_context(frame, sensor)).to_numpy())
        out[split] = replace(w, table=table)
    return out


def cut_windows(frame: pd.DataFrame, sensor: str, like: Windows, context: Context = "none") -> Windows:
    """`like`'s windows (same recordings, starts and labels) cut from another, row-aligned residual frame,
    with the CNN's `context` of that frame."""
    length = like.X.shape[-1]
    first = {rec: rows[0] for rec, rows in frame.groupby("recording", sort=False).indices.items()}
    at = like.table["recording"].map(first).to_numpy(np.int64) + like.table["start"].to_numpy(np.int64)
    labels = frame[fault_column(sensor)].to_numpy()[at] if len(at) else np.empty(0, object)
    if not np.array_equal(labels.astype(str), like.table["label"].to_numpy(str)):
        raise ValueError(
            f"{sensor}: the residual frames disagree on the fault labels: not the same recordings"
        )
    series = input_series(frame, sensor, context).astype(np.float32)
    X = series[:, at[:, None] + np.arange(length)].swapaxes(0, 1)
    if not np.isfinite(X).all():
        raise ValueError(f"{sensor}: a non-finite residual inside a scored window")
    return replace(like, X=X)


def save_windows(windows: Mapping[str, Windows], folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for split, w in windows.items():
        np.save(folder / f"{split}.npy", w.X)
        w.table.to_parquet(folder / f"{split}.parquet", index=False)


def load_windows(folder: Path) -> dict[str, Windows]:
    """The windows of every split of one sensor, as `save_windows` wrote them."""
    out = {}
    for split in SPLITS:
        table = pd.read_parquet(folder / f"{split}.parquet")
        y = table["label"].map(CLASS_INDEX).to_numpy(np.int64)
        out[split] = Windows(np.load(folder / f"{split}.npy"), y, table)
    return out
