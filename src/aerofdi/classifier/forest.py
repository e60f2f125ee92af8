"""The random-forest reference diagnoser (PGNN-RF, physics-RF): a forest on the handcrafted window features.

Apart from `classifier.features` so that the CNN, which computes the same features in its forward pass,
loads without scikit-learn.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.ensemble import RandomForestClassifier
from sklearn.pipeline import Pipeline, make_pipeline

from aerofdi.channels import SAMPLE_RATE_HZ
from aerofdi.classifier.features import healthy_scales, window_features
from aerofdi.classifier.params import RFParams


class WindowFeatures(TransformerMixin, BaseEstimator):
    """window_features with the spread and noise measured on the normal training windows at fit."""

    def __init__(self, k: float = 3.0, sample_rate: float = SAMPLE_RATE_HZ):
        self.k = k
        self.sample_rate = sample_rate

    def fit(self, X, y=None):
        self.spread_, self.noise_ = healthy_scales(X, y)
        return self

    def transform(self, X):
        return window_features(X, self.spread_, self.noise_, self.k, self.sample_rate)


def fit_rf(X: np.ndarray, y: np.ndarray, params: RFParams, outlier_k: float, seed: int = 0) -> Pipeline:
    """Features + a random forest with balanced class weights, on one core, seeded."""
    forest = RandomForestClassifier(
        n_estimators=params.n_estimators,
        max_depth=params.max_depth,
        min_samples_leaf=params.min_samples_leaf,
        class_weight="balanced",
        n_jobs=1,
        random_state=seed,
    )
    return make_pipeline(WindowFeatures(outlier_k), forest).fit(np.asarray(X), np.asarray(y))
