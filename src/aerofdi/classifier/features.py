"""Handcrafted features of residual windows (the CNN's features head; `classifier.forest` fits a forest on them).

Each feature answers one fault's question: the level (bias, circuits), the spread and the extremes,
the shape of the distribution (spikes make it heavy-tailed), the trend (drift), the share of samples
beyond k healthy spreads, the isolated outliers (spikes), the dominant frequency and its power share
(periodic), the roughness (stuck: a frozen reading has no noise, so its residual keeps only the
prediction's own, smooth movement). Two scales come from the healthy training windows, so a window is
judged against normal operation: the spread (std of their samples) and the noise (std of each sample's
distance to the median of itself and its two neighbours, which a slow predictor error does not
inflate). On the PGNN residuals of P31 the spread is 9x the noise: its spikes stand 1.4 spreads but
13 noise sds out.
"""

from __future__ import annotations

import numpy as np
import torch

from aerofdi.channels import CLASSES, NORMAL, SAMPLE_RATE_HZ

FEATURES: tuple[str, ...] = (
    "mean",
    "std",
    "min",
    "max",
    "peak_to_peak",
    "kurtosis",
    "skewness",
    "slope",
    "share_beyond",
    "outliers",
    "dominant_hz",
    "dominant_share",
    "end_minus_start",
    "roughness",
)
FLAT = 1e-9  # a window whose std is below this (relative to its level) has no shape: kurtosis, skewness 0


def _flat(X: np.ndarray) -> np.ndarray:
    x = np.asarray(X, float)
    return x.reshape(len(x), int(np.prod(x.shape[1:])))  # not -1: no window is (0, L), not an error


def _median_deviation(x: torch.Tensor) -> torch.Tensor:
    left, mid, right = x[:, :-2], x[:, 1:-1], x[:, 2:]
    median = torch.maximum(
        torch.minimum(left, mid), torch.minimum(torch.maximum(left, mid), right)
    )  # of three
    return mid - median


def median_deviation(X: np.ndarray) -> np.ndarray:
    """(n, L - 2): each inner sample minus the median of itself and its two neighbours (0 unless extreme)."""
    return _median_deviation(torch.from_numpy(_flat(X))).numpy()


def features_of(
    x: torch.Tensor, spread: float, noise: float, k: float = 3.0, sample_rate: float = SAMPLE_RATE_HZ
) -> torch.Tensor:
    """(n, len(FEATURES)) features of windows x (n, L), in FEATURES order, in x's dtype.

    One implementation for the forest (float64, through `window_features`) and the CNN's head (float32,
    inside its forward pass, so a saved CNN needs nothing else). No gradient flows through it. `spread`
    and `noise` are floats, or (n, 1) tensors of each window's own (several sensors' CNNs in one pass,
    `cnn.CNNBank`).
    """
    x = x.detach()
    length = x.shape[1]
    mean = x.mean(dim=1)
    centred = x - mean[:, None]
    m2 = (centred**2).mean(dim=1)
    shaped = m2 > (FLAT * (1 + mean.abs())) ** 2
    safe = torch.where(shaped, m2, torch.ones_like(m2))
    zero = torch.zeros_like(m2)
    skewness = torch.where(shaped, (centred**3).mean(dim=1) / safe**1.5, zero)
    kurtosis = torch.where(shaped, (centred**4).mean(dim=1) / safe**2 - 3.0, zero)
    t = torch.arange(length, dtype=x.dtype) - (length - 1) / 2
    slope = centred @ t / (t @ t)  # least squares, residual units per sample
    power = torch.fft.rfft(centred, dim=1).abs()[:, 1:] ** 2  # DC left out
    total = power.sum(dim=1)
    top, peak = power.max(dim=1)
    has_power = total > 0
    dominant_hz = torch.where(has_power, (peak + 1).to(x.dtype) * sample_rate / length, zero)
    dominant_share = torch.where(has_power, top / torch.where(has_power, total, torch.ones_like(total)), zero)
    quarter = max(1, length // 4)
    low, high = x.min(dim=1).values, x.max(dim=1).values
    step = x[:, 1:] - x[:, :-1]
    # median absolute deviation of the steps: a throttle step or ramp in the prediction does not move it
    roughness = (step - step.median(dim=1, keepdim=True).values).abs().median(
        dim=1, keepdim=True
    ).values / noise
    return torch.stack(
        [
            mean,
            m2.sqrt(),
            low,
            high,
            high - low,
            kurtosis,
            skewness,
            slope,
            (x.abs() > k * spread).to(x.dtype).mean(dim=1),
            (_median_deviation(x).abs() > k * noise).to(x.dtype).sum(dim=1),
            dominant_hz,
            dominant_share,
            x[:, -quarter:].mean(dim=1) - x[:, :quarter].mean(dim=1),
            roughness[:, 0],
        ],
        dim=1,
    )


def window_features(
    X: np.ndarray, spread: float, noise: float, k: float = 3.0, sample_rate: float = SAMPLE_RATE_HZ
) -> np.ndarray:
    """(n, len(FEATURES)) float64 features of windows (n, L) or (n, 1, L), in FEATURES order.

    Args:
        spread: the healthy residual spread: `share_beyond` counts samples with |x| > k x spread.
        noise: the healthy sample noise: `outliers` counts samples beyond k x noise from both neighbours,
            `roughness` is the median absolute deviation of the window's first differences in units of
            it (about 1.1 on white noise, near 0 on a stuck reading).
    """
    if spread <= 0 or noise <= 0:
        raise ValueError(f"spread ({spread}) and noise ({noise}) must be positive")
    if not len(X):  # torch's FFT refuses an empty batch
        return np.empty((0, len(FEATURES)))
    return features_of(torch.from_numpy(_flat(X)), spread, noise, k, sample_rate).numpy()


def healthy_scales(X: np.ndarray, y: np.ndarray | None = None) -> tuple[float, float]:
    """The spread and the noise of the normal windows among X (all of X when none is normal)."""
    x = _flat(X)
    normal = x if y is None else x[np.asarray(y) == CLASSES.index(NORMAL)]
    healthy = normal if len(normal) else x  # no normal window: the training windows' own scale
    return float(healthy.std()), float(median_deviation(healthy).std())
