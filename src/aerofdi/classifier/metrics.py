"""Classification metrics (the paper's Eq. 18), pure functions over a confusion matrix.

Rows of a confusion matrix are the truth, columns the prediction, both in CLASSES order. A ratio whose
denominator is 0 is NaN (a precision of a class never predicted); F1 is 2TP / (2TP + FP + FN), which
is defined whenever the class occurs in the truth or the prediction. Macro averages and the balanced
accuracy run over the classes present in the truth, ignoring NaN.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from aerofdi.channels import CLASSES


def confusion_matrix(y_true, y_pred, n_classes: int = len(CLASSES)) -> np.ndarray:
    """Counts (n_classes, n_classes): row = true class, column = predicted class."""
    y_true, y_pred = np.asarray(y_true, int), np.asarray(y_pred, int)
    if y_true.shape != y_pred.shape:
        raise ValueError(f"{y_true.shape} true labels but {y_pred.shape} predictions")
    cm = np.zeros((n_classes, n_classes), np.int64)
    np.add.at(cm, (y_true, y_pred), 1)
    return cm


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    num, den = np.asarray(num, float), np.asarray(den, float)
    return np.divide(num, den, out=np.full(num.shape, np.nan), where=den > 0)


def per_class(cm: np.ndarray, classes=CLASSES) -> pd.DataFrame:
    """Per class: precision, recall, F1, accuracy, specificity (one-vs-rest) and support."""
    cm = np.asarray(cm, float)
    tp = np.diag(cm)
    fn = cm.sum(axis=1) - tp
    fp = cm.sum(axis=0) - tp
    tn = cm.sum() - tp - fn - fp
    return pd.DataFrame(
        {
            "precision": _ratio(tp, tp + fp),
            "recall": _ratio(tp, tp + fn),
            "f1": _ratio(2 * tp, 2 * tp + fp + fn),
            "accuracy": _ratio(tp + tn, cm.sum() * np.ones_like(tp)),
            "specificity": _ratio(tn, tn + fp),
            "support": (tp + fn).astype(int),
        },
        index=list(classes),
    )


def total_accuracy(cm: np.ndarray) -> float:
    """Share of all windows classified correctly."""
    cm = np.asarray(cm)
    return float(np.trace(cm) / cm.sum()) if cm.sum() else float("nan")


def balanced_accuracy(cm: np.ndarray) -> float:
    """Mean of the per-class recalls over the classes present in the truth."""
    cm = np.asarray(cm)
    present = cm.sum(axis=1) > 0
    if not present.any():
        return float("nan")
    return float(np.mean(np.diag(cm)[present] / cm.sum(axis=1)[present]))


def macro_averages(cm: np.ndarray) -> dict[str, float]:
    """Unweighted means of precision, recall, F1 and specificity over the classes in the truth."""
    table = per_class(cm, range(len(cm)))
    present = table["support"] > 0
    return {
        f"macro_{m}": float(np.nanmean(table.loc[present, m])) if present.any() else float("nan")
        for m in ("precision", "recall", "f1", "specificity")
    }


def row_normalised(cm: np.ndarray) -> np.ndarray:
    """Each true class's row as shares of its windows (a row without windows stays 0)."""
    cm = np.asarray(cm, float)
    rows = cm.sum(axis=1, keepdims=True)
    return np.divide(cm, rows, out=np.zeros_like(cm), where=rows > 0)


def main_confusions(cm: np.ndarray, top: int = 3, classes=CLASSES) -> list[tuple[str, str, int]]:
    """The largest off-diagonal cells: (true class, predicted class, count), largest first."""
    off = np.asarray(cm).copy()
    np.fill_diagonal(off, 0)
    order = np.argsort(-off, axis=None, kind="stable")[:top]  # ties: by true, then predicted class
    cells = [np.unravel_index(i, off.shape) for i in order]
    return [(classes[i], classes[j], int(off[i, j])) for i, j in cells if off[i, j] > 0]


def metrics_dict(cm: np.ndarray, prefix: str) -> dict[str, float]:
    """Flat, stable metric names for MLflow/DVC: `{prefix}/total_accuracy`, `{prefix}/recall_bias`, ..."""
    out = {
        f"{prefix}/total_accuracy": total_accuracy(cm),
        f"{prefix}/balanced_accuracy": balanced_accuracy(cm),
    }
    out |= {f"{prefix}/{k}": v for k, v in macro_averages(cm).items()}
    table = per_class(cm)
    for name, row in table.iterrows():
        for metric in ("precision", "recall", "f1", "accuracy", "specificity"):
            out[f"{prefix}/{metric}_{name}"] = float(row[metric])
    return out


def confidence_bins(confidence: np.ndarray, correct: np.ndarray, bins: int = 15) -> pd.DataFrame:
    """Outcomes binned by their stated confidence in equal-width bins (a confidence of 1 in the top one):
    per bin its count, mean confidence and accuracy. Empty bins are left out."""
    confidence = np.asarray(confidence, float)
    which = np.minimum((confidence * bins).astype(int), bins - 1)
    table = pd.DataFrame({"bin": which, "confidence": confidence, "accuracy": np.asarray(correct, float)})
    out = table.groupby("bin").agg(
        count=("confidence", "size"), confidence=("confidence", "mean"), accuracy=("accuracy", "mean")
    )
    return out.reset_index()


def calibration_gap(table: pd.DataFrame) -> float:
    """The count-weighted mean gap between confidence and accuracy over `confidence_bins`; NaN if none."""
    if table.empty:
        return float("nan")
    gap = (table["confidence"] - table["accuracy"]).abs()
    return float((gap * table["count"]).sum() / table["count"].sum())


def reliability(y_true: np.ndarray, probabilities: np.ndarray, bins: int = 15) -> pd.DataFrame:
    """Windows binned by confidence (the top class's probability): per bin its count, mean confidence
    and accuracy. Empty bins are left out."""
    correct = probabilities.argmax(axis=1) == np.asarray(y_true)
    return confidence_bins(probabilities.max(axis=1), correct, bins).rename(columns={"count": "windows"})


def expected_calibration_error(y_true: np.ndarray, probabilities: np.ndarray, bins: int = 15) -> float:
    """The windows' mean gap between confidence and accuracy, bin by bin (Naeini et al. 2015); NaN if none."""
    correct = probabilities.argmax(axis=1) == np.asarray(y_true)
    return calibration_gap(confidence_bins(probabilities.max(axis=1), correct, bins))
