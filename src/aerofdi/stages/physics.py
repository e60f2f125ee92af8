"""Stage `physics`: the linear engine model's predictions for every recording, and its error."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from aerofdi import paths
from aerofdi.config import SPLITS, PhysicsParams, load_params
from aerofdi.physics.linear_model import LinearModelError
from aerofdi.physics.model_file import load_linear_model, save_linear_model
from aerofdi.physics.predict import physics_errors, predict_recordings
from aerofdi.stages import atomic_dir, run, write_json


def engine_model(physics: PhysicsParams):
    """The virtual rig linearised at its configured points, or the user's YAML model."""
    if physics.model == "virtual":
        from aerofdi.physics.virtual import virtual_linear_model

        return virtual_linear_model(physics.operating_pla)
    return load_linear_model(Path(physics.model))


def main() -> None:
    params = load_params(paths.PARAMS)
    model = engine_model(params.physics)
    paths.MODELS.mkdir(exist_ok=True)
    save_linear_model(model, paths.LINEAR_MODEL)
    metrics = {}
    with atomic_dir(paths.PHYSICS) as out:
        for split in SPLITS:
            frame = pd.read_parquet(paths.split_file(paths.INTERIM, split))
            predicted = predict_recordings(model, frame)
            predicted.to_parquet(paths.split_file(out, split), index=False)
            if len(frame):
                metrics[split] = physics_errors(frame, predicted, params.contract)
    write_json(paths.METRICS / "physics.json", metrics)
    for split, per_sensor in metrics.items():
        cells = "  ".join(f"{s} {m['rmse']:.4g}" for s, m in per_sensor.items())
        print(f"physics: {split:8s} RMSE {cells}")


if __name__ == "__main__":
    run("physics", main, (LinearModelError, FileNotFoundError))
