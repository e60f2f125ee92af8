"""Handcrafted features of residual windows and the random-forest reference diagnoser on them.

Each feature answers one fault's question: the level (bias, circuits), the spread and the extremes,
the shape of the distribution (spikes make it heavy-tailed), the trend (drift), the share of samples
beyond k healthy spreads, the isolated outliers (spikes), the dominant frequency and its power share
(periodic). Two scales come from the healthy training windows, so a window is judged against normal
operation: the spread (std of their samples) and the noise (std of each sample's distance to the
median of itself and its two neighbours, which a slow predictor error does not inflate). On the PGNN
residuals of P31 the spread is 9x the noise: its spikes stand 1.4 spreads but 13 noise sds out.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.ensemble import RandomForestClassifier
from sklearn.pipeline import Pipeline, make_pipeline

from aerofdi.channels import CLASSES, NORMAL, SAMPLE_RATE_HZ
from aerofdi.diagnosis.params import RFParams

FEATURES: tuple[str, ...] = (
    "mean", "std", "min", "max", "peak_to_peak", "kurtosis", "skewness", "slope", "share_beyond",
    "outliers", "dominant_hz", "dominant_share", "end_minus_start",
)
FLAT = 1e-9  # a window whose std is below this (relative to its level) has no shape: kurtosis, skewness 0


def _flat(X: np.ndarray) -> np.ndarray:
    return np.asarray(X, float).reshape(len(X), -1)


def median_deviation(X: np.ndarray) -> np.ndarray:
    """(n, L - 2): each inner sample minus the median of itself and its two neighbours (0 unless extreme)."""
    x = _flat(X)
    return x[:, 1:-1] - np.median(np.stack([x[:, :-2], x[:, 1:-1], x[:, 2:]]), axis=0)


def window_features(X: np.ndarray, spread: float, noise: float, k: float = 3.0,
                    sample_rate: float = SAMPLE_RATE_HZ) -> np.ndarray:
    """(n, len(FEATURES)) features of windows (n, L) or (n, 1, L), in FEATURES order.

    Args:
        spread: the healthy residual spread: `share_beyond` counts samples with |x| > k x spread.
        noise: the healthy sample noise: `outliers` counts samples beyond k x noise from both neighbours.
    """
    if spread <= 0 or noise <= 0:
        raise ValueError(f"spread ({spread}) and noise ({noise}) must be positive")
    x = _flat(X)
    length = x.shape[1]
    mean = x.mean(axis=1)
    centred = x - mean[:, None]
    m2 = (centred**2).mean(axis=1)
    shaped = m2 > (FLAT * (1 + np.abs(mean))) ** 2
    safe = np.where(shaped, m2, 1.0)
    skewness = np.where(shaped, (centred**3).mean(axis=1) / safe**1.5, 0.0)
    kurtosis = np.where(shaped, (centred**4).mean(axis=1) / safe**2 - 3.0, 0.0)
    t = np.arange(length) - (length - 1) / 2
    slope = centred @ t / (t @ t)  # least squares, residual units per sample
    power = np.abs(np.fft.rfft(centred, axis=1))[:, 1:] ** 2  # DC left out
    total = power.sum(axis=1)
    peak = power.argmax(axis=1)
    has_power = total > 0
    dominant_hz = np.where(has_power, (peak + 1) * sample_rate / length, 0.0)
    dominant_share = np.where(has_power, power[np.arange(len(x)), peak] / np.where(has_power, total, 1), 0.0)
    quarter = max(1, length // 4)
    return np.column_stack([
        mean, np.sqrt(m2), x.min(axis=1), x.max(axis=1), np.ptp(x, axis=1), kurtosis, skewness, slope,
        (np.abs(x) > k * spread).mean(axis=1),
        (np.abs(median_deviation(x)) > k * noise).sum(axis=1),
        dominant_hz, dominant_share,
        x[:, -quarter:].mean(axis=1) - x[:, :quarter].mean(axis=1),
    ])


class WindowFeatures(TransformerMixin, BaseEstimator):
    """window_features with the spread and noise measured on the normal training windows at fit."""

    def __init__(self, k: float = 3.0, sample_rate: float = SAMPLE_RATE_HZ):
        self.k = k
        self.sample_rate = sample_rate

    def fit(self, X, y=None):
        x = _flat(X)
        normal = x if y is None else x[np.asarray(y) == CLASSES.index(NORMAL)]
        healthy = normal if len(normal) else x  # no normal window: the training windows' own scale
        self.spread_ = float(healthy.std())
        self.noise_ = float(median_deviation(healthy).std())
        return self

    def transform(self, X):
        return window_features(X, self.spread_, self.noise_, self.k, self.sample_rate)


def fit_rf(X: np.ndarray, y: np.ndarray, params: RFParams, seed: int = 0) -> Pipeline:
    """Features + a random forest with balanced class weights, on one core, seeded."""
    forest = RandomForestClassifier(
        n_estimators=params.n_estimators, max_depth=params.max_depth,
        min_samples_leaf=params.min_samples_leaf, class_weight="balanced", n_jobs=1, random_state=seed,
    )
    return make_pipeline(WindowFeatures(params.outlier_k), forest).fit(np.asarray(X), np.asarray(y))


def predict_rf(model: Pipeline, X: np.ndarray) -> np.ndarray:
    """Predicted class index of each window."""
    return model.predict(np.asarray(X)).astype(np.int64)
