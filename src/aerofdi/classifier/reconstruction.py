"""From window decisions to samples, and fault reconstruction (paper §3.5).

Window -> sample: each sample takes the class with the largest summed vote (softmax probabilities,
or one vote per window) over the windows that cover it; its confidence is that class's share of the
votes. Runs of one fault class become fault intervals. Samples no window covers stay undecided (-1).
Reconstruction: where a sensor is diagnosed faulty, its reading is replaced by the predictor's
prediction, and the RMSE against the healthy truth over the faulty samples is compared with the raw
faulty reading's.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping

import numpy as np
import pandas as pd

from aerofdi.channels import CLASSES, NORMAL

UNDECIDED = -1


def sample_decisions(
    table: pd.DataFrame,
    predicted: np.ndarray,
    window: int,
    lengths: Mapping[str, int],
    probabilities: np.ndarray | None = None,
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per recording: the class index (UNDECIDED where uncovered) and confidence of each sample.

    Args:
        table: the windows' table (recording, start), row-aligned with `predicted`.
        lengths: samples per recording.
    """
    n_classes = len(CLASSES)
    votes = probabilities if probabilities is not None else np.eye(n_classes)[np.asarray(predicted, int)]
    out = {}
    for recording, n in lengths.items():
        mine = np.flatnonzero(table["recording"].to_numpy() == recording)
        starts = table["start"].to_numpy(np.int64)[mine]
        ends = np.minimum(starts + window, n)
        # the votes change only where a window starts or ends: sum them per stretch between such edges
        edges = np.unique(np.r_[0, starts, ends, n])
        first, past = np.searchsorted(edges, starts), np.searchsorted(edges, ends)
        delta = np.column_stack(
            [
                np.bincount(first, votes[mine, c], len(edges)) - np.bincount(past, votes[mine, c], len(edges))
                for c in range(n_classes)
            ]
        )
        total = np.cumsum(delta, axis=0)[:-1]  # stretch i: samples edges[i] .. edges[i + 1] - 1
        covered = total.sum(axis=1) > 1e-12
        cls = np.where(covered, total.argmax(axis=1), UNDECIDED)
        share = np.divide(total.max(axis=1), total.sum(axis=1), out=np.zeros(len(total)), where=covered)
        out[recording] = (np.repeat(cls, np.diff(edges)), np.repeat(share, np.diff(edges)))
    return out


def fault_intervals(decisions: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> pd.DataFrame:
    """Runs of one fault class: recording, kind, start, end (samples, end exclusive), mean confidence."""
    normal = CLASSES.index(NORMAL)
    rows = []
    for recording, (cls, share) in decisions.items():
        edges = np.flatnonzero(np.diff(np.r_[-2, cls, -2]))
        for a, b in itertools.pairwise(edges):
            if cls[a] not in (normal, UNDECIDED):
                rows.append(
                    {
                        "recording": recording,
                        "kind": CLASSES[cls[a]],
                        "start": int(a),
                        "end": int(b),
                        "confidence": float(share[a:b].mean()),
                    }
                )
    return pd.DataFrame(rows, columns=["recording", "kind", "start", "end", "confidence"])


def reconstruct(measured: np.ndarray, predicted: np.ndarray, diagnosed: np.ndarray) -> np.ndarray:
    """The reading with the prediction substituted wherever the sensor is diagnosed faulty."""
    return np.where(np.asarray(diagnosed, bool), predicted, measured)


def _rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2))) if len(a) else float("nan")


def reconstruction_rmse(
    measured: np.ndarray,
    predicted: np.ndarray,
    truth: np.ndarray,
    diagnosed: np.ndarray,
    faulty: np.ndarray | None = None,
) -> tuple[np.ndarray, dict[str, float]]:
    """Reconstructed signal, and RMSE vs the truth on the faulty samples (default: the diagnosed ones).

    Returns the signal and {"rmse_reconstructed", "rmse_raw", "samples"}; rmse_raw is the faulty
    reading's own error on the same samples.
    """
    measured, predicted, truth = (np.asarray(a, float) for a in (measured, predicted, truth))
    signal = reconstruct(measured, predicted, diagnosed)
    on = np.asarray(diagnosed if faulty is None else faulty, bool)
    return signal, {
        "rmse_reconstructed": _rmse(signal[on], truth[on]),
        "rmse_raw": _rmse(measured[on], truth[on]),
        "samples": int(on.sum()),
    }
