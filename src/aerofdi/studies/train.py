"""Stages `predictors@<variant>-<seed>-<size>` and `physics_train@<model>-<variant>-<seed>`: one training.

The pipeline's `train_predictor` on the pipeline's split, with only `variant`, `seed` and `train_samples`
changed, so the rows of a study differ by nothing else: on the pipeline's physics (the predictor study) or
on one of the physics study's linear models, `--model` (the physics study). It writes the stage's metrics, under
the stage's names, and the prediction of the example test recording; the training is an MLflow child run of
the study run, with its curve and metrics as `pgnn/...`. The weights are not kept.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import mlflow
import typer

from aerofdi import paths
from aerofdi.atomic import atomic_dir
from aerofdi.config import load_params
from aerofdi.data.normalise import Scaler
from aerofdi.physics.model_file import load_linear_model
from aerofdi.predictor.data import load_split
from aerofdi.predictor.model import HPARAMS, WEIGHTS, load_predictor
from aerofdi.predictor.params import PredictorParams
from aerofdi.predictor.plots import example_recording
from aerofdi.predictor.predict import predict_recordings
from aerofdi.predictor.train import train_predictor
from aerofdi.studies import layout
from aerofdi.studies.scores import write_outcome
from aerofdi.studies.threads import on_study_threads
from aerofdi.studies.tracking import child_run
from aerofdi.tracking import lightning_metrics_callback, log_sections

PREFIX = "pgnn"  # the train_predictor stage's metric prefix in MLflow


def main(
    variant: str = typer.Argument(..., help="Predictor variant (predictor.variant)."),
    seed: int = typer.Argument(..., help="Seed (predictor.seed)."),
    size: str = typer.Argument(..., help="Healthy training samples, or `full` for the whole training split."),
    model: str | None = typer.Option(None, help="Train on this linear model of the physics study."),
) -> None:
    params = load_params(paths.PARAMS)
    changed = {"variant": variant, "seed": seed, "train_samples": None if size == "full" else int(size)}
    setting = on_study_threads(PredictorParams.model_validate(params.predictor.model_dump() | changed))
    if model is None:
        study, physics_dir, model_file = "predictors", paths.PHYSICS, paths.LINEAR_MODEL
        out, tags = layout.predictor_run(variant, seed, size), {}
    else:
        study, physics_dir = "physics", layout.physics_model(model)
        model_file = physics_dir / paths.LINEAR_MODEL_FILE
        out, tags = layout.physics_run(model, variant, seed), {"aerofdi.physics_model": model}
    tags |= {"aerofdi.variant": variant, "aerofdi.seed": str(seed), "aerofdi.size": size}
    scaler = Scaler.from_json(paths.SCALER)
    example = example_recording(load_split(paths.PROCESSED, physics_dir, "test", scaler))
    with (
        child_run(study, params.tracking.experiment, out.name, tags),
        tempfile.TemporaryDirectory(prefix="aerofdi-study-") as work,
    ):
        log_sections({"predictor": setting})
        model_dir, checkpoints = Path(work) / "model", Path(work) / "checkpoints"
        metrics = train_predictor(
            setting,
            paths.PROCESSED,
            physics_dir,
            scaler,
            load_linear_model(model_file),
            model_dir,
            checkpoint_dir=checkpoints,
            callbacks=[lightning_metrics_callback(PREFIX)],
        )
        mlflow.log_metrics({f"{PREFIX}/{k}": v for k, v in metrics.items() if v == v})
        module = load_predictor(model_dir / WEIGHTS, model_dir / HPARAMS)
        p = setting.predict
        predicted = predict_recordings(module, example, p.chunk, p.warmup, p.batch_chunks)
    with atomic_dir(out) as folder:
        predicted.to_parquet(folder / layout.EXAMPLE, index=False)
        write_outcome(folder, {"variant": variant, "seed": seed, "size": size, "metrics": metrics})
    rmse = metrics.get("test/rmse_true_norm", float("nan"))
    print(f"{out.name}: test RMSE against the truth (normalised) {rmse:.4f}")


if __name__ == "__main__":
    typer.run(main)
