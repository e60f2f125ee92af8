"""Stage `train_predictor`: the physics-guided predictor (or a baseline variant) on the healthy training split."""

from __future__ import annotations

import mlflow

from aerofdi import paths
from aerofdi.config import load_params
from aerofdi.data.normalise import Scaler
from aerofdi.physics.linear_model import LinearModelError
from aerofdi.physics.model_file import load_linear_model
from aerofdi.predictor.data import load_split
from aerofdi.predictor.loss import PriorError
from aerofdi.predictor.metrics import physics_rmse_metrics
from aerofdi.predictor.params import trained_sections
from aerofdi.predictor.train import EVAL_SPLITS, TIMINGS, train_predictor
from aerofdi.stages import atomic_dir, log_metrics, run, tracked, write_json
from aerofdi.tracking import lightning_metrics_callback, log_headline, log_model_folder

PREFIX = "pgnn"
REFERENCE = "physics"  # the linear model alone, scored on the same samples: physics/test/rmse_true_norm

FIGURES = paths.FIGURES / "predictor"


def plot_test_recording(params, scaler: Scaler, test, path) -> None:
    """The trained predictor and the physics model on one healthy test recording (the paper's Fig. 10)."""
    from aerofdi.predictor.metrics import physics_predictions
    from aerofdi.predictor.model import HPARAMS, WEIGHTS, load_predictor
    from aerofdi.predictor.plots import example_recording, plot_predictions
    from aerofdi.predictor.predict import predict_recordings

    frame = example_recording(test)
    module = load_predictor(paths.PREDICTOR / WEIGHTS, paths.PREDICTOR / HPARAMS)
    p = params.predictor.predict
    predicted = predict_recordings(module, frame, p.chunk, p.warmup, p.batch_chunks)
    physics = physics_predictions(frame)
    name = frame["recording"].iloc[0]
    plot_predictions(
        frame,
        {"physics": physics, params.predictor.variant: predicted},
        scaler,
        path,
        f"test recording {name}",
    )


def main() -> None:
    params = load_params(paths.PARAMS)
    scaler = Scaler.from_json(paths.SCALER)
    linear_model = load_linear_model(paths.LINEAR_MODEL)
    inputs = [paths.PROCESSED, paths.PHYSICS, paths.SCALER, paths.LINEAR_MODEL]
    with tracked("train_predictor", trained_sections(params.predictor), inputs, params.tracking.experiment):
        mlflow.set_tag("aerofdi.variant", params.predictor.variant)
        with atomic_dir(paths.PREDICTOR) as out:
            metrics = train_predictor(
                params.predictor,
                paths.PROCESSED,
                paths.PHYSICS,
                scaler,
                linear_model,
                out,
                paths.PREDICTOR_CHECKPOINTS,
                callbacks=[lightning_metrics_callback(PREFIX)],
            )
        model_id = log_model_folder(paths.PREDICTOR, "predictor", params.predictor.variant)
        logged = {f"{PREFIX}/{k}": v for k, v in metrics.items()}
        log_metrics(logged, model_id=model_id)
        frames = {s: load_split(paths.PROCESSED, paths.PHYSICS, s, scaler) for s in EVAL_SPLITS}
        reference = {f"{REFERENCE}/{k}": v for k, v in physics_rmse_metrics(frames, scaler).items()}
        log_metrics(reference)
        log_headline(logged | reference)
        with atomic_dir(FIGURES) as figures:
            plot_test_recording(params, scaler, frames["test"], figures / "test_recording.png")
        mlflow.log_artifacts(str(FIGURES), artifact_path="figures")
    # DVC's copy has no wall-clock times: the same inputs give the same bytes (MLflow has the times).
    kept = {f"{PREFIX}/{k}": v for k, v in metrics.items() if k not in TIMINGS}
    write_json(paths.METRICS / "predictor.json", kept | reference)
    print(
        f"train_predictor: {params.predictor.variant}, test RMSE (normalised) "
        f"{metrics.get('test/rmse_norm', float('nan')):.4f}, trained in {metrics['train_time_s']:.0f} s"
    )


if __name__ == "__main__":
    run("train_predictor", main, (PriorError, LinearModelError, ValueError))
