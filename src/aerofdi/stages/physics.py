"""Stage `physics`: the linear engine model's predictions for every recording, and its error."""

from __future__ import annotations

from pathlib import Path

import mlflow
import pandas as pd

from aerofdi import paths
from aerofdi.config import SPLITS, ContractParams, PhysicsParams, load_params
from aerofdi.physics.linear_model import LinearModelError
from aerofdi.physics.model_file import load_linear_model, save_linear_model
from aerofdi.physics.predict import physics_errors, predict_recordings
from aerofdi.stages import atomic_dir, log_metrics, run, tracked, write_json


def engine_model(physics: PhysicsParams):
    """The virtual rig linearised at its configured points, or the user's YAML model."""
    if physics.model == "virtual":
        from aerofdi.physics.virtual import virtual_linear_model

        return virtual_linear_model(physics.operating_pla)
    return load_linear_model(Path(physics.model))


def main() -> None:
    params = load_params(paths.PARAMS)
    sections = {"physics": params.physics, "contract": params.contract}
    with tracked("physics", sections, [paths.INTERIM], params.tracking.experiment):
        model = engine_model(params.physics)
        metrics = predict_and_score(model, params.contract)
        log_metrics(flat_metrics("physics", metrics))
        mlflow.log_artifact(str(paths.LINEAR_MODEL))
    for split, per_sensor in metrics.items():
        cells = "  ".join(f"{s} {m['rmse']:.4g}" for s, m in per_sensor.items())
        print(f"physics: {split:8s} RMSE {cells}")


def flat_metrics(stage: str, metrics: dict) -> dict[str, float]:
    """`{split: {sensor: {metric: v}}}` as the flat, stable names users compare: physics/test/rmse_N1."""
    return {
        f"{stage}/{split}/{name}_{sensor}": value
        for split, per_sensor in metrics.items()
        for sensor, values in per_sensor.items()
        for name, value in values.items()
    }


def predict_and_score(model, contract: ContractParams) -> dict:
    """Write the model, the predictions of every split and the error metrics; return the metrics."""
    paths.MODELS.mkdir(exist_ok=True)
    save_linear_model(model, paths.LINEAR_MODEL)
    metrics = {}
    with atomic_dir(paths.PHYSICS) as out:
        for split in SPLITS:
            frame = pd.read_parquet(paths.split_file(paths.INTERIM, split))
            predicted = predict_recordings(model, frame)
            predicted.to_parquet(paths.split_file(out, split), index=False)
            if len(frame):
                metrics[split] = physics_errors(frame, predicted, contract)
    write_json(paths.METRICS / "physics.json", metrics)
    return metrics


if __name__ == "__main__":
    run("physics", main, (LinearModelError, FileNotFoundError))
