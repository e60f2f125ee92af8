"""The predictor's data: hybrid inputs per sample (Eq. 7) and its windows (`predictor.module` feeds Lightning).

Every sample carries the full hybrid feature row `FEATURES` = [phys_N1 .. phys_PH, LM, D8, A1, A2, T2, P2]
in normalised units; a variant's network reads the columns it needs (`input_columns`), so the monotonicity
probes perturb one layout whatever the variant. The ambient inputs T2 and P2 (the standard day where a
rig file lacks them, see `data.contract`) tell the network the day the linear model does not know; the
probes move only the actuator inputs.

Faulty readings stay in the windows and are masked out of the supervised loss rather than dropped: the
inputs are actuator positions and the physics model's response to them, which a sensor fault does not
corrupt, so the LSTM's state runs on through a fault and every window keeps its length. A fault on a
sensor the controller reads (N1, N2) drives the actuators far outside the healthy range, and the other
sensors measure the engine's real response there: `loss.labels` "sensor" makes a reading a label wherever
its own sensor is normal, "healthy" (the default) only where every sensor is (`labelled`). On the default
rig (session 25, seed 0) "sensor" halved the validation error against the truth during faults (0.0229
against 0.0455; P31's had been 4.5 times its healthy error during faults on other sensors), but the
monitor calibrated on its residuals raised four times the false alarms on the benchmark's older engine
(docs/pipeline.md). The label-free terms (physics deviation, monotonicity) use every sample (weight
`valid`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from torch.utils.data import Dataset

from aerofdi.channels import (
    AMBIENT,
    INPUTS,
    NORMAL,
    SENSORS,
    fault_column,
    healthy_mask,
    physics_column,
    true_column,
)
from aerofdi.data.normalise import Scaler
from aerofdi.paths import split_file

FEATURES: tuple[str, ...] = tuple(physics_column(s) for s in SENSORS) + INPUTS + AMBIENT
PHYSICS_SLICE = slice(0, len(SENSORS))  # where the physics predictions sit in a feature row
INPUT_OFFSET = len(SENSORS)  # feature index of INPUTS[0]


def input_columns(hybrid: bool) -> list[int]:
    """Feature indices a network reads: all twelve (hybrid) or the six measured inputs, ambient included."""
    return list(range(len(FEATURES))) if hybrid else list(range(INPUT_OFFSET, len(FEATURES)))


def load_split(data_dir: Path, physics_dir: Path, split: str, scaler: Scaler) -> pd.DataFrame:
    """A processed split with its physics predictions joined as normalised phys_* columns."""
    data = pd.read_parquet(split_file(Path(data_dir), split))
    physics = pd.read_parquet(split_file(Path(physics_dir), split))
    aligned = len(physics) == len(data) and np.array_equal(
        physics["recording"].to_numpy(dtype=str), data["recording"].to_numpy(dtype=str)
    )
    if not aligned or not np.allclose(physics["time"].to_numpy(), data["time"].to_numpy()):
        raise ValueError(
            f"{physics_dir}/{split}: physics predictions are not row-aligned with {data_dir}/{split}"
        )
    physics = scaler.transform(physics)
    for s in SENSORS:
        data[physics_column(s)] = physics[physics_column(s)].to_numpy()
    return data


def training_subset(frame: pd.DataFrame, samples: int, segments: int) -> pd.DataFrame:
    """About `samples` healthy rows as `segments` stretches, one per recording, spread over the recordings.

    Each stretch is the middle of its recording's longest fault-free run, so every kept row is healthy;
    the recordings are taken evenly from those (in id order) whose run is long enough. Where fewer than
    `segments` recordings run fault-free for samples / segments (a size beyond the paper's, from short
    recordings), the rows are split into the fewest more stretches that fit. The choice does not depend
    on the training seed: seeds then vary the initialisation and window order only.
    """
    bounds, ids = recording_bounds(frame["recording"].to_numpy())
    healthy = healthy_mask(frame)
    runs = []  # per recording in id order: (first row of its longest fault-free run, the run's length)
    for (start, end), _rec in sorted(zip(bounds, ids), key=lambda item: item[1]):
        run_start, run_length = _longest_run(healthy[start:end])
        runs.append((int(start) + run_start, run_length))
    for count in range(segments, max(segments, len(runs)) + 1):
        length = -(-samples // count)
        stretches = [
            (first + (n - length) // 2, first + (n - length) // 2 + length)
            for first, n in runs
            if n >= length
        ]
        if len(stretches) >= count:
            break
    else:
        longest = max((n for _, n in runs), default=0)
        raise ValueError(
            f"train_samples {samples} in {segments} or more segments: the {len(runs)} training recordings "
            f"have too few fault-free samples in a row (the longest run {longest})"
        )
    picks = np.unique(np.linspace(0, len(stretches) - 1, count).round().astype(int))
    rows = np.concatenate([np.arange(*stretches[i]) for i in picks])
    return frame.iloc[rows].reset_index(drop=True)


def _longest_run(mask: np.ndarray) -> tuple[int, int]:
    """(start, length) of the longest run of True in `mask`; (0, 0) if there is none."""
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    if not len(edges):
        return 0, 0
    starts, ends = edges[0::2], edges[1::2]
    best = int(np.argmax(ends - starts))
    return int(starts[best]), int(ends[best] - starts[best])


@dataclass(frozen=True)
class SplitArrays:
    """One split as arrays: features (N, 12), readings (N, 6), health, truth (N, 6) or None, bounds (R, 2)."""

    x: np.ndarray
    y: np.ndarray
    healthy: np.ndarray  # (N,): every sensor normal
    normal: np.ndarray  # (N, 6): that sensor normal
    truth: np.ndarray | None
    bounds: np.ndarray  # [start, end) of each recording's rows
    recordings: tuple[str, ...]


def labelled(healthy, normal, labels: str):
    """Where each reading is a label of the supervised loss (`loss.labels`), shaped like `normal` (..., 6):
    where its own sensor is normal ("sensor"), or only where every sensor is ("healthy"). Arrays or
    tensors; healthy implies normal, so the product is `healthy` on every sensor."""
    return normal if labels == "sensor" else normal * healthy[..., None]


def recording_bounds(recording: np.ndarray) -> tuple[np.ndarray, tuple[str, ...]]:
    """[start, end) of each run of equal ids; an id in two runs is an error (recordings must be contiguous)."""
    recording = np.asarray(recording, dtype=str)
    if recording.size == 0:
        return np.zeros((0, 2), dtype=np.int64), ()
    cut = np.flatnonzero(recording[1:] != recording[:-1]) + 1
    starts = np.concatenate([[0], cut])
    ids = tuple(recording[starts].tolist())
    if len(set(ids)) != len(ids):
        raise ValueError("a recording's rows are not contiguous in the frame")
    return np.stack([starts, np.append(cut, recording.size)], axis=1).astype(np.int64), ids


def split_arrays(frame: pd.DataFrame) -> SplitArrays:
    """The frame's features, readings, health and truth as float32 arrays."""
    bounds, ids = recording_bounds(frame["recording"].to_numpy())
    healthy = healthy_mask(frame)
    normal = np.stack([frame[fault_column(s)].to_numpy() == NORMAL for s in SENSORS], axis=1)
    y = np.nan_to_num(frame[list(SENSORS)].to_numpy(dtype=np.float32))
    truth_cols = [true_column(s) for s in SENSORS]
    truth = None
    if all(c in frame for c in truth_cols) and frame[truth_cols].notna().all().all():
        truth = frame[truth_cols].to_numpy(dtype=np.float32)
    x = frame[list(FEATURES)].to_numpy(dtype=np.float32)
    if not np.all(np.isfinite(x)):
        raise ValueError("non-finite inputs or physics predictions")
    return SplitArrays(x=x, y=y, healthy=healthy, normal=normal, truth=truth, bounds=bounds, recordings=ids)


def window_starts(bounds: np.ndarray, length: int, stride: int, burn_in: int) -> np.ndarray:
    """(first row, recording start, recording end) of each window.

    A recording's first window starts `burn_in` rows before it, so that its first sample is scored; the
    last one ends at its end. Rows outside the recording are clipped into it (see `window_rows`).
    """
    rows = []
    for start, end in bounds:
        first = int(start) - burn_in
        last = max(first, int(end) - length)
        firsts = list(range(first, last + 1, stride))
        if firsts[-1] != last:
            firsts.append(last)
        rows += [(s, start, end) for s in firsts]
    return np.array(rows, dtype=np.int64).reshape(-1, 3)


def window_rows(first: int, length: int, start: int, end: int) -> np.ndarray:
    """Row indices of a window from `first`, clipped into [start, end).

    Before the recording this repeats its first sample: the engine is taken to be steady before the
    recording starts, as the physics model is (it starts at the equilibrium of the first input).
    After the end the last sample repeats; a training window gives those rows weight 0.
    """
    return np.clip(np.arange(first, first + length), start, end - 1)


class WindowDataset(Dataset):
    """Fixed-length windows of the features with their readings and weights.

    Each item: x (L, 12), y (L, 6), healthy (L,) every sensor normal, valid (L,) weight of the label-free
    terms, normal (L, 6) that sensor normal (the two make the supervised loss's `labelled`; normal also
    weighs each sensor's validation error). A window's first `burn_in` samples have weight 0: the LSTM
    starts each window from a zero state and has settled by then.
    """

    def __init__(self, arrays: SplitArrays, length: int, stride: int, burn_in: int):
        self.x = torch.from_numpy(arrays.x)
        self.y = torch.from_numpy(arrays.y)
        self.healthy = torch.from_numpy(arrays.healthy.astype(np.float32))
        self.normal = torch.from_numpy(arrays.normal.astype(np.float32))
        self.windows = window_starts(arrays.bounds, length, stride, burn_in)
        self.length, self.burn_in = length, burn_in

    def __len__(self) -> int:
        return len(self.windows)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        first, start, end = (int(v) for v in self.windows[i])
        rows = torch.from_numpy(window_rows(first, self.length, start, end))
        position = torch.arange(first, first + self.length)
        valid = ((position >= start) & (position < end)).float()
        valid[: self.burn_in] = 0.0
        return {
            "x": self.x[rows],
            "y": self.y[rows],
            "healthy": self.healthy[rows] * valid,
            "valid": valid,
            "normal": self.normal[rows] * valid[:, None],
        }


def probe_batch(
    arrays: SplitArrays, length: int, burn_in: int, count: int, offset: int = 0
) -> dict[str, torch.Tensor]:
    """Up to `count` windows spread evenly over a split: the inconsistency metric's probe set; `offset`
    shifts every window by that many samples (another probe set; samples past a recording's end count 0)."""
    data = WindowDataset(arrays, length, length - burn_in, burn_in)
    data.windows[:, 0] += offset
    picks = np.unique(np.linspace(0, len(data) - 1, min(count, len(data))).round().astype(int))
    items = [data[int(i)] for i in picks]
    return {k: torch.stack([item[k] for item in items]) for k in items[0]}


class WithFreeWindows(Dataset):
    """Supervised windows, each paired with a window of the label-free set under `free`.

    As long as the larger of the two, cycling the smaller, so that a shuffled pass sees every free window
    (the whole training split, faults and out-of-envelope inputs included) beside a small supervised set.
    """

    def __init__(self, supervised: WindowDataset, free: WindowDataset):
        self.supervised, self.free = supervised, free

    def __len__(self) -> int:
        return max(len(self.supervised), len(self.free))

    def __getitem__(self, i: int) -> dict:
        return self.supervised[i % len(self.supervised)] | {"free": self.free[i % len(self.free)]}
