"""Stage `physics_model@<name>`: a linear model of the virtual rig, its predictions and its error.

A model is the nominal engine linearised at n points, the centres of n equal slices of the rig's throttle
range (`rig.pla`): 1 point is the middle, 3 points are the pipeline's default. Several points are blended
piecewise-linearly by fuel flow LM, an input, so a sensor fault cannot leak into the physics prediction.
A model can be made to err on purpose (`gain`, `lag`), as a rig whose linear model is much poorer than the
virtual rig's: does the learned correction still pay, or is it capped by the model's quality? The model's
predictions of every split are what `physics_train@<name>-...` trains on; its error is scored as the
predictors' is.
"""

from __future__ import annotations

import dataclasses

import pandas as pd
import typer

from aerofdi import paths
from aerofdi.atomic import atomic_dir
from aerofdi.config import SPLITS, load_params
from aerofdi.data.normalise import Scaler
from aerofdi.physics.linear_model import LinearEngineModel, LinearModelError
from aerofdi.physics.model_file import save_linear_model
from aerofdi.physics.predict import predict_recordings
from aerofdi.physics.virtual import virtual_linear_model
from aerofdi.predictor.data import load_split
from aerofdi.predictor.loss import gain_table
from aerofdi.schema import Interval
from aerofdi.studies import layout
from aerofdi.studies.params import PhysicsModel
from aerofdi.studies.scores import physics_metrics, write_outcome


def slice_centres(pla: Interval, n: int) -> list[float]:
    """The centres of n equal slices of the throttle range."""
    width = (pla.max - pla.min) / n
    return [pla.min + (i + 0.5) * width for i in range(n)]


def made_to_err(model: LinearEngineModel, gain: float, lag: float) -> LinearEngineModel:
    """Every point's steady-state gains times `gain` and its time constants times `lag`.

    y - y0 = C x + D u scaled by `gain` scales the gains D - C A^-1 B; A and B over `lag` slow every mode
    by `lag` and leave the gains as they were. Continuous-time models only: a discrete A is not a rate.
    """
    if model.dt != 0:
        raise LinearModelError(f"dt: made_to_err needs a continuous-time model, got dt={model.dt}")
    points = tuple(
        dataclasses.replace(p, A=p.A / lag, B=p.B / lag, C=p.C * gain, D=p.D * gain) for p in model.points
    )
    return dataclasses.replace(model, points=points)


def study_model(spec: PhysicsModel, pla: Interval) -> tuple[list[float], LinearEngineModel]:
    """The linearisation points of a model of the study, and the model."""
    centres = slice_centres(pla, spec.points)
    return centres, made_to_err(virtual_linear_model(centres), spec.gain, spec.lag)


def main(name: str = typer.Argument(..., help="A model of studies.physics.models.")) -> None:
    params = load_params(paths.PARAMS)
    models = params.studies.physics.models
    if name not in models:
        raise typer.BadParameter(f"{name!r} is not one of studies.physics.models {sorted(models)}")
    spec = models[name]
    pla, model = study_model(spec, params.rig.pla)
    print(
        f"physics_model@{name}: the virtual rig linearised at PLA {', '.join(f'{p:g}' for p in pla)}, "
        f"gains x {spec.gain:g}, time constants x {spec.lag:g}"
    )
    scaler = Scaler.from_json(paths.SCALER)
    window, mono, priors = params.predictor.window, params.predictor.mono, params.predictor.priors
    with atomic_dir(layout.physics_model(name)) as out:
        save_linear_model(model, out / paths.LINEAR_MODEL_FILE)
        for split in SPLITS:
            interim = pd.read_parquet(paths.split_file(paths.INTERIM, split))
            predict_recordings(model, interim).to_parquet(paths.split_file(out, split), index=False)
        frames = {s: load_split(paths.PROCESSED, out, s, scaler) for s in ("val", "test")}
        metrics = physics_metrics(frames, scaler, window, mono, priors, gain_table(model, scaler))
        write_outcome(out, {"points": pla, "gain": spec.gain, "lag": spec.lag, "metrics": metrics})


if __name__ == "__main__":
    typer.run(main)
