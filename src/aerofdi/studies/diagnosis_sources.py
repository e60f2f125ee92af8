"""The diagnosis study's residual sources on the pipeline's data: PGNN, the physics model alone, a data-only LSTM.

`pgnn` is data/residuals as the residual stage wrote it. `physics` compares the readings with the
linear model's phys_* columns (normalised like the predictor's output). `lstm_data` trains the
data-only LSTM with the pipeline's predictor params (only the variant changed) into the study's folder,
reused while its params and data are unchanged. All three are made by the residual stage's rule
(aerofdi.classifier.residuals), so injected faults, where there are any, are the same.
"""

from __future__ import annotations

import functools
import shutil
from pathlib import Path

import pandas as pd

from aerofdi import paths
from aerofdi.atomic import atomic_dir
from aerofdi.channels import physics_column
from aerofdi.config import SPLITS, Params
from aerofdi.studies.diagnosis import Source, digest


def _inputs() -> tuple[dict[str, pd.DataFrame], object]:
    """The processed splits with their physics predictions, and the scaler."""
    from aerofdi.data.normalise import Scaler
    from aerofdi.predictor.data import load_split

    scaler = Scaler.from_json(paths.SCALER)
    return {s: load_split(paths.PROCESSED, paths.PHYSICS, s, scaler) for s in SPLITS}, scaler


def physics_residuals(params: Params) -> dict[str, pd.DataFrame]:
    """Readings minus the linear model's predictions, every split."""
    from aerofdi.classifier.residuals import residual_frames

    frames, scaler = _inputs()
    return residual_frames(frames, frames, params, scaler, physics_column)[0]


def predictor_residuals(params: Params, model_dir: Path, fresh: bool = False) -> dict[str, pd.DataFrame]:
    """Readings minus the predictions of `params.predictor`, trained into `model_dir` unless it is there."""
    from aerofdi.classifier.residuals import residual_frames
    from aerofdi.physics.model_file import load_linear_model
    from aerofdi.predictor.model import load_predictor
    from aerofdi.predictor.predict import predict_recordings, prediction_column
    from aerofdi.predictor.train import CHECKPOINTS, HPARAMS, WEIGHTS, train_predictor

    frames, scaler = _inputs()
    if fresh or not (model_dir / WEIGHTS).exists():
        with atomic_dir(model_dir) as out:
            train_predictor(
                params.predictor,
                paths.PROCESSED,
                paths.PHYSICS,
                scaler,
                load_linear_model(paths.LINEAR_MODEL),
                out,
            )
            shutil.rmtree(out / CHECKPOINTS, ignore_errors=True)  # only for resuming a training
    module = load_predictor(model_dir / WEIGHTS, model_dir / HPARAMS)
    p = params.predictor.predict
    predicted = {
        s: predict_recordings(module, f, p.chunk, p.warmup, p.batch_chunks) for s, f in frames.items()
    }
    return residual_frames(frames, predicted, params, scaler, prediction_column)[0]


def project_sources(params: Params, work_dir: Path, fresh: bool = False) -> dict[str, Source]:
    """The sources, each keyed by the md5 of its data and the params that make it."""
    from aerofdi.tracking import input_md5

    md5 = input_md5(paths.RESIDUALS, paths.PROCESSED, paths.PHYSICS, paths.SCALER, paths.LINEAR_MODEL)
    made = (
        params.residuals.injection.model_dump(mode="json"),
        params.faults.model_dump(mode="json"),
        params.contract.model_dump(mode="json"),
    )
    data = digest(
        md5[paths.PROCESSED.as_posix()], md5[paths.PHYSICS.as_posix()], md5[paths.SCALER.as_posix()]
    )
    lstm = params.model_copy(
        update={"predictor": params.predictor.model_copy(update={"variant": "lstm_data"})}
    )
    lstm_key = digest(data, made, md5[paths.LINEAR_MODEL.as_posix()], lstm.predictor.model_dump(mode="json"))

    @functools.cache  # the reference windows and the filter bank read the same frames: once from disk
    def pgnn() -> dict[str, pd.DataFrame]:
        return {s: pd.read_parquet(paths.split_file(paths.RESIDUALS, s)) for s in SPLITS}

    def kalman() -> dict[str, pd.DataFrame]:
        """The readings with their inputs: what the filter bank runs on (it makes its own predictions)."""
        from aerofdi.classifier.kalman import join_inputs

        return {
            s: join_inputs(r, pd.read_parquet(paths.split_file(paths.PROCESSED, s)))
            for s, r in pgnn().items()
        }

    return {
        "pgnn": Source(pgnn, md5[paths.RESIDUALS.as_posix()]),
        "lstm_data": Source(
            lambda: predictor_residuals(lstm, work_dir / f"lstm_data-{lstm_key[:12]}", fresh), lstm_key
        ),
        "physics": Source(lambda: physics_residuals(params), digest(data, made)),
        "kalman": Source(
            kalman, digest(md5[paths.RESIDUALS.as_posix()], data, md5[paths.LINEAR_MODEL.as_posix()])
        ),
    }
