"""Stage `physics_model@<points>`: the virtual rig linearised at n points, its predictions and its error.

The points are the centres of n equal slices of the rig's throttle range (`rig.pla`): 1 point is the
middle, 3 points are the pipeline's default. Several points are blended piecewise-linearly by fuel flow LM,
an input, so a sensor fault cannot leak into the physics prediction. The model's predictions of every split
are what `physics_train@<points>-...` trains on; its error is scored as the predictors' is.
"""

from __future__ import annotations

import pandas as pd
import typer

from aerofdi import paths
from aerofdi.atomic import atomic_dir
from aerofdi.config import SPLITS, load_params
from aerofdi.data.normalise import Scaler
from aerofdi.physics.model_file import save_linear_model
from aerofdi.physics.predict import predict_recordings
from aerofdi.physics.virtual import virtual_linear_model
from aerofdi.predictor.data import load_split
from aerofdi.predictor.loss import gain_table
from aerofdi.schema import Interval
from aerofdi.studies import layout
from aerofdi.studies.scores import physics_metrics, write_outcome


def slice_centres(pla: Interval, n: int) -> list[float]:
    """The centres of n equal slices of the throttle range."""
    width = (pla.max - pla.min) / n
    return [pla.min + (i + 0.5) * width for i in range(n)]


def main(points: int = typer.Argument(..., min=1, help="Linearisation points.")) -> None:
    params = load_params(paths.PARAMS)
    pla = slice_centres(params.rig.pla, points)
    print(f"physics_model: the virtual rig linearised at PLA {', '.join(f'{p:g}' for p in pla)}")
    model = virtual_linear_model(pla)
    scaler = Scaler.from_json(paths.SCALER)
    window, mono, priors = params.predictor.window, params.predictor.mono, params.predictor.priors
    with atomic_dir(layout.physics_model(points)) as out:
        save_linear_model(model, out / paths.LINEAR_MODEL_FILE)
        for split in SPLITS:
            interim = pd.read_parquet(paths.split_file(paths.INTERIM, split))
            predict_recordings(model, interim).to_parquet(paths.split_file(out, split), index=False)
        frames = {s: load_split(paths.PROCESSED, out, s, scaler) for s in ("val", "test")}
        metrics = physics_metrics(frames, scaler, window, mono, priors, gain_table(model, scaler))
        write_outcome(out, {"points": pla, "metrics": metrics})


if __name__ == "__main__":
    typer.run(main)
