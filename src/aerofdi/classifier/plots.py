"""Figures of the diagnosis: the confusion matrix, the reliability diagram, and 2-D PCA / t-SNE maps of
residual windows."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from aerofdi.channels import CLASSES
from aerofdi.classifier.metrics import row_normalised
from aerofdi.figures import save_figure


def plot_confusion(cm: np.ndarray, path: str | Path, title: str = "", classes=CLASSES) -> Path:
    """Row-normalised colours with the counts written in each cell, saved as PNG."""
    cm = np.asarray(cm)
    shares = row_normalised(cm)
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    image = ax.imshow(shares, cmap="Blues", vmin=0, vmax=1)
    for i in range(len(cm)):
        for j in range(len(cm)):
            if cm[i, j]:
                ax.text(
                    j,
                    i,
                    f"{cm[i, j]}\n{shares[i, j]:.0%}",
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="white" if shares[i, j] > 0.5 else "black",
                )
    ax.set_xticks(range(len(classes)), classes, rotation=45, ha="right")
    ax.set_yticks(range(len(classes)), classes)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title)
    fig.colorbar(image, ax=ax, fraction=0.046, label="share of the true class")
    return save_figure(fig, path)


def plot_reliability(tables: dict[str, pd.DataFrame], path: str | Path, title: str = "") -> Path:
    """Accuracy against confidence per bin (`metrics.reliability`), one line per labelled table."""
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot([0, 1], [0, 1], color="0.6", lw=0.8, ls="--", label="calibrated")
    for label, table in tables.items():
        ax.plot(table["confidence"], table["accuracy"], marker="o", ms=3, label=label)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("confidence (top class probability)")
    ax.set_ylabel("accuracy")
    ax.set_title(title)
    ax.legend(loc="upper left", frameon=False)
    return save_figure(fig, path)


def _scatter(points: np.ndarray, y: np.ndarray, path: str | Path, title: str, classes) -> Path:
    fig, ax = plt.subplots(figsize=(6, 5))
    colours = plt.get_cmap("tab10")
    for i, name in enumerate(classes):
        mine = y == i
        if mine.any():
            ax.scatter(points[mine, 0], points[mine, 1], s=6, alpha=0.7, color=colours(i), label=name)
    ax.legend(markerscale=2, fontsize=7)
    ax.set_title(title)
    return save_figure(fig, path)


def _subsample(X: np.ndarray, y: np.ndarray, limit: int, seed: int):
    flat = np.asarray(X, float).reshape(len(X), -1)
    if len(flat) > limit:
        idx = np.sort(np.random.default_rng(seed).choice(len(flat), limit, replace=False))
        return flat[idx], np.asarray(y)[idx]
    return flat, np.asarray(y)


def plot_pca(X: np.ndarray, y: np.ndarray, path: str | Path, title: str = "PCA", seed: int = 0) -> Path:
    """First two principal components of the windows, coloured by class."""
    from sklearn.decomposition import PCA  # here: the classify stages draw no map (1.6 s of their start)

    flat, y = _subsample(X, y, 5000, seed)
    return _scatter(PCA(n_components=2, random_state=seed).fit_transform(flat), y, path, title, CLASSES)


def plot_tsne(
    X: np.ndarray,
    y: np.ndarray,
    path: str | Path,
    title: str = "t-SNE",
    max_points: int = 2000,
    seed: int = 0,
) -> Path:
    """2-D t-SNE of at most `max_points` windows (seeded subsample), coloured by class.

    OpenMP is held to one thread: on a loaded 2-core machine the Barnes-Hut threads spin, and
    30 points took 32 s instead of 0.1 s; 2000 windows of 500 take about 17 s on one thread.
    """
    from sklearn.manifold import TSNE
    from threadpoolctl import threadpool_limits

    flat, y = _subsample(X, y, max_points, seed)
    perplexity = min(30.0, max(2.0, (len(flat) - 1) / 3))
    with threadpool_limits(1, user_api="openmp"):
        points = TSNE(n_components=2, perplexity=perplexity, init="pca", random_state=seed).fit_transform(
            flat
        )
    return _scatter(points, y, path, title, CLASSES)
