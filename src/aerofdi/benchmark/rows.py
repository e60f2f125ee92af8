"""Reference diagnosers at the operator's level (`aerofdi benchmark --rows`).

The diagnosis study scores its references window by window; an operator meets a diagnoser on whole
recordings. A row here is the diagnoser under test with its window classifier swapped for the study's
random forest (`studies.rf` on the handcrafted window features, fitted as the `diagnosis_rf` stage fits
it, on the pipeline's training windows) and, for `physics_rf`, its residual taken against the linear
model alone. Its monitor is calibrated on the validation recordings as the `calibrate` stage calibrated
the model's. Windows, votes, events and scoring are the model's own code, so a row differs from the
model in its classifier and residual and in nothing else.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Literal

import numpy as np
import pandas as pd
from torch import Tensor, nn

from aerofdi import paths
from aerofdi.channels import CLASSES, SENSORS
from aerofdi.classifier.windows import residual_column
from aerofdi.config import Params
from aerofdi.diagnoser.core import Diagnoser
from aerofdi.frames import Columns
from aerofdi.predictor.data import PHYSICS_SLICE

Row = Literal["physics_rf", "pgnn_rf"]
ROWS: tuple[str, ...] = Row.__args__


class PhysicsPrediction(nn.Module):
    """The linear model's prediction (the predictor's physics inputs, passed through): the reference a
    `physics` residual is taken against."""

    def forward(self, x: Tensor, dropout: bool = True) -> Tensor:
        return x[..., PHYSICS_SLICE]


@dataclass(frozen=True)
class ForestDiagnoser(Diagnoser):
    """A diagnoser whose window classifier is a fitted forest pipeline per sensor (`classifier.forest`)."""

    forests: Mapping[str, object] = field(default_factory=dict)

    def window_probabilities(self, sensor: str, residuals: Columns, starts: np.ndarray):
        starts = np.asarray(starts, np.int64)
        series = np.asarray(residuals[residual_column(sensor)], dtype=np.float32)
        windows = series[starts[:, None] + np.arange(self.settings.window)]
        forest = self.forests[sensor]
        p = np.zeros((len(starts), len(CLASSES)), np.float32)
        if len(starts):
            p[:, forest.classes_] = forest.predict_proba(windows[:, None, :])
        return p.argmax(axis=1), p


def fit_forests(row: str, params: Params) -> dict[str, object]:
    """Per sensor, the study's forest fitted on the row's training windows, cut where the CNN's are: of
    the pipeline's (PGNN) residuals, or of the physics residuals the diagnosis study takes (the same
    injected faults)."""
    from aerofdi.classifier.forest import fit_rf
    from aerofdi.studies.diagnosis.evaluate import mirrored
    from aerofdi.studies.diagnosis.sources import source_residuals
    from aerofdi.studies.diagnosis.windows import cut_windows, reference_windows

    source = paths.split_file(paths.RESIDUALS, "train")
    if not source.is_file():
        raise FileNotFoundError(
            f"{source} is missing: --rows fits the references on the pipeline's data; run `dvc repro` "
            "(or `dvc pull`) first"
        )
    reference = {"train": pd.read_parquet(source)}
    frame = reference["train"] if row == "pgnn_rf" else source_residuals("physics", params)["train"]
    c, forests = params.classifier, {}
    for sensor in SENSORS:
        train = cut_windows(frame, sensor, reference_windows(reference, sensor, params.residuals)["train"])
        if c.augment_signs:
            train = mirrored(train)
        forests[sensor] = fit_rf(train.own, train.y, params.studies.rf, c.outlier_k, c.seed)
    return forests


def reference_diagnoser(row: str, model: Diagnoser, params: Params) -> Diagnoser:
    """The row's diagnoser: the model's parts but its classifier (and for physics_rf its predictor),
    its monitor calibrated on the validation recordings."""
    from aerofdi.diagnoser.calibration import calibrated, split_recordings

    if row not in ROWS:
        raise ValueError(f"unknown reference row {row!r}: one of {', '.join(ROWS)}")
    parts = {f.name: getattr(model, f.name) for f in fields(Diagnoser)} | {"monitor": None}
    if row == "physics_rf":
        parts["predictor"] = PhysicsPrediction()
    forests = ForestDiagnoser(**parts, forests=fit_forests(row, params))
    validation = split_recordings(pd.read_parquet(paths.split_file(paths.INTERIM, "val")))
    return calibrated(forests, validation, params.contract, params.diagnoser.monitor)[0]
