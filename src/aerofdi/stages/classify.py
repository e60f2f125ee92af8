"""Stage `classify@<sensor>`: train one sensor's CNN on its residual windows and score validation and test.

The frozen holdout is neither scored nor logged here: it is kept for the retraining gate, which judges
whole recordings, so that no choice made while looking at training runs can lean on it.
"""

from __future__ import annotations

import json
import sys

import mlflow
import numpy as np
import pandas as pd
from scipy.special import softmax

from aerofdi import paths
from aerofdi.channels import CLASSES, SENSORS
from aerofdi.classifier.augment import augment_signs
from aerofdi.classifier.cnn import predict_cnn
from aerofdi.classifier.metrics import (
    confusion_matrix,
    expected_calibration_error,
    main_confusions,
    metrics_dict,
    reliability,
)
from aerofdi.classifier.plots import plot_confusion, plot_reliability
from aerofdi.classifier.training import train_cnn
from aerofdi.classifier.windows import class_counts, healthy_spread, sensor_windows
from aerofdi.config import load_params
from aerofdi.stages import atomic_dir, log_metrics, run, tracked, write_json
from aerofdi.tracking import log_headline, log_model_folder

SCORED = ("val", "test")
READ = ("train", *SCORED)  # the splits the stage reads: never the holdout


def main(sensor: str) -> None:
    if sensor not in SENSORS:
        raise ValueError(f"unknown sensor {sensor!r}: one of {', '.join(SENSORS)}")
    params = load_params(paths.PARAMS)
    frames = {s: pd.read_parquet(paths.split_file(paths.RESIDUALS, s)) for s in READ}
    spread = healthy_spread(frames["train"], sensor, params.residuals)
    context = params.classifier.cnn.context
    windows = {s: sensor_windows(frames[s], sensor, params.residuals, spread, context) for s in READ}
    stage = f"cnn_{sensor}"
    sections = {"residuals": params.residuals, "classifier": params.classifier}
    with tracked(stage, sections, [paths.RESIDUALS], params.tracking.experiment):
        X, y = windows["train"].X, windows["train"].y
        if params.classifier.augment_signs:
            X, y = augment_signs(X, y)
        with atomic_dir(paths.cnn_dir(sensor)) as out:
            net, history = train_cnn(X, y, windows["val"].X, windows["val"].y, params.classifier, out)
        model_id = log_model_folder(paths.cnn_dir(sensor), stage, "cnn")
        report = {"healthy_spread": spread, "best_step": history["best_step"], "class_balance": {}}
        # The time goes to MLflow only: a DVC output with it would change on every identical run.
        log_metrics({f"{stage}/train/time_s": history["train_time_s"]})
        for check in history["checks"]:  # training curves, the optimiser step as the step
            curve = {f"{stage}/{k}": v for k, v in check.items() if k != "step" and v is not None}
            log_metrics(curve, step=check["step"])
        for split in READ:
            report["class_balance"][split] = class_counts(windows[split].y) | windows[split].excluded
        with atomic_dir(paths.FIGURES / stage) as figure_dir:
            metrics, report["confusions"], plot_rows = score(net, windows, sensor, figure_dir)
            (figure_dir / "report.json").write_text(json.dumps(report | {"metrics": metrics}, indent=1))
        mlflow.log_artifacts(str(paths.FIGURES / stage), artifact_path="figures")
        # At the last step: the kept model's val/balanced_accuracy is then the run's, not the last check's.
        log_metrics(metrics, step=history["steps"], model_id=model_id)
        log_headline(metrics)
    write_json(paths.METRICS / f"{stage}.json", _headline(stage, metrics))
    paths.PLOTS.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(plot_rows, columns=["actual", "predicted"]).to_csv(
        paths.PLOTS / f"{stage}_confusion.csv", index=False
    )
    pd.DataFrame(history["checks"]).to_csv(paths.PLOTS / f"{stage}_training.csv", index=False)
    best = metrics.get(f"{stage}/test/balanced_accuracy", np.nan)
    print(f"classify: {sensor} test balanced accuracy {best:.3f}, trained in {history['train_time_s']:.0f} s")


def score(net, windows: dict, sensor: str, figure_dir) -> tuple[dict, dict, list[dict]]:
    """Metrics, confusion matrices and plots of validation and test; test windows as (actual, predicted)."""
    stage = f"cnn_{sensor}"
    metrics, confusions, plot_rows = {}, {}, []
    for split in SCORED:
        w = windows[split]
        if not len(w.y):
            continue
        predicted, p = predict_cnn(net, w.X)
        cm = confusion_matrix(w.y, predicted, len(CLASSES))
        metrics |= metrics_dict(cm, f"{stage}/{split}")
        raw = softmax(np.log(np.maximum(p, 1e-30)) * float(net.temperature), axis=1)  # at temperature 1
        metrics[f"{stage}/{split}/ece"] = expected_calibration_error(w.y, p)
        metrics[f"{stage}/{split}/ece_uncalibrated"] = expected_calibration_error(w.y, raw)
        confusions[split] = {"matrix": cm.tolist(), "main": main_confusions(cm)}
        plot_confusion(cm, figure_dir / f"confusion_{split}.png", f"{sensor} CNN, {split}")
        if split == "test":
            tables = {
                "temperature 1": reliability(w.y, raw),
                f"calibrated ({float(net.temperature):.2f})": reliability(w.y, p),
            }
            plot_reliability(tables, figure_dir / "reliability_test.png", f"{sensor} CNN, test windows")
            plot_rows = [{"actual": CLASSES[a], "predicted": CLASSES[c]} for a, c in zip(w.y, predicted)]
    return metrics, confusions, plot_rows


def _headline(stage: str, metrics: dict) -> dict:
    """The figures `dvc metrics show` and `dvc exp show` put in columns."""
    keep = ("balanced_accuracy", "total_accuracy", "recall_normal", "ece")
    return {k: v for k, v in metrics.items() if k.rsplit("/", 1)[-1] in keep}


if __name__ == "__main__":
    run("classify", lambda: main(sys.argv[1]), (ValueError,))
