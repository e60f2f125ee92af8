"""The PGNN-SVM baseline: an RBF SVM on the same residual windows as the CNN.

Features are the window itself, or its block means over `downsample` samples (a documented
downsampling: it keeps the level and slow shapes, it smooths spikes and periodic faults above
sample_rate / (2 x downsample)). Each feature is standardised on the training windows; classes are
weighted inversely to their frequency (class_weight="balanced"). The RBF fit grows as n^2, so at most
`max_train` training windows are used, drawn per class in proportion (seeded).

With `compress` (default), features are first scaled robustly (median / IQR, which the healthy windows
dominate) and passed through asinh before standardising: a short or open circuit sits tens of healthy
spreads away, and a plain standardisation would let those windows set the scale and squash normal,
bias, drift and spike together (on N1's physics residuals, C = 10: validation balanced accuracy 0.56
without it, 0.75 with it; normal recall 0.30 and 0.95).
"""

from __future__ import annotations

import numpy as np
from sklearn.pipeline import Pipeline, make_pipeline
from sklearn.preprocessing import FunctionTransformer, RobustScaler, StandardScaler
from sklearn.svm import SVC

from aerofdi.classifier.params import SVMParams


def svm_features(X: np.ndarray, downsample: int = 1) -> np.ndarray:
    """(n, 1, L) windows to (n, L // downsample) features: block means (trailing samples dropped)."""
    flat = np.asarray(X, np.float64).reshape(len(X), -1)
    if downsample == 1:
        return flat
    keep = flat.shape[1] // downsample * downsample
    return flat[:, :keep].reshape(len(X), -1, downsample).mean(axis=2)


def _capped(y: np.ndarray, cap: int, seed: int) -> np.ndarray:
    """Indices of at most `cap` windows, each class keeping its share (at least one window)."""
    if len(y) <= cap:
        return np.arange(len(y))
    rng = np.random.default_rng(seed)
    keep = []
    for c in np.unique(y):
        idx = np.flatnonzero(y == c)
        n = max(1, round(cap * len(idx) / len(y)))
        keep.append(rng.choice(idx, size=min(n, len(idx)), replace=False))
    return np.sort(np.concatenate(keep))


def fit_svm(X: np.ndarray, y: np.ndarray, params: SVMParams, seed: int = 0) -> Pipeline:
    """(Compress +) standardise + RBF SVC with balanced class weights, on at most max_train windows."""
    idx = _capped(np.asarray(y), params.max_train, seed)
    steps = [FunctionTransformer(svm_features, kw_args={"downsample": params.downsample})]
    if params.compress:
        steps += [RobustScaler(), FunctionTransformer(np.arcsinh)]
    steps += [StandardScaler(), SVC(kernel="rbf", C=params.C, gamma=params.gamma, class_weight="balanced")]
    model = make_pipeline(*steps)
    return model.fit(np.asarray(X)[idx], np.asarray(y)[idx])
