"""A diagnoser scored on labelled recordings as an operator meets it, and its windows against their labels.

The gate decides on the operator's scores: events (every labelled fault) detected and isolated, and false
alarms per healthy sensor-hour, matched as the benchmark matches them (`benchmark.scoring`), with a
per-recording table of their counts for the gate's paired bootstrap. The windows' balanced accuracy per
sensor is shown beside them.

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
from dataclasses import dataclass

import numpy as np
import pandas as pd

from aerofdi.channels import CLASSES, SENSORS, fault_column
from aerofdi.classifier.metrics import balanced_accuracy, confusion_matrix
from aerofdi.classifier.windows import CLASS_INDEX, label_windows

METRIC = "balanced_accuracy"
ISOLATION, DETECTION, FALSE_ALARMS = "isolation", "detection", "false_alarms_per_sensor_hour"
COUNTS = ["events", "detected", "isolated", "alarms", "hours"]  # per recording, for the paired bootstrap


def operator_metric(metric: str, scored: str) -> str:
    """An operator-level score of the whole diagnoser on a scored set (`diagnoser/holdout/isolation`)."""
    return f"diagnoser/{scored}/{metric}"


@dataclass(frozen=True)
class SetScores:
    """A diagnoser's scores on one set, and the per-recording counts behind its operator-level ones."""

    metrics: dict[str, float]
    counts: pd.DataFrame  # indexed by recording: COUNTS


def sensor_metric(sensor: str, scored: str) -> str:
    """One sensor's balanced accuracy on a scored set, the classify stage's name for it."""
    return f"cnn_{sensor}/{scored}/{METRIC}"


def headline(scored: str) -> str:
    """The mean over sensors of their balanced accuracy on a scored set: the whole diagnoser's."""
    return f"diagnoser/{scored}/{METRIC}"


def metric_names(scored: str) -> list[str]:
    """The operator-level scores, the windows' headline and every sensor's, of a scored set, in that order."""
    operator = [operator_metric(m, scored) for m in (ISOLATION, DETECTION, FALSE_ALARMS)]
    return [*operator, headline(scored), *(sensor_metric(s, scored) for s in SENSORS)]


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
) -> SetScores:
    """The operator-level scores over the `scored` set's recordings, and the windows' balanced accuracy:
    the headline and each sensor's. Each recording is diagnosed with its clock from 0, as a rig file."""
    settings = diagnoser.settings
    total = {s: np.zeros((len(CLASSES), len(CLASSES)), np.int64) for s in SENSORS}
    clocked, intervals = {}, []
    for done, (name, frame) in enumerate(recordings, 1):
        frame = frame.assign(time=frame["time"] - frame["time"].iat[0])
        diagnosis = diagnoser.diagnose(frame, name=name)
        for sensor, cm in recording_confusions(
            diagnosis.windows, frame, settings.window, settings.stride
        ).items():
            total[sensor] += cm
        clocked[name] = frame
        intervals.append(diagnosis.intervals.assign(recording=name))
        progress(done)
    counts = recording_counts(clocked, intervals)
    return SetScores(operator_metrics(counts, scored) | metrics(total, scored), counts)


def recording_counts(recordings: dict[str, pd.DataFrame], intervals: list[pd.DataFrame]) -> pd.DataFrame:
    """Per recording: its labelled events, those detected and isolated, false alarms, healthy sensor-hours."""
    from aerofdi.benchmark.scoring import false_alarms, healthy_hours, labelled_truth, match_events

    if not recordings:
        return pd.DataFrame(columns=COUNTS, index=pd.Index([], name="recording"), dtype=float)
    truth, durations = labelled_truth(recordings)
    reported = pd.concat(intervals, ignore_index=True)
    events = match_events(truth, reported)
    counts = pd.DataFrame(
        {
            "events": events.groupby("recording").size(),
            "detected": events.groupby("recording")["detected"].sum(),
            "isolated": events.groupby("recording")["isolated"].sum(),
            "alarms": false_alarms(truth, reported).groupby("recording").size(),
            "hours": healthy_hours(truth, durations).groupby("recording")["hours"].sum(),
        }
    )
    return counts.reindex(pd.Index(list(recordings), name="recording")).fillna(0.0)[COUNTS].astype(float)


def operator_metrics(counts: pd.DataFrame, scored: str) -> dict[str, float]:
    """Isolation and detection over all events, false alarms over all healthy sensor-hours (NaN: none)."""
    total = counts.sum()
    with np.errstate(invalid="ignore", divide="ignore"):
        values = {
            ISOLATION: np.float64(total["isolated"]) / total["events"],
            DETECTION: np.float64(total["detected"]) / total["events"],
            FALSE_ALARMS: np.float64(total["alarms"]) / total["hours"],
            "events": total["events"],
            "healthy_sensor_hours": total["hours"],
        }
    return {operator_metric(k, scored): float(v) for k, v in values.items()}


def metrics(confusions: dict[str, np.ndarray], scored: str) -> dict[str, float]:
    """Balanced accuracy per sensor, and their mean over the sensors that had windows."""
    per_sensor = {sensor_metric(s, scored): balanced_accuracy(cm) for s, cm in confusions.items()}
    finite = [v for v in per_sensor.values() if np.isfinite(v)]
    return {headline(scored): float(np.mean(finite)) if finite else float("nan")} | per_sensor
