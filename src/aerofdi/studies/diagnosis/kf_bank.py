"""Stage `diagnosis_kf_bank@<sensor>`: the Kalman filter bank (`studies.kalman`) on the pipeline's linear model.

It runs on the readings and inputs (it makes its own predictions) and is scored on the reference windows,
as a detector: a flagged window (left-out innovation past its threshold, sensor isolated) is a fault call.
Thresholds come from pre-fault training windows half a window apart.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import typer

from aerofdi import paths
from aerofdi.classifier.kalman import bank_statistics, fit_bank, join_inputs, score_windows
from aerofdi.config import SPLITS, load_params
from aerofdi.data.normalise import Scaler
from aerofdi.physics.model_file import load_linear_model
from aerofdi.studies.diagnosis.evaluate import ANY_FAULT, NORMAL_INDEX, Method, run_row
from aerofdi.studies.params import DETECTOR, REFERENCE


def main(sensor: str) -> None:
    params = load_params(paths.PARAMS)
    kalman = params.studies.kalman
    frames = {
        s: join_inputs(
            pd.read_parquet(paths.split_file(paths.RESIDUALS, s)),
            pd.read_parquet(paths.split_file(paths.PROCESSED, s)),
        )
        for s in SPLITS
    }
    model, scaler = load_linear_model(paths.LINEAR_MODEL), Scaler.from_json(paths.SCALER)

    def fit(windows):
        length = windows["train"].X.shape[-1]
        return fit_bank(frames["train"], model, scaler, length, max(1, length // 2), kalman)

    def predict(fitted, windows, split: str) -> np.ndarray:
        frame = frames[split]
        stats = bank_statistics(fitted.bank, frame)
        flagged, _, _ = score_windows(fitted, stats, frame, windows.table, sensor, windows.X.shape[-1])
        return np.where(flagged, ANY_FAULT, NORMAL_INDEX)

    run_row(DETECTOR, REFERENCE, sensor, Method(fit, predict, detector=True))


if __name__ == "__main__":
    typer.run(main)
