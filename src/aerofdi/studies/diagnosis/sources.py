"""Stage `diagnosis_windows@<source>`: one residual source's windows of every sensor.

`pgnn` is data/residuals as the residual stage wrote it: the reference, whose windows every row is scored
on. `physics` compares the readings with the linear model's phys_* columns (normalised as the predictor's
output is). `lstm_data` trains the data-only LSTM with the pipeline's predictor params (only the variant
changed) and compares with its predictions. All three follow the residual stage's rule
(aerofdi.classifier.residuals), so injected faults, where there are any, are the same; the windows are cut
where the reference's are.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import pandas as pd
import typer

from aerofdi import paths
from aerofdi.atomic import atomic_dir
from aerofdi.channels import SENSORS, physics_column
from aerofdi.classifier.residuals import residual_frames
from aerofdi.config import SPLITS, load_params
from aerofdi.data.normalise import Scaler
from aerofdi.predictor.data import load_split
from aerofdi.predictor.params import PredictorParams
from aerofdi.studies import layout
from aerofdi.studies.diagnosis.windows import cut_windows, reference_windows, save_windows
from aerofdi.studies.params import REFERENCE, Source
from aerofdi.studies.threads import on_study_threads


def lstm_predictions(frames: dict[str, pd.DataFrame], scaler: Scaler, predictor: PredictorParams) -> dict:
    """The data-only LSTM, trained with the pipeline's predictor settings, on every split."""
    from aerofdi.physics.model_file import load_linear_model
    from aerofdi.predictor.model import HPARAMS, WEIGHTS, load_predictor
    from aerofdi.predictor.predict import predict_recordings
    from aerofdi.predictor.train import train_predictor

    lstm = on_study_threads(PredictorParams.model_validate(predictor.model_dump() | {"variant": "lstm_data"}))
    with tempfile.TemporaryDirectory(prefix="aerofdi-study-lstm-") as work:
        model, checkpoints = Path(work) / "model", Path(work) / "checkpoints"
        linear_model = load_linear_model(paths.LINEAR_MODEL)
        train_predictor(
            lstm, paths.PROCESSED, paths.PHYSICS, scaler, linear_model, model, checkpoint_dir=checkpoints
        )
        module = load_predictor(model / WEIGHTS, model / HPARAMS)
    p = lstm.predict
    return {s: predict_recordings(module, f, p.chunk, p.warmup, p.batch_chunks) for s, f in frames.items()}


def source_residuals(source: Source, params) -> dict[str, pd.DataFrame]:
    """The residual frames of every split of a source other than the reference."""
    from aerofdi.channels import prediction_column

    scaler = Scaler.from_json(paths.SCALER)
    frames = {s: load_split(paths.PROCESSED, paths.PHYSICS, s, scaler) for s in SPLITS}
    if source == "physics":
        predicted, column = frames, physics_column
    else:
        predicted, column = lstm_predictions(frames, scaler, params.predictor), prediction_column
    r = params.residuals
    return residual_frames(
        frames, predicted, r.injection, r.baseline, r.window, params.faults, params.contract, scaler, column
    )[0]


def main(source: str) -> None:
    if source not in Source.__args__:
        raise typer.BadParameter(f"{source!r}: one of {', '.join(Source.__args__)}")
    params = load_params(paths.PARAMS)
    reference = {s: pd.read_parquet(paths.split_file(paths.RESIDUALS, s)) for s in SPLITS}
    frames = reference if source == REFERENCE else source_residuals(source, params)
    with atomic_dir(layout.windows_dir(source)) as out:
        for sensor in SENSORS:
            context = params.classifier.cnn.context
            like = reference_windows(reference, sensor, params.residuals, context)
            windows = {split: cut_windows(frames[split], sensor, w, context) for split, w in like.items()}
            save_windows(windows, out / sensor)
            print(f"diagnosis_windows: {source} {sensor}, {sum(len(w.y) for w in windows.values())} windows")


if __name__ == "__main__":
    typer.run(main)
