"""One row of the diagnosis study on one sensor: fit its method on the training windows, score every split.

The outcome (confusion matrix, normal windows and false alarms per recording context, fit and predict
seconds) is what the report aggregates. A detector (`kf_bank`) says fault or not: a fault window it calls
any fault counts as right (`detector_calls`), so its rows have the classifiers' shape.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from aerofdi.atomic import atomic_write_text
from aerofdi.channels import CLASSES, NORMAL
from aerofdi.classifier.augment import augment_signs, sign_symmetric
from aerofdi.classifier.metrics import confusion_matrix
from aerofdi.classifier.windows import Windows
from aerofdi.studies import layout
from aerofdi.studies.diagnosis.windows import load_windows

SCORED = ("val", "test", "holdout")
CONTEXTS = (
    "healthy",
    "spillover",
)  # a normal window's recording: no fault at all / a fault on another sensor
NORMAL_INDEX = CLASSES.index(NORMAL)
ANY_FAULT = next(i for i, c in enumerate(CLASSES) if c != NORMAL)  # a detector's call: some fault


@dataclass(frozen=True)
class Method:
    """fit(windows by split) -> model; predict(model, windows, split) -> class index per window of the split."""

    fit: Callable[[Mapping[str, Windows]], object]
    predict: Callable[[object, Windows, str], np.ndarray]
    detector: bool = False


def detector_calls(y: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """A detector's calls as classes: a fault window called any fault counts as its own class."""
    y, predicted = np.asarray(y), np.asarray(predicted)
    return np.where((y != NORMAL_INDEX) & (predicted != NORMAL_INDEX), y, predicted)


def score_split(windows: Windows, predicted: np.ndarray) -> dict:
    """The confusion matrix, and the normal windows and false alarms per recording context."""
    normal = windows.y == NORMAL_INDEX
    context = windows.table["context"].to_numpy(str)
    alarms = normal & (np.asarray(predicted) != NORMAL_INDEX)
    return {
        "confusion": confusion_matrix(windows.y, predicted, len(CLASSES)).tolist(),
        "normal_windows": {c: int((normal & (context == c)).sum()) for c in CONTEXTS},
        "false_alarms": {c: int((alarms & (context == c)).sum()) for c in CONTEXTS},
    }


def mirrored(train: Windows) -> Windows:
    """The training windows with their negated copies (not short/open circuit): classifier.augment_signs."""
    X, y = augment_signs(train.X, train.y)
    table = pd.concat([train.table, train.table[sign_symmetric(train.y)]], ignore_index=True)
    return replace(train, X=X, y=y, table=table)


def evaluate(method: Method, windows: Mapping[str, Windows], augment: bool = False) -> dict:
    """Fit on the training windows (mirrored if `augment`, never for a detector), score every split that
    has windows: an empty one (a rig folder without holdout/) is left out of the outcome, not scored 0."""
    if augment and not method.detector:
        windows = {**windows, "train": mirrored(windows["train"])}
    started = time.perf_counter()
    model = method.fit(windows)
    fit_time = time.perf_counter() - started
    splits, predict_time = {}, 0.0
    for split in (s for s in SCORED if len(windows[s].y)):
        started = time.perf_counter()
        predicted = method.predict(model, windows[split], split)
        predict_time += time.perf_counter() - started
        if method.detector:
            predicted = detector_calls(windows[split].y, predicted)
        splits[split] = score_split(windows[split], predicted) | {"windows": len(predicted)}
    return {"fit_time_s": fit_time, "predict_time_s": predict_time, "splits": splits}


def run_row(row: str, source: str, sensor: str, method: Method, augment: bool = False) -> dict:
    """A stage's work: the row on one sensor's windows of `source`, written where the report reads it."""
    windows = load_windows(layout.windows_dir(source) / sensor)
    outcome = {"row": row, "sensor": sensor} | evaluate(method, windows, augment)
    atomic_write_text(layout.outcome_file(row, sensor), json.dumps(outcome, indent=1) + "\n")
    test = outcome["splits"].get("test", {"windows": 0})
    print(f"{row} {sensor}: {test['windows']} test windows, fitted in {outcome['fit_time_s']:.1f} s")
    return outcome
