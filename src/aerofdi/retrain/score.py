"""A diagnoser scored on labelled recordings: its windows against their labels, per sensor.

Each model is run whole through its own `diagnose` (its own scaler, physics, predictor and CNNs) on the
recordings in physical units, so a champion and a challenger trained on different data are scored on the
same footing. A window counts where `diagnosis.windows.label_windows` gives it one label (it lies wholly
inside one fault interval of the sensor, or outside all of them); straddling windows do not count. The
drift-measurability rule of training is not applied (it needs a model's residual spread): both models
face the same early, still tiny drift windows.

The metrics are named as the pipeline names them, with the scored set in the split's place: a sensor's
is `cnn_N1/holdout/balanced_accuracy`, as the `classify` stage names `cnn_N1/test/balanced_accuracy` (here
over the diagnoser's windows of whole recordings, not the stage's residual windows; the stage itself never
scores the holdout), the mean over sensors `diagnoser/holdout/balanced_accuracy`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np
import pandas as pd

from aerofdi.channels import CLASSES, SENSORS, fault_column
from aerofdi.classifier.metrics import balanced_accuracy, confusion_matrix
from aerofdi.classifier.windows import CLASS_INDEX, label_windows

METRIC = "balanced_accuracy"


def sensor_metric(sensor: str, scored: str) -> str:
    """One sensor's balanced accuracy on a scored set, the classify stage's name for it."""
    return f"cnn_{sensor}/{scored}/{METRIC}"


def headline(scored: str) -> str:
    """The mean over sensors of their balanced accuracy on a scored set: the whole diagnoser's."""
    return f"diagnoser/{scored}/{METRIC}"


def metric_names(scored: str) -> list[str]:
    """The headline and every sensor's metric of a scored set, in that order."""
    return [headline(scored), *(sensor_metric(s, scored) for s in SENSORS)]


def window_truth(labels: np.ndarray, window: int, stride: int) -> pd.DataFrame:
    """Start and label of every window on the stride grid that has one label."""
    starts, names, _ = label_windows(np.asarray(labels, dtype=object), window, stride, stride)
    return pd.DataFrame({"start": starts, "label": names})


def recording_confusions(
    windows: pd.DataFrame, frame: pd.DataFrame, window: int, stride: int
) -> dict[str, np.ndarray]:
    """Per sensor, the confusion matrix of a diagnosis' windows against the recording's labels."""
    out = {}
    for sensor in SENSORS:
        truth = window_truth(frame[fault_column(sensor)].to_numpy(), window, stride)
        pairs = windows[windows["sensor"] == sensor].merge(truth, on="start")
        out[sensor] = confusion_matrix(
            pairs["label"].map(CLASS_INDEX), pairs["class"].map(CLASS_INDEX), len(CLASSES)
        )
    return out


def score(
    diagnoser,
    recordings: Iterable[tuple[str, pd.DataFrame]],
    scored: str,
    progress: Callable[[int], None] = lambda done: None,
) -> dict[str, float]:
    """The headline and each sensor's balanced accuracy over all windows of the `scored` set's recordings."""
    settings = diagnoser.settings
    total = {s: np.zeros((len(CLASSES), len(CLASSES)), np.int64) for s in SENSORS}
    for done, (name, frame) in enumerate(recordings, 1):
        windows = diagnoser.diagnose(frame, name=name).windows
        for sensor, cm in recording_confusions(windows, frame, settings.window, settings.stride).items():
            total[sensor] += cm
        progress(done)
    return metrics(total, scored)


def metrics(confusions: dict[str, np.ndarray], scored: str) -> dict[str, float]:
    """Balanced accuracy per sensor, and their mean over the sensors that had windows."""
    per_sensor = {sensor_metric(s, scored): balanced_accuracy(cm) for s, cm in confusions.items()}
    finite = [v for v in per_sensor.values() if np.isfinite(v)]
    return {headline(scored): float(np.mean(finite)) if finite else float("nan")} | per_sensor
