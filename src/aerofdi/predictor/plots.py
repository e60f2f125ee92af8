"""Figures of the predictor: predicted against measured signals (the paper's Fig. 10), RMSE by training size."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd

from aerofdi.channels import SENSORS, healthy_mask, prediction_column, true_column
from aerofdi.data.normalise import Scaler
from aerofdi.figures import save_figure

UNITS = {"N1": "rpm", "N2": "rpm", "P31": "kPa", "P6": "kPa", "T25": "K", "PH": "kPa"}


def example_recording(frame: pd.DataFrame) -> pd.DataFrame:
    """The fully healthy recording with the widest fuel range (else any): the predicted-vs-measured figure's."""
    healthy = pd.Series(healthy_mask(frame)).groupby(frame["recording"].to_numpy()).all()
    candidates = frame[frame["recording"].isin(healthy[healthy].index)] if healthy.any() else frame
    chosen = candidates.groupby("recording")["LM"].std().idxmax()
    return frame[frame["recording"] == chosen].reset_index(drop=True)


def plot_predictions(
    frame: pd.DataFrame,
    predictions: Mapping[str, pd.DataFrame],
    scaler: Scaler,
    path: str | Path,
    title: str = "",
) -> Path:
    """One panel per sensor: reading, noise-free truth (when known) and each named prediction, physical units.

    `frame` is one recording in normalised units (predictor.data.load_split); each prediction frame has
    its pred_* columns row-aligned with it.
    """
    time = frame["time"].to_numpy()
    measured = scaler.to_physical(frame)
    predictions = {name: scaler.to_physical(predicted) for name, predicted in predictions.items()}
    fig, axes = plt.subplots(len(SENSORS), 1, figsize=(10, 12), sharex=True)
    for ax, s in zip(axes, SENSORS):
        ax.plot(time, measured[s], color="0.6", lw=0.8, label="measured")
        if true_column(s) in measured and measured[true_column(s)].notna().all():
            ax.plot(time, measured[true_column(s)], color="k", lw=0.8, ls=":", label="truth")
        for name, predicted in predictions.items():
            ax.plot(time, predicted[prediction_column(s)], lw=1.0, label=name)
        ax.set_ylabel(f"{s} [{UNITS[s]}]")
    axes[0].legend(fontsize=7, ncol=4, loc="upper left")
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title(title)
    return save_figure(fig, path)


def plot_size_curve(
    summary: Mapping, samples: Mapping[str, float], path: str | Path, metric: str = "test_rmse_true_mean"
) -> Path:
    """`metric` (mean ± std over seeds) against healthy training samples, one line per variant."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    sizes = sorted((n, size) for size, n in samples.items() if n)
    variants = sorted({v for size in summary.values() for v in size})
    for variant in variants:
        points = [
            (n, summary[size][variant][metric])
            for n, size in sizes
            if variant in summary.get(size, {}) and metric in summary[size][variant]
        ]
        if not points:
            continue
        n, values = zip(*points)
        ax.errorbar(
            n,
            [v["mean"] for v in values],
            yerr=[v["std"] for v in values],
            marker="o",
            capsize=3,
            label=variant,
            ls="--" if variant == "physics" else "-",
        )
    ax.set_xscale("log")
    ax.set_xlabel("healthy training samples")
    ax.set_ylabel(metric.replace("_", " "))
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return save_figure(fig, path)
