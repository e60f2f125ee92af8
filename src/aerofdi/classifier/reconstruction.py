"""From window decisions to samples, and fault reconstruction (paper §3.5).

Window -> sample: each sample's class probabilities are the mean over the windows that cover it
(the diagnoser's confidence outside its events; the events themselves are the monitor's).
Reconstruction: where a sensor is diagnosed faulty, its reading is replaced by the predictor's
prediction, and the RMSE against the healthy truth over the faulty samples is compared with the raw
faulty reading's.
"""

from __future__ import annotations

import numpy as np


def _vote_totals(starts: np.ndarray, window: int, n: int, votes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The stretches between window edges and each one's summed votes per class."""
    ends = np.minimum(starts + window, n)
    # the votes change only where a window starts or ends: sum them per stretch between such edges
    edges = np.unique(np.r_[0, starts, ends, n])
    first, past = np.searchsorted(edges, starts), np.searchsorted(edges, ends)
    delta = np.column_stack(
        [
            np.bincount(first, votes[:, c], len(edges)) - np.bincount(past, votes[:, c], len(edges))
            for c in range(votes.shape[1])
        ]
    )
    return edges, np.cumsum(delta, axis=0)[:-1]  # stretch i: samples edges[i] .. edges[i + 1] - 1


def vote_shares(starts: np.ndarray, window: int, n: int, probabilities: np.ndarray) -> np.ndarray:
    """(n, classes): each sample's mean class probabilities over the windows that cover it (0 uncovered)."""
    edges, total = _vote_totals(starts, window, n, probabilities)
    count = total.sum(axis=1, keepdims=True)
    mean = np.divide(total, count, out=np.zeros_like(total), where=count > 1e-12)
    return np.repeat(mean, np.diff(edges), axis=0)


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
